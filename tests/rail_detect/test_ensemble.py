"""Seed ensembles: the mean-probability formula, files, training and transfer member by member."""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
import torch

from rail_detect.degree_data import DegreeData, DegreeSpanConfig
from rail_detect.degree_pipeline import (DegreeTrainSettings, best_epoch_and_val_accuracy, build_model,
                                         evaluate_degree, stage2_metadata, train_degree, transfer_degree)
from rail_detect.degree_training import plot_training_history, predict_labels
from rail_detect.ensemble import SeedEnsemble, ensemble_members
from rail_detect.model_store import ModelFileError, load_torch_model, save_torch_model

SMALL = DegreeTrainSettings(width=4, fc_dims=(16, 8), head_positions=2, epochs=3, patience=3, batch_size=4,
                            transfer_epochs=2)


def _data(n: int, vehicle: str, shift: float = 0.0) -> DegreeData:
    """Spans whose class (of 3) sets the level of channel 3 - a learnable, seeded toy signal."""
    rng = np.random.default_rng(1 if vehicle == "CRH3" else 2)
    y = np.arange(n) % 3
    X = rng.normal(size=(n, 4, 5, 64)).astype(np.float32)
    X[:, :, 3] += (y[:, None, None] + shift).astype(np.float32)
    return DegreeData(defect="corrugation", X=X, y=y, degree=np.zeros(n), vehicle=np.array([vehicle] * n),
                      run_id=np.array([f"{vehicle}{i}" for i in range(n)]), speed_kmh=np.full(n, 300.0),
                      irregularity_seed=np.arange(n, dtype=np.uint64), wavelength_m=np.zeros((n, 4)),
                      fs_hz=5000.0, config=DegreeSpanConfig(samples=64), dataset="data/x")


def _members(k: int) -> list[torch.nn.Module]:
    out = []
    for s in range(k):
        torch.manual_seed(s)
        out.append(build_model("proposed", "corrugation", 4, SMALL).eval())
    return out


def test_ensemble_output_is_the_log_of_the_mean_member_probability():
    members = _members(3)
    ens = SeedEnsemble.from_models(members).eval()
    x = torch.as_tensor(_data(5, "CRH3").X)
    with torch.no_grad():
        p = np.stack([torch.softmax(m(x), 1).numpy().astype(np.float64) for m in members])
        out = ens(x).numpy()
    mean = p.mean(axis=0)  # direct evaluation of the formula
    np.testing.assert_allclose(np.exp(out), mean, rtol=1e-5, atol=1e-7)
    np.testing.assert_allclose(ens.predict_proba(x).numpy(), mean, rtol=1e-5, atol=1e-7)
    np.testing.assert_array_equal(predict_labels(ens, x), mean.argmax(1))
    assert ens.n_wheelsets == 4 and len(ensemble_members(ens)) == 3 and ensemble_members(members[0]) == [members[0]]


def test_ensemble_file_round_trip_and_clear_errors(tmp_path):
    ens = SeedEnsemble.from_models(_members(2)).eval()
    data = _data(6, "CRH3")
    p = save_torch_model(tmp_path / "stage2_corrugation_CRH3.pt", ens,
                         stage2_metadata(ens, data, "CRH3", {}, replace(SMALL, ensemble=2)))
    loaded, meta = load_torch_model(p, expected_kind="stage2_degree/corrugation", expected_input_shape=[4, 5, 64])
    assert meta.architecture["name"] == "SeedEnsemble" and meta.architecture["kwargs"]["n_members"] == 2
    assert meta.extra["settings"]["ensemble"] == 2
    x = torch.as_tensor(data.X)
    with torch.no_grad():
        np.testing.assert_array_equal(loaded(x).numpy(), ens(x).numpy())
    with pytest.raises(ValueError, match="config"):
        SeedEnsemble.from_models([_members(1)[0], build_model("proposed", "ca_void", 4, SMALL)])
    with pytest.raises(ValueError, match="n_members must be >= 1"):
        SeedEnsemble({"name": "MultiWheelsetResNet1d", "kwargs": {}}, 0)
    with pytest.raises(ModelFileError, match="not one of"):
        SeedEnsemble({"name": "SeedEnsemble", "kwargs": {}}, 2)
    with pytest.raises(ValueError, match="ensemble must be an integer >= 1"):
        DegreeTrainSettings(ensemble=0)


