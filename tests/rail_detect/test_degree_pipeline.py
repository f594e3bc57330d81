"""Stage-2 / stage-3 pipeline: metrics against scikit-learn, model metadata, report, transfer on generated runs."""
from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest
import torch

from rail_detect.degree_data import DegreeData, DegreeSpanConfig, build_degree_data, held_out_split
from rail_detect.degree_pipeline import (DegreeTrainSettings, build_model, classification_metrics,
                                         evaluate_degree, merge_results, stage2_metadata, stage3_metadata,
                                         train_degree, transfer_choice, transfer_degree)
from rail_detect.degree_report import PAPER, write_degree_report
from rail_detect.model_store import ModelFileError, load_torch_model, read_metadata, save_torch_model


def test_classification_metrics_match_scikit_learn():
    from sklearn.metrics import confusion_matrix, precision_recall_fscore_support

    rng = np.random.default_rng(3)
    y = rng.integers(0, 7, 200)
    p = np.where(rng.random(200) < 0.7, y, rng.integers(0, 7, 200))
    m = classification_metrics(y, p, 7)
    assert m["confusion"] == confusion_matrix(y, p, labels=range(7)).tolist()
    for avg in ("macro", "micro"):
        prec, rec, _, _ = precision_recall_fscore_support(y, p, average=avg, zero_division=0)
        assert m[f"{avg}_precision"] == pytest.approx(prec)
        assert m[f"{avg}_recall"] == pytest.approx(rec)
    assert m["accuracy"] == pytest.approx((y == p).mean()) and m["n"] == 200
    with pytest.raises(ValueError, match="labels must lie in"):
        classification_metrics([0, 7], [0, 1], 7)


def _fake_data(n: int, vehicle: str, defect: str = "ca_void") -> DegreeData:
    rng = np.random.default_rng(0)
    return DegreeData(defect=defect, X=rng.normal(size=(n, 4, 5, 64)).astype(np.float32),
                      y=rng.integers(0, 20, n), degree=np.zeros(n), vehicle=np.array([vehicle] * n),
                      run_id=np.array([f"{vehicle}{i}" for i in range(n)]), speed_kmh=np.full(n, 300.0),
                      irregularity_seed=np.arange(n, dtype=np.uint64), wavelength_m=np.zeros((n, 4)),
                      fs_hz=5000.0, config=DegreeSpanConfig(samples=64), dataset="data/x")


def test_stage2_and_stage3_model_files_carry_and_check_their_metadata(tmp_path):
    st = DegreeTrainSettings(width=4, fc_dims=(16, 8), head_positions=2)
    src, tgt = _fake_data(6, "CRH3"), _fake_data(6, "CRH2")
    m = build_model("proposed", "ca_void", 4, st)
    p2 = save_torch_model(tmp_path / "stage2_ca_void_CRH3.pt", m,
                          stage2_metadata(m, src, "CRH3", {"test_accuracy": 0.5}, st))
    m2, meta = load_torch_model(p2, expected_kind="stage2_degree/ca_void", expected_input_shape=[4, 5, 64],
                                expected_sampling_rate_hz=5000.0)
    assert meta.vehicle_type == "CRH3" and meta.span_length_m == 12.0 and meta.metrics["test_accuracy"] == 0.5
    assert meta.class_definitions["values"][-1] == 6.5 and meta.extra["span"]["samples"] == 64
    assert meta.extra["settings"]["width"] == 4 and meta.extra["dataset"] == "data/x"
    assert m2.config["head_positions"] == 2  # rebuilt with the positional head it was trained with
    with torch.no_grad():
        np.testing.assert_array_equal(m2(torch.as_tensor(src.X)).numpy(), m.eval()(torch.as_tensor(src.X)).numpy())
    p3 = save_torch_model(tmp_path / "stage3.pt", m, stage3_metadata(m, meta, tgt, "CRH2", "mfmm", st, {}))
    meta3 = read_metadata(p3)
    assert meta3.model_kind == "stage3_degree/ca_void" and meta3.vehicle_type == "CRH2"
    assert meta3.extra["source_vehicle_type"] == "CRH3" and meta3.extra["k"] == [1.0, 1.0, 1.0]
    assert meta3.extra["source_training_manifest_sha256"] == meta.training_manifest_sha256
    assert meta3.training_manifest_sha256 != meta.training_manifest_sha256
    with pytest.raises(ModelFileError, match="model_kind"):
        load_torch_model(p3, expected_kind="stage2_degree/ca_void")
    with pytest.raises(ModelFileError, match="sampling_rate_hz"):
        load_torch_model(p2, expected_sampling_rate_hz=10000.0)


def test_a_model_trained_on_inputs_with_margins_is_saved_for_the_span_proper(tmp_path):
    """Margins are training data only: the file says the node's input length, and the model is
    evaluated (and adapted) on crops of that length."""
    st = DegreeTrainSettings(width=4, fc_dims=(16, 8), head_positions=2, epochs=2, batch_size=4)
    cfg = DegreeSpanConfig(samples=64, span_length_m=12.0, span_before_m=3.0, start_jitter_m=1.5)
    m = cfg.margin_samples
    src = _fake_data(8, "CRH3")
    src.X = np.random.default_rng(1).normal(size=(8, 4, 5, 64 + 2 * m)).astype(np.float32)
    src.config, src.margin = cfg, m
    model, hist = train_degree(src, settings=st)
    meta = stage2_metadata(model, src, "CRH3", {}, st)
    assert m == 8 and meta.input_shape == [4, 5, 64] and meta.extra["span"]["start_jitter_m"] == 1.5
    assert evaluate_degree(model, src)["n"] == 8  # read on the centred crops
    tgt = _fake_data(8, "CRH2")
    tgt.X, tgt.config, tgt.margin = src.X.copy(), cfg, m
    adapted, _ = transfer_degree(model, src, tgt, "mfmm", replace(st, transfer_epochs=1))
    assert evaluate_degree(adapted, tgt)["n"] == 8
    # adapted on crops cut afresh at every step: the same span proper
    redrawn, hist = transfer_degree(model, src, tgt, "mfmm", replace(st, transfer_epochs=1, transfer_redraw=True))
    assert hist["crop_length"] == 64 and evaluate_degree(redrawn, tgt)["n"] == 8
    assert not torch.equal(redrawn.head.fc3.weight, adapted.head.fc3.weight)
    narrow = replace(tgt, X=tgt.X[..., 2:-2], margin=m - 2)
    with pytest.raises(ValueError, match="margins"):
        transfer_degree(model, src, narrow, "mfmm", replace(st, transfer_epochs=1, transfer_redraw=True))


def test_stage3_self_training_labels_the_target_runs_once_by_the_teacher_at_their_exact_starts():
    from rail_detect.degree_training import pseudo_labels
    from rail_detect.ensemble import SeedEnsemble

    st = DegreeTrainSettings(width=4, fc_dims=(16, 8), head_positions=2, epochs=2, batch_size=4, transfer_epochs=1)
    cfg = DegreeSpanConfig(samples=64, span_length_m=12.0, span_before_m=3.0, start_jitter_m=1.5)
    m = cfg.margin_samples
    src, tgt = _fake_data(8, "CRH3"), _fake_data(10, "CRH2")
    for d, seed in ((src, 1), (tgt, 2)):
        d.X = np.random.default_rng(seed).normal(size=(len(d), 4, 5, 64 + 2 * m)).astype(np.float32)
        d.config, d.margin = cfg, m
    members = [train_degree(src, settings=replace(st, seed=i))[0] for i in range(2)]
    source, teacher = SeedEnsemble.from_models(members).eval(), members[1]
    centred = torch.as_tensor(tgt.centred().X)
    with torch.no_grad():
        top = torch.softmax(teacher.eval()(centred), 1).max(1).values.numpy()
    threshold = float(np.sort(top)[4])  # 6 of the 10 target runs at or above it
    expected, _ = pseudo_labels(teacher, centred, threshold)
    assert (expected >= 0).sum() == 6
    sts = replace(st, pseudo_threshold=threshold, pseudo_weight=0.5)
    adapted, hist = transfer_degree(source, src, tgt, "mfmm", sts, teacher=teacher)
    assert [h["pseudo_labelled"] for h in hist["members"]] == [6, 6]  # one labelling, shared by the members
    assert hist["members"][0]["pseudo_weight"] == 0.5 and len(hist["members"][0]["pseudo_ce"]) == 1
    given, _ = transfer_degree(source, src, tgt, "mfmm", sts, target_pseudo_labels=expected)
    for a, b in zip(adapted.state_dict().values(), given.state_dict().values()):
        torch.testing.assert_close(a, b, rtol=0, atol=0)
    # without a teacher the source model labels the runs
    _, own = transfer_degree(source, src, tgt, "mfmm", replace(sts, pseudo_threshold=1e-6))
    assert own["members"][0]["pseudo_labelled"] == 10
    assert "pseudo_ce" not in transfer_degree(source, src, tgt, "mfmm", st)[1]["members"][0]