def test_an_ensemble_is_its_seeds_trained_apart_and_transfer_adapts_each_member(tmp_path):
    src, tgt = _data(18, "CRH3"), _data(18, "CRH2", shift=0.5)
    ens, hist = train_degree(src, settings=replace(SMALL, seed=5, ensemble=2), checkpoint_dir=tmp_path / "ck")
    assert isinstance(ens, SeedEnsemble) and len(ens.members) == 2
    x = torch.as_tensor(src.X)
    for i, member in enumerate(ens.members):  # member i is the single network of seed 5 + i
        single, h = train_degree(src, settings=replace(SMALL, seed=5 + i))
        with torch.no_grad():
            np.testing.assert_array_equal(member(x).numpy(), single(x).numpy())
        assert hist["best_epoch"][i] == h["best_epoch"]
        assert (tmp_path / "ck" / f"member{i}" / "best.pt").is_file()
    best, val = best_epoch_and_val_accuracy(hist)
    assert len(best) == 2 and len(val) == 2
    assert 0.0 <= evaluate_degree(ens, src)["accuracy"] <= 1.0
    plot_training_history(hist, tmp_path / "ens.png", "ensemble")
    assert (tmp_path / "ens.png").stat().st_size > 0

    st = replace(SMALL, seed=5, ensemble=2)
    with torch.no_grad():
        before = ens(x).numpy()
    adapted, th = transfer_degree(ens, src, tgt, "mfmm", st)
    assert isinstance(adapted, SeedEnsemble) and len(th["members"]) == 2
    xt = torch.as_tensor(tgt.X)
    for i, (member, a) in enumerate(zip(ens.members, adapted.members)):
        alone, _ = transfer_degree(member, src, tgt, "mfmm", replace(st, seed=5 + i, ensemble=1))
        with torch.no_grad():
            np.testing.assert_array_equal(a(xt).numpy(), alone(xt).numpy())
    with torch.no_grad():  # the source ensemble is left as it was
        np.testing.assert_array_equal(ens(x).numpy(), before)


def test_members_trained_in_worker_processes_are_the_members_trained_in_one(tmp_path):
    src, tgt = _data(18, "CRH3"), _data(18, "CRH2", shift=0.5)
    st = replace(SMALL, seed=3, ensemble=2)
    one, h1 = train_degree(src, settings=st)
    two, h2 = train_degree(src, settings=replace(st, jobs=2), checkpoint_dir=tmp_path / "ck")
    x, xt = torch.as_tensor(src.X), torch.as_tensor(tgt.X)
    with torch.no_grad():
        np.testing.assert_array_equal(one(x).numpy(), two(x).numpy())
    assert h1["best_epoch"] == h2["best_epoch"]
    assert (tmp_path / "ck" / "member1" / "best.pt").is_file()  # written by a worker
    a1, _ = transfer_degree(one, src, tgt, "mfmm", st)
    a2, _ = transfer_degree(two, src, tgt, "mfmm", replace(st, jobs=2))
    with torch.no_grad():
        np.testing.assert_array_equal(a1(xt).numpy(), a2(xt).numpy())
    # the process count is not a property of the model: settings metadata leave it out
    assert "jobs" not in replace(st, jobs=2).to_dict()


def test_jobs_must_be_a_positive_integer():
    with pytest.raises(ValueError, match="jobs must be an integer >= 1"):
        DegreeTrainSettings(jobs=0)


def test_ensembles_of_several_vehicles_from_one_process_pool_are_those_trained_one_by_one():
    from rail_detect.degree_pipeline import _train_vehicles

    a, b = _data(18, "CRH3"), _data(18, "CRH2", shift=0.5)
    st = replace(SMALL, seed=1, ensemble=2)
    pooled = list(_train_vehicles([a, b], replace(st, jobs=2)))
    for d, (m, h) in zip((a, b), pooled):
        alone, ha = train_degree(d, settings=st)
        x = torch.as_tensor(d.X)
        with torch.no_grad():
            np.testing.assert_array_equal(m(x).numpy(), alone(x).numpy())
        assert h["best_epoch"] == ha["best_epoch"]