def test_settings_check_the_self_training_threshold_and_weight_and_record_them():
    assert DegreeTrainSettings().pseudo_threshold is None
    assert DegreeTrainSettings(pseudo_threshold=0.9).to_dict()["pseudo_threshold"] == 0.9
    with pytest.raises(ValueError, match="pseudo_threshold"):
        DegreeTrainSettings(pseudo_threshold=1.5)
    with pytest.raises(ValueError, match="pseudo_weight"):
        DegreeTrainSettings(pseudo_weight=0.0)


def test_report_puts_our_tables_beside_the_papers_and_draws_confusion_matrices(tmp_path):
    cm = np.eye(20, dtype=int) * 2
    cm[3, 4] = 1
    met = classification_metrics(np.repeat(np.arange(20), 2).tolist() + [3],
                                 np.repeat(np.arange(20), 2).tolist() + [4], 20)
    assert met["confusion"] == cm.tolist()
    res = {"setup": {"vehicles": ["CRH3", "CRH2"], "test_speeds_kmh": [275.0], "dataset": "d"},
           "table11": {"ca_void": {"CRH3": {"4 wheelsets": 0.975, "1 wheelset": 0.5}}},
           "table12": {"ca_void": {"CRH3": {"10000": 0.975, "2500": 0.9}}},
           "table13": {"ca_void": {"cnn": 0.3, "proposed": 0.975}},
           "table14": {"ca_void": {"CRH3->CRH2": {"none": 0.2, "mfmm": 0.8}}},
           "confusion": {"ca_void": {"CRH3": met}}}
    md = write_degree_report(res, tmp_path)
    text = md.read_text()
    assert "| CA mortar disengagement (length) | 4 wheelsets / proposed | 97.50% (99.58%) | - (99.67%) |" in text
    assert "| CA mortar disengagement (length) | 2.5 kHz | 90.00% (99.67%) |" in text
    assert "| CA mortar disengagement (length) | MFMM | 80.00% (99.58%) | - (99.67%) |" in text
    assert f"{100 * met['macro_precision']:.2f}% ({PAPER['fig14']['ca_void']['macro_precision']:.2f}%)" in text
    assert (tmp_path / "confusion_ca_void_CRH3.png").stat().st_size > 1000
    assert json.loads((tmp_path / "degree_results.json").read_text())["table13"]["ca_void"]["cnn"] == 0.3



def test_a_report_of_some_tables_leaves_the_others_out_and_names_the_ensemble_members(tmp_path):
    met = classification_metrics([0, 1, 2, 3], [0, 1, 2, 2], 20)
    met["member_accuracy"] = [0.5, 0.75]
    res = {"setup": {"vehicles": ["CRH3", "CRH2"], "test_speeds_kmh": [275.0], "dataset": "d", "tables": ["14"],
                     "settings": {"seed": 0, "ensemble": 2}},
           "table11": {"ca_void": {"CRH3": {"4 wheelsets": 0.75}}},
           "table12": {"ca_void": {"CRH3": {"10000": 0.75}}},
           "table13": {"ca_void": {"proposed": 0.75}},
           "table14": {"ca_void": {"CRH3->CRH2": {"none": 0.2, "mfmm": 0.8}}},
           "confusion": {"ca_void": {"CRH3": met}}}
    text = write_degree_report(res, tmp_path).read_text()
    assert "| CA mortar disengagement (length) | 4 wheelsets / proposed | 75.00% (99.58%) | - (99.67%) |" in text
    assert "Feature vector / SVM" not in text and "1 wheelset / proposed" not in text
    assert "## Table 12" not in text and "## Table 13" not in text and "## Table 14" in text
    assert "members alone reach: CA mortar disengagement (length) CRH3: 50.00, 75.00 %" in text
    assert "seeds 0-1 (ensemble of 2, mean probability)" in text
    merged = merge_results(res, {"setup": {"tables": ["11", "12"]}})
    assert merged["setup"]["tables"] == ["11", "12", "14"]


def test_results_run_apart_merge_cell_by_cell_and_the_report_names_each_defects_setup(tmp_path):
    from rail_detect.degree_pipeline import merge_results

    span_a, span_b = {"samples": 512, "span_length_m": 12.0, "gain_normalise": True}, {"samples": 512,
                                                                                     "span_length_m": 12.0}
    corr_11 = {"setup": {"dataset": "data/medium", "counts": {"corrugation": {}}, "span": span_a,
                         "settings": {"epochs": 150}, "vehicles": ["CRH3", "CRH2"]},
               "table11": {"corrugation": {"CRH3": {"svm": 0.89, "4 wheelsets": 0.99}}},
               "table12": {"corrugation": {"CRH3": {"10000": 0.99}}}}
    corr_12 = {"setup": {"dataset": "data/medium", "counts": {"corrugation": {}}, "span": span_a,
                         "settings": {"epochs": 150}},
               "table11": {"corrugation": {"CRH3": {"4 wheelsets": 0.99}}},
               "table12": {"corrugation": {"CRH3": {"10000": 0.99, "5000": 0.97}}}}
    ca = {"setup": {"dataset": "data/large", "per_defect": {"ca_void": {"dataset": "data/large", "span": span_b,
                                                                      "settings": {"epochs": 300}}}},
          "table11": {"ca_void": {"CRH3": {"4 wheelsets": 0.8}}}}
    res = merge_results(corr_11, corr_12, ca)
    assert res["table11"]["corrugation"]["CRH3"] == {"svm": 0.89, "4 wheelsets": 0.99}  # no row lost
    assert res["table12"]["corrugation"]["CRH3"] == {"10000": 0.99, "5000": 0.97}
    assert res["setup"]["per_defect"]["corrugation"]["dataset"] == "data/medium"
    assert res["setup"]["per_defect"]["ca_void"]["settings"]["epochs"] == 300
    text = write_degree_report(res, tmp_path).read_text()
    assert "Datasets `data/large`, `data/medium`" in text
    assert "| Rail corrugation (depth) | `data/medium` | 512 samples over 12.0 m; gain_normalise |" in text
    assert "| CA mortar disengagement (length) | `data/large` | 512 samples over 12.0 m; raw |" in text
    assert "span start off" not in text  # no run read shifted starts


def test_the_report_gives_the_tables_again_for_shifted_span_starts(tmp_path):
    from rail_detect.degree_pipeline import merge_results

    span = {"samples": 555, "span_length_m": 13.0, "span_before_m": 3.4, "start_jitter_m": 2.5}
    ca = {"setup": {"per_defect": {"ca_void": {"dataset": "data/ca", "span": span, "settings": {}}}},
          "table11": {"ca_void": {"CRH3": {"4 wheelsets": 0.9}, "CRH2": {"4 wheelsets": 0.8}}},
          "table14": {"ca_void": {"CRH3->CRH2": {"none": 0.6, "mfmm": 0.7}}},
          "jittered": {"table11": {"ca_void": {"CRH3": 0.85, "CRH2": 0.75}},
                       "table14": {"ca_void": {"CRH3->CRH2": {"none": 0.5}}}}}
    later = {"jittered": {"table14": {"ca_void": {"CRH3->CRH2": {"mfmm": 0.65}}}}}
    corr = {"setup": {"per_defect": {"corrugation": {"dataset": "data/c", "span": {"samples": 512}, "settings": {}}}},
            "table11": {"corrugation": {"CRH3": {"4 wheelsets": 0.99}}}}
    res = merge_results(ca, later, corr)
    assert res["jittered"]["table14"]["ca_void"]["CRH3->CRH2"] == {"none": 0.5, "mfmm": 0.65}
    text = write_degree_report(res, tmp_path).read_text()
    assert "555 samples over 13.0 m from 3.4 m ahead, trained for a start off by up to +-2.5 m" in text
    assert "| CA mortar disengagement (length) | +-2.5 m | 4 wheelsets / proposed | 85.00% | 75.00% | - | - |" in text
    assert "| CA mortar disengagement (length) | +-2.5 m | MFMM | - | - | 65.00% | - |" in text
    assert "| Rail corrugation (depth) | +-" not in text  # read at exact starts only



def test_rows_a_later_run_did_not_redo_are_named_with_the_run_behind_them(tmp_path):
    """A later run of Tables 11 only replaces a defect's setup; its Table 14 rows stay those of
    the earlier run, and the report says so (also after merging the merged file again)."""
    from rail_detect.degree_pipeline import merge_results
    from rail_detect.degree_report import experiments_wall_s

    def setup(run_id, epochs, wall_s):
        return {"dataset": "data/c", "span": {"samples": 512}, "settings": {"epochs": epochs, "patience": 80},
                "run": run_id, "run_wall_s": wall_s}

    first = {"setup": {"per_defect": {"corrugation": setup("a", 300, 3000.0)}},
             "table11": {"corrugation": {"CRH3": {"4 wheelsets": 0.96}}},
             "table14": {"corrugation": {"CRH3->CRH2": {"mfmm": 1.0}}}}
    later = {"setup": {"per_defect": {"corrugation": setup("b", 150, 1200.0)}},
             "table11": {"corrugation": {"CRH3": {"4 wheelsets": 0.98}}}}
    res = merge_results(first, later)
    assert res["setup"]["per_defect"]["corrugation"]["run"] == "b"
    assert res["setup"]["rows_from"] == {"corrugation": {"table14": first["setup"]["per_defect"]["corrugation"]}}
    assert experiments_wall_s(res["setup"]) == (4200.0, True)  # both runs stand behind rows
    text = write_degree_report(res, tmp_path).read_text()
    line = next(x for x in text.splitlines() if x.startswith("Rail corrugation (depth), Table 14: from an earlier run"))
    assert "`data/c`" in line and "up to 300 epochs" in line and "150 epochs" not in line
    # merged again with nothing new, the record stays; a run that redoes Table 14 clears it
    assert merge_results(res)["setup"]["rows_from"] == res["setup"]["rows_from"]
    redo = {"setup": {"per_defect": {"corrugation": setup("b", 150, 1200.0)}},
            "table14": {"corrugation": {"CRH3->CRH2": {"mfmm": 0.99}}}}
    assert "rows_from" not in merge_results(res, redo)["setup"]
    assert merge_results(first)["setup"].get("rows_from") is None


def test_the_reports_wall_time_counts_only_the_runs_behind_its_rows(tmp_path):
    from rail_detect.degree_pipeline import merge_results
    from rail_detect.degree_report import experiments_wall_s

    def run(defects, run_id, wall_s, acc):
        return {"setup": {"wall_s": wall_s, "per_defect": {
                    d: {"dataset": "data/x", "span": {}, "settings": {}, "run": run_id, "run_wall_s": wall_s}
                    for d in defects}},
                "table11": {d: {"CRH3": {"4 wheelsets": acc}} for d in defects}}

    first = run(["fastener_looseness", "ca_void"], "a", 3000.0, 0.7)  # one run for both defects
    again = run(["ca_void"], "b", 1200.0, 0.8)                         # CA rows replaced later
    res = merge_results(first, again)
    assert res["table11"]["ca_void"]["CRH3"]["4 wheelsets"] == 0.8
    # run a still stands behind the fastener rows; it counts once, and so does run b
    assert experiments_wall_s(res["setup"]) == (4200.0, True)
    assert "Wall time of the experiments: 70.0 min." in write_degree_report(res, tmp_path).read_text()
    # results from before runs were recorded: the files' sum, said to include replaced rows
    old = {"setup": {"wall_s": 600.0, "per_defect": {"corrugation": {"dataset": "d", "span": {}, "settings": {}}}}}
    assert experiments_wall_s(merge_results(old, again)["setup"]) == (1800.0, False)
    assert experiments_wall_s(old["setup"]) == (600.0, True)
    # a replaced run without its record no longer counts once every row names its run
    assert experiments_wall_s(merge_results(old | {"setup": {"wall_s": 600.0, "per_defect": {
        "ca_void": {"dataset": "d", "span": {}, "settings": {}}}}}, again)["setup"]) == (1200.0, True)
    text = write_degree_report(merge_results(first, old), tmp_path / "old").read_text()
    assert "60.0 min, summed over the merged results files, runs whose rows later results replaced" in text


PAIR = {
    "seed": 11, "psds": ["chinese_hsr"], "speeds_kmh": [250, 300, 350], "seeds_per_speed": 2,
    "sampling_hz": 2500, "track": {"length_m": 32, "defect_start_m": 4}, "healthy_twins": True,
    "defects": {"ca_mortar_disengagement": {"length_m": [0.975, 1.3, 1.625, 1.95, 2.275]}},
}


@pytest.mark.slow
def test_adapting_a_crh3_model_to_crh2_improves_crh2_accuracy_over_no_transfer(tmp_path):
    """Generated CRH3 / CRH2 pair (5 neighbouring void lengths, 3 speeds x 2 seeds); train on CRH3 at
    250 / 350 km/h, adapt to CRH2 without labels, test on CRH2 at 300 km/h (a 3-class version with
    distant lengths was recognised 100 % on CRH2 without transfer, leaving nothing to improve)."""
    from rail_sim.dataset.factory import generate
    from rail_sim.dataset.sweep import SweepConfig

    span = DegreeSpanConfig(span_length_m=8.0, samples=512, noise_percent=2.0)
    data = {}
    for v in ("CRH3", "CRH2"):
        generate(SweepConfig.from_mapping({**PAIR, "name": f"pair_{v}", "vehicles": [v]}), tmp_path / v,
                 workers=1, progress=False, shard_size=8)
        data[v] = build_degree_data(tmp_path / v, "ca_void", span, progress=False)
    st = DegreeTrainSettings(width=8, fc_dims=(32, 16), epochs=60, patience=15, batch_size=8, transfer_epochs=15)
    src_tr, src_te = held_out_split(data["CRH3"], [300])
    assert len(data["CRH3"]) == len(data["CRH2"]) == 30
    tgt_tr, tgt_te = held_out_split(data["CRH2"], [300])
    model, _ = train_degree(data["CRH3"].subset(src_tr), settings=st)
    target_test = data["CRH2"].subset(tgt_te)
    before = evaluate_degree(model, target_test)["accuracy"]
    adapted, _ = transfer_degree(model, data["CRH3"].subset(src_tr), data["CRH2"].subset(tgt_tr), "mfmm", st)
    after = evaluate_degree(adapted, target_test)["accuracy"]
    print(f"CRH2 held-out accuracy: {before:.3f} without transfer, {after:.3f} after MFMM")
    assert after > before
    # adapt or not: 10 held-out CRH3 runs are too few for the default, and the record says so
    src_te_data, tgt_tr_data = data["CRH3"].subset(src_te), data["CRH2"].subset(tgt_tr)
    few = transfer_choice(model, adapted, src_te_data, tgt_tr_data)
    assert few["chosen"] is None and "got 10 and 20" in few["skipped"]
    # read anyway (min_runs 10) it estimates each candidate from its own source-side errors. At C = 1 it
    # prefers the source model (source error 0.6 against the adapted 0.7), although the adapted reads
    # CRH2 better: 10 runs cannot tell a 20-point target gain from these weights
    choice = transfer_choice(model, adapted, src_te_data, tgt_tr_data, min_runs=10)
    assert choice["n_source_val"] == 10 and choice["n_target_unlabelled"] == 20
    for name, m in (("adapted", adapted), ("not transfer", model)):
        e = choice["estimates"]["1"][name]
        assert e["source_risk"] == pytest.approx(1 - evaluate_degree(m, src_te_data)["accuracy"])
        assert 0 < e["effective_sample_size"] <= 10
    assert choice["chosen_at_C"]["1"] == "not transfer"



def test_transfer_choice_reads_each_candidate_in_its_own_features_and_records_the_lower_risk():
    st = DegreeTrainSettings(width=4, fc_dims=(16, 8))
    torch.manual_seed(0)
    source = build_model("proposed", "ca_void", 4, st).eval()
    torch.manual_seed(1)
    adapted = build_model("proposed", "ca_void", 4, st).eval()
    val, target = _fake_data(60, "CRH3"), _fake_data(80, "CRH2")
    target = replace(target, X=target.X * 3.0 + 1.0)  # another vehicle: its inputs elsewhere
    choice = transfer_choice(source, adapted, val, target)
    assert json.loads(json.dumps(choice)) == choice  # kept in the model file's metadata
    assert (choice["n_source_val"], choice["n_target_unlabelled"], choice["C"]) == (60, 80, [0.1, 1.0, 10.0])
    for c, est in choice["estimates"].items():
        for name, m in (("adapted", adapted), ("not transfer", source)):
            e = est[name]
            assert e["source_risk"] == pytest.approx(1 - evaluate_degree(m, val)["accuracy"])
            assert 0 < e["effective_sample_size"] <= 60 and e["n_target"] == 80
        assert choice["chosen_at_C"][c] == min(est, key=lambda k: est[k]["risk"])
    # the source model only where it wins at every C
    unanimous = all(v == "not transfer" for v in choice["chosen_at_C"].values())
    assert choice["chosen"] == ("not transfer" if unanimous else "adapted")
    one = transfer_choice(source, adapted, val, target, C=[1.0])
    assert one["chosen"] == one["chosen_at_C"]["1"] and one["estimates"]["1"] == choice["estimates"]["1"]
    # the same model twice: a tie, which keeps the adapted one
    assert transfer_choice(source, source, val, target)["chosen"] == "adapted"
    with pytest.raises(ValueError, match="C must be one or more finite numbers > 0"):
        transfer_choice(source, adapted, val, target, C=[1.0, 0.0])


def test_confusion_errors_by_hand():
    from rail_detect.degree_report import confusion_errors

    cm = np.zeros((15, 15), dtype=int)  # loose-fastener counts 1..15
    cm[4, 4] = 6    # 5 read as 5, six times
    cm[4, 6] = 2    # 5 read as 7, twice: two classes off
    cm[9, 8] = 2    # 10 read as 9, twice
    within, mae, bias = confusion_errors(cm, "fastener_looseness")
    assert within == pytest.approx(8 / 10)
    assert mae == pytest.approx((2 * 2 + 2 * 1) / 10)
    assert bias == pytest.approx((2 * 2 - 2 * 1) / 10)
    with pytest.raises(ValueError, match="non-empty square"):
        confusion_errors(np.zeros((15, 15)), "fastener_looseness")


def test_settings_check_the_start_shift_weight_and_record_it():
    assert DegreeTrainSettings(offset_weight=1.0).to_dict()["offset_weight"] == 1.0
    with pytest.raises(ValueError, match="offset_weight"):
        DegreeTrainSettings(offset_weight=-0.5)


def test_settings_record_whether_stage3_redraws_its_crops():
    assert DegreeTrainSettings().transfer_redraw is False
    assert DegreeTrainSettings(transfer_redraw=True).to_dict()["transfer_redraw"] is True


def test_settings_check_the_ordinal_sigma_and_record_it():
    assert DegreeTrainSettings(ordinal_sigma=0.5).to_dict()["ordinal_sigma"] == 0.5
    assert DegreeTrainSettings().ordinal_sigma == 0.0
    for bad in (-0.1, float("nan")):
        with pytest.raises(ValueError, match="ordinal_sigma"):
            DegreeTrainSettings(ordinal_sigma=bad)


def test_settings_check_the_slab_place_weight_and_record_it():
    assert DegreeTrainSettings(place_weight=1.0).to_dict()["place_weight"] == 1.0
    assert DegreeTrainSettings().place_weight == 0.0
    with pytest.raises(ValueError, match="place_weight"):
        DegreeTrainSettings(place_weight=-1.0)
