"""Degree estimator: model choice by vehicle type, degree of a span from recorded blocks."""
from __future__ import annotations

import hashlib
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import torch

from rail_detect.degree_data import DegreeSpanConfig, build_degree_data
from rail_detect.degree_estimator import DegreeEstimator, concatenate_blocks
from rail_detect.degree_pipeline import DegreeTrainSettings, build_model, stage2_metadata, stage3_metadata
from rail_detect.model_store import read_metadata, save_torch_model
from rail_msgs_py.codecs import AccelerationBlock, Defect
from rail_sim.dataset.factory import generate
from rail_sim.dataset.store import Dataset
from rail_sim.dataset.sweep import SweepConfig

TINY = {
    "name": "degree_tiny", "seed": 7, "vehicles": ["CRH3"], "psds": ["chinese_hsr"],
    "speeds_kmh": [250, 350], "seeds_per_speed": 1, "sampling_hz": 2500,
    "track": {"length_m": 32, "defect_start_m": 4}, "healthy_twins": True,
    "defects": {"ca_mortar_disengagement": {"length_m": [3.25]}},
}
SPAN = DegreeSpanConfig(span_length_m=8.0, span_before_m=1.0, samples=512, noise_percent=0.0)


@pytest.fixture(scope="module")
def tiny_dataset(tmp_path_factory):
    out = tmp_path_factory.getbasetemp() / "degree_tiny"  # shared with test_degree_data
    generate(SweepConfig.from_mapping(TINY), out, workers=1, progress=False, shard_size=4)
    return out


@pytest.fixture(scope="module")
def model_dir(tiny_dataset, tmp_path_factory):
    """A CRH3 stage-2 CA model and its stage-3 adaptation to CRH2 (weights from seeds, untrained)."""
    d = build_degree_data(tiny_dataset, "ca_void", SPAN, progress=False)
    st = DegreeTrainSettings(width=4, fc_dims=(16, 8))
    out = tmp_path_factory.mktemp("degree_models")
    torch.manual_seed(0)
    m2 = build_model("proposed", "ca_void", 4, st).eval()
    save_torch_model(out / "stage2_ca_void_CRH3.pt", m2, stage2_metadata(m2, d, "CRH3", {}, st))
    torch.manual_seed(1)
    m3 = build_model("proposed", "ca_void", 4, st).eval()
    meta3 = stage3_metadata(m3, read_metadata(out / "stage2_ca_void_CRH3.pt"), d, "CRH2", "mfmm", st, {})
    save_torch_model(out / "stage3_ca_void_CRH3_to_CRH2.pt", m3, meta3)
    return out, d, m2, m3


def _blocks(data, chunk: int, vehicle_type: str) -> list[AccelerationBlock]:
    out = []
    for k, i in enumerate(range(0, data.accel.shape[1], chunk)):
        out.append(AccelerationBlock(
            data=data.accel[:, i:i + chunk], channels=data.channels, sample_rate_hz=data.sample_rate_hz,
            mileage_m=data.start_mileage_m + data.speed_mps * i / data.sample_rate_hz, speed_mps=data.speed_mps,
            wheelset_offsets_m=data.wheelset_offsets_m, sequence=k, vehicle_type=vehicle_type))
    return out


def _ca_run(dataset):
    """(run, spec, healthy twin) of the first CA run of a dataset."""
    with Dataset(dataset) as ds:
        i = next(k for k, s in enumerate(ds.specs) if s.label == "ca_mortar_disengagement")
        return ds[i], ds.specs[i], ds[ds.twin_of(i)]


def _reference(twin, start: float, span: float) -> np.ndarray:
    from rail_detect.degree_data import wheelset_span_records

    return wheelset_span_records(twin.accel, twin.sample_rate_hz, twin.speed_mps, twin.start_mileage_m,
                                 twin.wheelset_offsets_m, start, span)


def test_estimator_attaches_the_degree_of_the_training_path_to_a_span_of_recorded_blocks(tiny_dataset, model_dir):
    out, d, m2, _ = model_dir
    est = DegreeEstimator.from_directory(out)
    run, spec, twin = _ca_run(tiny_dataset)
    start = spec.defect["start_m"]
    blocks = _blocks(run, 250, "CRH3")  # 0.1 s blocks, as the simulator node streams them
    ref = _reference(twin, start - 1.0, 8.0)
    e = est.estimate("ca_mortar_disengagement", start, blocks, ref, reference_speed_mps=twin.speed_mps)
    assert e.stage == "resnet" and not e.vehicle_mismatch and e.model_vehicle_type == "CRH3"
    assert e.defect == "ca_void" and e.unit == "m" and e.quantity == "void_length_m"
    # which data (the training manifest) and which weights (the model file's SHA-256)
    stem, version = e.model_version.split("@")
    manifest, weights = version.split(".")
    model_file = Path(out) / f"{stem}.pt"
    assert stem == "stage2_ca_void_CRH3"
    assert manifest == read_metadata(model_file).training_manifest_sha256[:12]
    assert weights == hashlib.sha256(model_file.read_bytes()).hexdigest()[:8]
    # the streaming path gives the input the training path builds from the same run
    j = int(np.flatnonzero(d.run_id == spec.run_id)[0])
    with torch.no_grad():
        p = torch.softmax(m2(torch.as_tensor(d.X[j:j + 1])), 1)[0].numpy()
    assert e.label == int(p.argmax())
    assert e.confidence == pytest.approx(float(p.max()), rel=1e-4)
    assert e.degree == pytest.approx(0.325 * (e.label + 1))
    assert e.span_start_m == pytest.approx(start - 1.0) and e.span_length_m == 8.0


def test_a_seed_ensemble_model_file_gives_the_mean_probability_of_its_members(tiny_dataset, model_dir, tmp_path):
    from rail_detect.ensemble import SeedEnsemble

    _, d, m2, m3 = model_dir
    st = DegreeTrainSettings(width=4, fc_dims=(16, 8), ensemble=2)
    ens = SeedEnsemble.from_models([m2, m3]).eval()
    save_torch_model(tmp_path / "stage2_ca_void_CRH3.pt", ens, stage2_metadata(ens, d, "CRH3", {}, st))
    est = DegreeEstimator.from_directory(tmp_path)
    run, spec, twin = _ca_run(tiny_dataset)
    start = spec.defect["start_m"]
    e = est.estimate("ca_void", start, _blocks(run, 250, "CRH3"), _reference(twin, start - 1.0, 8.0),
                     reference_speed_mps=twin.speed_mps)
    j = int(np.flatnonzero(d.run_id == spec.run_id)[0])
    x = torch.as_tensor(d.X[j:j + 1])
    with torch.no_grad():
        p = 0.5 * (torch.softmax(m2(x), 1) + torch.softmax(m3(x), 1))[0].numpy()
    assert e.label == int(p.argmax()) and e.confidence == pytest.approx(float(p.max()), rel=1e-4)


def test_estimator_uses_the_adapted_model_for_the_other_vehicle_type(tiny_dataset, model_dir):
    out, *_ = model_dir
    est = DegreeEstimator.from_directory(out)
    m, stage, mismatch = est.select("ca_void", "CRH2")
    assert stage == "transfer" and not mismatch and m.path.name == "stage3_ca_void_CRH3_to_CRH2.pt"
    m, stage, mismatch = est.select("ca_mortar_disengagement", "CRH380A")
    assert stage == "resnet" and mismatch
    run, spec, twin = _ca_run(tiny_dataset)
    blocks = _blocks(run, 250, "CRH2")
    e = est.estimate("ca_void", spec.defect["start_m"], blocks, _reference(twin, spec.defect["start_m"] - 1, 8.0),
                     reference_speed_mps=twin.speed_mps)
    assert e.stage == "transfer" and e.model_vehicle_type == "CRH2"
    # with labels for CRH2 too, CRH2 would get its own stage-2 model; restricting stage 2 to CRH3 keeps the transfer
    only_crh3 = DegreeEstimator.from_directory(out, stage2_vehicles=["CRH3"])
    assert only_crh3.select("ca_void", "CRH3")[1] == "resnet"
    assert only_crh3.select("ca_void", "CRH2")[1] == "transfer"
    with pytest.raises(ValueError, match="no degree model for defect 'corrugation'"):
        est.select("rail_corrugation", "CRH3")
    with pytest.raises(ValueError, match="defect must be one of"):
        est.select("squat", "CRH3")


def test_a_stage3_model_that_chose_not_to_transfer_hands_its_vehicle_to_its_source(tiny_dataset, model_dir, tmp_path):
    from rail_detect.degree_attacher import DegreeAttacher
    from rail_detect.model_store import model_version

    out, d, m2, m3 = model_dir
    st = DegreeTrainSettings(width=4, fc_dims=(16, 8))
    src = tmp_path / "stage2_ca_void_CRH3.pt"
    src.write_bytes((out / "stage2_ca_void_CRH3.pt").read_bytes())
    src_meta = read_metadata(src)
    declined = {"transfer_choice": {"chosen": "not transfer"}}
    meta3 = stage3_metadata(m3, src_meta, d, "CRH2", "mfmm", st, {}, extra=declined,
                            source_version=model_version(src, src_meta.training_manifest_sha256))
    save_torch_model(tmp_path / "stage3_ca_void_CRH3_to_CRH2.pt", m3, meta3)
    est = DegreeEstimator.from_directory(tmp_path, stage2_vehicles=["CRH3"])  # the paper's case: labels for CRH3
    m, stage, mismatch = est.select("ca_void", "CRH2")
    assert m.path == src and stage == "resnet" and mismatch
    run, spec, twin = _ca_run(tiny_dataset)
    start = spec.defect["start_m"]
    e = est.estimate("ca_void", start, _blocks(run, 250, "CRH2"), _reference(twin, start - 1.0, 8.0),
                     reference_speed_mps=twin.speed_mps)
    third = next(x for x in est.models if x.stage == 3)
    assert e.model_vehicle_type == "CRH3" and e.transfer_declined_by == third.version
    j = int(np.flatnonzero(d.run_id == spec.run_id)[0])
    with torch.no_grad():
        assert e.label == int(m2(torch.as_tensor(d.X[j:j + 1])).argmax())  # the source model's reading
    report = DegreeAttacher._with_degree(Defect(defect_type="ca_mortar_disengagement", severity_level=1,
                                                mileage_start_m=start, mileage_end_m=start + 3.25, confidence=0.9, stage="svm",
                                                vehicle_type="CRH2"), e)
    assert report.evidence["degree_transfer_declined"] == 1.0 and report.stage == "resnet"
    # on CRH3 itself nothing is declined; with the choices off the stage-3 model reads CRH2
    assert est.select("ca_void", "CRH3")[0].path == src
    assert est.estimate("ca_void", start, _blocks(run, 250, "CRH3"), _reference(twin, start - 1.0, 8.0),
                        reference_speed_mps=twin.speed_mps).transfer_declined_by == ""
    off = DegreeEstimator.from_directory(tmp_path, stage2_vehicles=["CRH3"], transfer_choices=False)
    assert off.select("ca_void", "CRH2")[1] == "transfer"
    # a stage-3 file whose source is not among the models keeps its vehicle
    alone = tmp_path / "alone"
    alone.mkdir()
    (alone / "stage3_ca_void_CRH3_to_CRH2.pt").write_bytes((tmp_path / "stage3_ca_void_CRH3_to_CRH2.pt").read_bytes())
    assert DegreeEstimator.from_directory(alone).select("ca_void", "CRH2")[1] == "transfer"


def test_estimator_refuses_blocks_that_do_not_cover_the_span(tiny_dataset, model_dir):
    out, *_ = model_dir
    est = DegreeEstimator.from_directory(out)
    run, spec, twin = _ca_run(tiny_dataset)
    blocks = _blocks(run, 250, "CRH3")
    ref = _reference(twin, spec.defect["start_m"] - 1, 8.0)
    with pytest.raises(ValueError, match="blocks cover"):
        est.estimate("ca_void", spec.defect["start_m"], blocks[:3], ref, reference_speed_mps=twin.speed_mps)
    with pytest.raises(ValueError, match="not contiguous"):
        concatenate_blocks([blocks[0], blocks[2]])
    with pytest.raises(ValueError, match="reference_speed_mps"):
        est.estimate("ca_void", spec.defect["start_m"], blocks, ref)


def test_a_track_reference_of_the_healthy_run_gives_the_same_estimate_as_reference_arrays(tiny_dataset, model_dir):
    from rail_features.reference import TrackReference

    out, *_ = model_dir
    est = DegreeEstimator.from_directory(out)
    run, spec, twin = _ca_run(tiny_dataset)
    start = spec.defect["start_m"]
    blocks = _blocks(run, 250, "CRH3")
    mil = twin.wheelset_mileage()
    track_ref = TrackReference.from_arrays(list(mil), [twin.accel[2 * w] for w in range(4)],
                                           [twin.accel[2 * w + 1] for w in range(4)], twin.sample_rate_hz)
    a = est.estimate("ca_void", start, blocks, _reference(twin, start - 1.0, 8.0), reference_speed_mps=twin.speed_mps)
    b = est.estimate("ca_void", start, blocks, track_ref)
    # an untrained model: confidence ~0.1, so 1 % relative is a tight check of the input
    assert b.label == a.label and b.confidence == pytest.approx(a.confidence, rel=0.01)


TINY_CORRUGATION = {
    "name": "degree_tiny_corrugation", "seed": 11, "vehicles": ["CRH3"], "psds": ["chinese_hsr"],
    "speeds_kmh": [300], "seeds_per_speed": 1, "sampling_hz": 5000,
    "track": {"length_m": 32, "defect_start_m": 4}, "healthy_twins": True,
    "defects": {"rail_corrugation": {"depth_mm": [0.08], "wavelength_m": [0.15], "length_m": 6, "rail": "both"}},
}


def test_a_gain_normalised_corrugation_model_carries_its_gain_and_streams_its_training_input(tmp_path):
    from rail_detect.corrugation_gain import CorrugationGain
    from rail_detect.model_store import ModelFileError, load_torch_model

    generate(SweepConfig.from_mapping(TINY_CORRUGATION), tmp_path / "ds", workers=1, progress=False, shard_size=4)
    speeds, lams = (60.0, 75.0, 90.0, 105.0), (0.20, 0.15, 0.12, 0.10)
    log_g = (np.log(3e4) + 0.01 * np.asarray(speeds)[None, :, None] - 0.1 / np.asarray(lams)[None, None, :]
             + np.zeros((4, 1, 1)))
    gain = CorrugationGain("CRH3", (1, 2, 3, 4), speeds, lams, log_g)
    span = DegreeSpanConfig(span_length_m=8.0, span_before_m=1.0, samples=512, noise_percent=0.0,
                            wavelength_method="spectral_peak", measured_minus_reference=True, gain_normalise=True)
    with pytest.raises(ValueError, match=r"no corrugation gain for vehicles \['CRH3'\]"):
        build_degree_data(tmp_path / "ds", "corrugation", span, progress=False)
    d = build_degree_data(tmp_path / "ds", "corrugation", span, progress=False, gains={"CRH3": gain})
    assert d.wavelength_m == pytest.approx(0.15, rel=0.02)
    st = DegreeTrainSettings(width=4, fc_dims=(16, 8))
    torch.manual_seed(0)
    m2 = build_model("proposed", "corrugation", 4, st).eval()
    path = tmp_path / "stage2_corrugation_CRH3.pt"
    save_torch_model(path, m2, stage2_metadata(m2, d, "CRH3", {}, st))
    assert CorrugationGain.from_dict(read_metadata(path).extra["corrugation_gain"]) == gain
    with Dataset(tmp_path / "ds") as ds:
        i = next(k for k, s in enumerate(ds.specs) if s.label == "rail_corrugation")
        run, spec, twin = ds[i], ds.specs[i], ds[ds.twin_of(i)]
    start = spec.defect["start_m"]
    e = DegreeEstimator([path]).estimate("rail_corrugation", start, _blocks(run, 500, "CRH3"),
                                         _reference(twin, start - 1.0, 8.0), reference_speed_mps=twin.speed_mps)
    with torch.no_grad():
        p = torch.softmax(m2(torch.as_tensor(d.X[:1])), 1)[0].numpy()
    assert e.label == int(p.argmax()) and e.confidence == pytest.approx(float(p.max()), rel=1e-3)
    # the gain the model carries is offered to stage 1 for the vehicle it was trained for
    assert DegreeEstimator([path]).corrugation_gains() == {"CRH3": gain}
    # a model file that lost its gain is refused with the reason
    _, meta = load_torch_model(path)
    meta.extra.pop("corrugation_gain")
    save_torch_model(tmp_path / "stage2_corrugation_nogain.pt", m2, meta)
    with pytest.raises(ModelFileError, match="without extra.corrugation_gain"):
        DegreeEstimator([tmp_path / "stage2_corrugation_nogain.pt"]).estimate(
            "rail_corrugation", start, _blocks(run, 500, "CRH3"), _reference(twin, start - 1.0, 8.0),
            reference_speed_mps=twin.speed_mps)


def _jitter_model(dataset, out_dir, seed: int, **span_options):
    """(data, model) of a CA model trained-shaped for a start uncertain by 0.5 m, saved in ``out_dir``."""
    from dataclasses import replace

    span = replace(SPAN, span_before_m=1.5, start_jitter_m=0.5, measured_minus_reference=True,
                   **{"reference_rms_normalise": True, **span_options})
    d = build_degree_data(dataset, "ca_void", span, progress=False)
    st = DegreeTrainSettings(width=4, fc_dims=(16, 8))
    torch.manual_seed(seed)
    m2 = build_model("proposed", "ca_void", 4, st).eval()
    save_torch_model(out_dir / "stage2_ca_void_CRH3.pt", m2, stage2_metadata(m2, d, "CRH3", {}, st))
    return d, m2


def test_a_model_trained_for_an_uncertain_start_reads_its_training_input_from_the_stream(tiny_dataset, tmp_path):
    """Trained with ``start_jitter_m`` > 0, a model learnt from spans cut out of inputs built with
    margins; the stream path builds the same margins and cuts the same span from them."""
    from dataclasses import replace

    d, m2 = _jitter_model(tiny_dataset, tmp_path, 0)
    span = d.config
    est = DegreeEstimator.from_directory(tmp_path)
    run, spec, twin = _ca_run(tiny_dataset)
    start = spec.defect["start_m"]
    # the buffer must hold the margins: 1.5 m + 0.5 m ahead of the defect, 8 m + 2 x 0.5 m in all
    lo, hi = est.span_of("ca_void", start, "CRH3")
    assert (lo, hi) == pytest.approx((start - 2.0, start + 7.0), abs=1e-9)
    blocks = _blocks(run, 250, "CRH3")
    x, model, stage, _ = est.input_of("ca_void", start, blocks, _reference(twin, lo, hi - lo),
                                      reference_speed_mps=twin.speed_mps)
    j = int(np.flatnonzero(d.run_id == spec.run_id)[0])
    trained = d.centred().X[j]
    assert x.shape == trained.shape == (4, 5, 512) and x.dtype == np.float32 and stage == "resnet"
    np.testing.assert_allclose(x, trained, rtol=0, atol=1e-5 * float(np.abs(trained).max()))
    # the span built without the margins (what the stream path read before) is another input:
    # the band-limited resampling depends on the length of the record it resamples
    plain = build_degree_data(tiny_dataset, "ca_void", replace(span, start_jitter_m=0.0), progress=False).X[j]
    # (here 0.4 % RMS; 1-5 % on the shipped fastener models' spans at 10 kHz)
    assert float(np.abs(plain - trained).max()) > 100 * 1e-5 * float(np.abs(trained).max())
    e = est.estimate("ca_void", start, blocks, _reference(twin, lo, hi - lo), reference_speed_mps=twin.speed_mps)
    with torch.no_grad():
        p = torch.softmax(m2(torch.as_tensor(trained[None])), 1)[0].numpy()
    assert e.label == int(p.argmax()) and e.confidence == pytest.approx(float(p.max()), rel=1e-4)
    # the estimate is for the span proper
    assert e.span_start_m == pytest.approx(start - 1.5) and e.span_length_m == 8.0
    # blocks that hold the span proper but not its margins are refused
    ahead = next(k for k, b in enumerate(blocks) if b.mileage_m > lo + 0.1)
    with pytest.raises(ValueError, match="blocks cover"):
        est.input_of("ca_void", start, blocks[ahead:], _reference(twin, lo, hi - lo), reference_speed_mps=twin.speed_mps)


def test_a_model_on_the_low_passed_residual_reads_its_training_input_from_the_stream(tiny_dataset, tmp_path):
    """``residual_lowpass_m`` filters the residual of the whole build, margins included, before the
    crop: the stream path filters the same build, so it reads the training input, and not the
    residual unfiltered or filtered after the cut."""
    from rail_detect.degree_data import lowpass_residual

    d, m2 = _jitter_model(tiny_dataset, tmp_path, 0, reference_rms_normalise=False, residual_lowpass_m=2.0)
    assert read_metadata(tmp_path / "stage2_ca_void_CRH3.pt").extra["span"]["residual_lowpass_m"] == 2.0
    est = DegreeEstimator.from_directory(tmp_path)
    run, spec, twin = _ca_run(tiny_dataset)
    start = spec.defect["start_m"]
    lo, hi = est.span_of("ca_void", start, "CRH3")
    x, _, _, _ = est.input_of("ca_void", start, _blocks(run, 250, "CRH3"), _reference(twin, lo, hi - lo),
                              reference_speed_mps=twin.speed_mps)
    j = int(np.flatnonzero(d.run_id == spec.run_id)[0])
    trained = d.centred().X[j]
    np.testing.assert_allclose(x, trained, rtol=0, atol=1e-5 * float(np.abs(trained).max()))
    plain = build_degree_data(tiny_dataset, "ca_void", replace(d.config, residual_lowpass_m=None),
                              progress=False)
    unfiltered = plain.centred().X[j]
    np.testing.assert_allclose(x[:, :3], unfiltered[:, :3], rtol=0, atol=1e-5 * float(np.abs(trained).max()))
    scale = float(np.abs(trained[:, 3:]).max())
    assert float(np.abs(x[:, 3:] - unfiltered[:, 3:]).max()) > 0.5 * scale  # (measured: 2.2)
    after_cut = lowpass_residual(unfiltered[:, 3:], d.config.span_length_m / d.config.samples, 2.0)
    assert float(np.abs(x[:, 3:] - after_cut).max()) > 0.02 * scale  # (measured: 0.08)


def test_start_shift_averaging_reads_the_training_crops_at_the_shifted_starts(tiny_dataset, tmp_path):
    """A model trained for an uncertain start averages its class probabilities over the crops a
    training run would cut at the shifted starts; the shifts must lie within its margins."""
    from rail_detect.degree_estimator import shift_samples
    from rail_detect.degree_model_evaluation import shift_averaged_labels

    d, m2 = _jitter_model(tiny_dataset, tmp_path, 3)
    span = d.config
    shifts = (-0.25, 0.0, 0.25)
    est = DegreeEstimator.from_directory(tmp_path, start_shifts_m={"ca_void": shifts})
    run, spec, twin = _ca_run(tiny_dataset)
    start = spec.defect["start_m"]
    lo, hi = est.span_of("ca_void", start, "CRH3")
    blocks, ref = _blocks(run, 250, "CRH3"), _reference(twin, lo, hi - lo)
    xs, _, _, _, used = est.inputs_of("ca_void", start, blocks, ref, reference_speed_mps=twin.speed_mps)
    ks = shift_samples(shifts, span)
    assert used == shifts and list(ks) == [-16, 0, 16] and xs.shape == (3, 4, 5, 512)
    j = int(np.flatnonzero(d.run_id == spec.run_id)[0])
    for x, k in zip(xs, ks):  # each crop is the training crop at that start, normalised by its own reference
        crop = d.crops(np.full(len(d), d.margin + k)).X[j]
        np.testing.assert_allclose(x, crop, rtol=0, atol=1e-5 * float(np.abs(crop).max()))
    assert float(np.abs(xs[0] - xs[2]).max()) > 1e-2 * float(np.abs(xs[1]).max())  # other inputs indeed
    with torch.no_grad():
        p = torch.softmax(m2(torch.as_tensor(xs)), 1).mean(0).numpy()
    e = est.estimate("ca_void", start, blocks, ref, reference_speed_mps=twin.speed_mps)
    assert e.start_shifts_m == shifts and e.label == int(p.argmax())
    assert e.confidence == pytest.approx(float(p.max()), rel=1e-4)
    # the saved-model evaluation averages the same crops
    offsets = np.full(len(d), d.margin)
    assert shift_averaged_labels(m2, d, offsets, ks)[j] == e.label
    # one read, as before, with [0]; the default is one read too
    one = DegreeEstimator.from_directory(tmp_path, start_shifts_m=[0.0])
    assert one.estimate("ca_void", start, blocks, ref, reference_speed_mps=twin.speed_mps).start_shifts_m == (0.0,)
    assert DegreeEstimator.from_directory(tmp_path).shifts_of(one.models[0]) == (0.0,)
    with pytest.raises(ValueError, match=r"start_shifts_m\['ca_void'\].*within \+-0.5 m"):
        DegreeEstimator.from_directory(tmp_path, start_shifts_m=[-1.0, 0.0, 1.0]).estimate(
            "ca_void", start, blocks, ref, reference_speed_mps=twin.speed_mps)
    with pytest.raises(ValueError, match="unknown degree key 'fasteners'"):
        DegreeEstimator.from_directory(tmp_path, start_shifts_m={"fasteners": [0.0]})


def test_a_model_trained_on_exact_starts_reads_once_whatever_the_shifts(tiny_dataset, model_dir):
    out, _, _, _ = model_dir
    est = DegreeEstimator.from_directory(out, start_shifts_m=[-0.5, 0.0, 0.5])
    assert {est.shifts_of(m) for m in est.models} == {(0.0,)}


SIDES = {**TINY, "name": "degree_sides_est", "speeds_kmh": [300], "axle_box_sides": True,
         "defects": {"fastener_looseness": {"count": [3], "rail": ["left"]}}}
SIDE_SPAN = DegreeSpanConfig(span_length_m=8.0, span_before_m=1.0, samples=512, noise_percent=0.0, side_channels=True)


def _sided_blocks(run, chunk: int, vehicle_type: str) -> list[AccelerationBlock]:
    """The stream of a run with one sensor per axle box: left / right vertical from the dataset's
    axle-box channels; both boxes' lateral is the wheelset's (a rigid wheelset, no noise)."""
    nw = len(run.wheelset_offsets_m)
    rows = []
    for w in range(nw):
        lat = run.accel[2 * w + 1]
        rows += [run.accel[2 * nw + 2 * w], lat, run.accel[2 * nw + 2 * w + 1], lat]
    names = tuple(f"wheelset_{w}/{s}/{d}" for w in range(1, nw + 1) for s in ("left", "right")
                  for d in ("vertical", "lateral"))
    out = []
    for k, i in enumerate(range(0, run.accel.shape[1], chunk)):
        out.append(AccelerationBlock(
            data=np.stack(rows)[:, i:i + chunk], channels=names, sample_rate_hz=run.sample_rate_hz,
            mileage_m=run.start_mileage_m + run.speed_mps * i / run.sample_rate_hz, speed_mps=run.speed_mps,
            wheelset_offsets_m=run.wheelset_offsets_m, sequence=k, vehicle_type=vehicle_type))
    return out


def test_a_side_channel_model_reads_a_stream_with_a_sensor_per_axle_box_as_it_was_trained(tmp_path_factory):
    """The node's path from sided blocks and a sided reference gives the training input; a stream
    with one sensor per wheelset falls back to the model without side channels, and a side model
    alone refuses it, naming what is missing."""
    from rail_detect.degree_estimator import has_axle_box_sides, wheelset_records_of
    from rail_features.reference import TrackReference

    root = tmp_path_factory.mktemp("sides") / "ds"
    generate(SweepConfig.from_mapping(SIDES), root, workers=1, progress=False, shard_size=4)
    d7 = build_degree_data(root, "fastener_looseness", SIDE_SPAN, progress=False)
    d5 = build_degree_data(root, "fastener_looseness", replace(SIDE_SPAN, side_channels=False), progress=False)
    st = DegreeTrainSettings(width=4, fc_dims=(16, 8))
    out = tmp_path_factory.mktemp("side_models")
    torch.manual_seed(0)
    m7 = build_model("proposed", "fastener_looseness", 4, st, in_channels=7).eval()
    save_torch_model(out / "stage2_fastener_looseness_CRH3_sides.pt", m7, stage2_metadata(m7, d7, "CRH3", {}, st))
    m5 = build_model("proposed", "fastener_looseness", 4, st).eval()
    save_torch_model(out / "stage2_fastener_looseness_CRH3.pt", m5, stage2_metadata(m5, d5, "CRH3", {}, st))
    est = DegreeEstimator.from_directory(out)
    assert est.select("fastener_looseness", "CRH3", axle_box_sides=True)[0].path.name.endswith("_sides.pt")
    assert est.select("fastener_looseness", "CRH3")[0].path.name == "stage2_fastener_looseness_CRH3.pt"

    with Dataset(root) as ds:
        i = next(k for k, s in enumerate(ds.specs) if s.label == "fastener_looseness")
        run, spec, twin = ds[i], ds.specs[i], ds[ds.twin_of(i)]
    start = spec.defect["start_m"]
    blocks = _sided_blocks(run, 250, "CRH3")
    plain = _blocks(replace(run, accel=run.accel[:8], channels=run.channels[:8]), 250, "CRH3")   # one per wheelset
    assert has_axle_box_sides(blocks[0].channels) and not has_axle_box_sides(plain[0].channels)
    # the reference as the training path cuts it from the twin: vertical, lateral, side half-difference
    half = 0.5 * (twin.accel[8::2].astype(float) - twin.accel[9::2])
    rows = np.stack([twin.accel[0:8:2], twin.accel[1:8:2], half], axis=1).reshape(12, -1)
    from rail_detect.degree_data import wheelset_span_records
    ref3 = wheelset_span_records(rows, twin.sample_rate_hz, twin.speed_mps, twin.start_mileage_m,
                                 twin.wheelset_offsets_m, start - 1.0, 8.0)
    x, chosen, stage, _ = est.input_of("fastener_looseness", start, blocks, ref3, reference_speed_mps=twin.speed_mps)
    assert chosen.path.name.endswith("_sides.pt") and x.shape == (4, 7, 512)
    j = int(np.flatnonzero(d7.run_id == spec.run_id)[0])
    scale = np.abs(d7.X[j]).max()
    np.testing.assert_allclose(x, d7.X[j], atol=1e-5 * scale)
    # a reference recorded with a sensor per axle box serves it too
    ref = TrackReference.from_blocks(_sided_blocks(twin, 250, "CRH3"))
    assert ref.has_side_difference
    e = est.estimate("fastener_looseness", start, blocks, ref, reference_speed_mps=twin.speed_mps)
    assert e.model_version.startswith("stage2_fastener_looseness_CRH3_sides@") and e.stage == "resnet"
    # the same stream read by a model without side channels: the mean of the two boxes is the wheelset
    rec = wheelset_records_of(np.concatenate([b.data for b in blocks], axis=1), blocks[0].channels, 4, False)
    np.testing.assert_allclose(rec[0::2], run.accel[0:8:2], atol=1e-5 * np.abs(run.accel).max())
    plain_est = DegreeEstimator([out / "stage2_fastener_looseness_CRH3.pt"])
    x5, *_ = plain_est.input_of("fastener_looseness", start, blocks, ref3[:, :2], reference_speed_mps=twin.speed_mps)
    np.testing.assert_allclose(x5, d5.X[j], atol=1e-5 * scale)
    side_only = DegreeEstimator([out / "stage2_fastener_looseness_CRH3_sides.pt"])
    with pytest.raises(ValueError, match="read the axle boxes' side channels; the stream has one sensor per wheelset"):
        side_only.estimate("fastener_looseness", start, plain, ref,
                           reference_speed_mps=twin.speed_mps)



def test_flat_substitutes_take_the_nearest_healthy_wheelset_of_the_same_bogie_first():
    from rail_detect.degree_estimator import flat_substitutes

    assert flat_substitutes({2}, 4) == {2: 1}
    assert flat_substitutes({1}, 4) == {1: 2}
    assert flat_substitutes({3}, 4) == {3: 4}
    assert flat_substitutes({3, 4}, 4) == {3: 2, 4: 2}     # whole rear bogie flat: the nearest ahead
    assert flat_substitutes({1, 2}, 4) == {1: 3, 2: 3}
    assert flat_substitutes({1, 2, 3, 4}, 4) == {}           # nothing healthy to read instead
    assert flat_substitutes({6}, 4) == {} and flat_substitutes([], 4) == {}
    with pytest.raises(ValueError, match="1-based"):
        flat_substitutes({0}, 4)
    with pytest.raises(ValueError, match="n_wheelsets"):
        flat_substitutes({1}, 0)


def _with_impacts(blocks, wheelset: int, period_s: float = 0.034, amplitude: float = 400.0):
    """The blocks with a train of decaying impacts (a flat's signature) on one wheelset's channels."""
    out = []
    for b in blocks:
        data = np.array(b.data, dtype=np.float64)
        t = (b.mileage_m / b.speed_mps) + np.arange(b.samples) / b.sample_rate_hz
        phase = np.mod(t, period_s)
        data[2 * (wheelset - 1):2 * wheelset] += amplitude * np.exp(-phase / 0.002) * np.cos(2 * np.pi * 600 * phase)
        out.append(replace(b, data=data))
    return out


def test_a_flat_wheelset_is_read_from_its_stand_in_so_its_impacts_never_reach_the_degree_input(tiny_dataset,
                                                                                               model_dir):
    out, *_ = model_dir
    est = DegreeEstimator.from_directory(out, flat_stand_in=True)
    run, spec, twin = _ca_run(tiny_dataset)
    start = spec.defect["start_m"]
    blocks = _blocks(run, 250, "CRH3")
    ref = _reference(twin, start - 1.0, 8.0)
    clean, *_ = est.input_of("ca_void", start, blocks, ref, twin.speed_mps)
    x, *_ = est.input_of("ca_void", start, blocks, ref, twin.speed_mps, flat_wheelsets=[2])
    np.testing.assert_array_equal(x[1], x[0])              # wheelset 2's rows are wheelset 1's
    assert not np.allclose(clean[1], clean[0])
    flat_blocks = _with_impacts(blocks, wheelset=2)
    e_flat = est.estimate("ca_void", start, flat_blocks, ref, twin.speed_mps, flat_wheelsets=[2])
    e_clean = est.estimate("ca_void", start, blocks, ref, twin.speed_mps, flat_wheelsets=[2])
    assert e_flat.substituted_wheelsets == ((2, 1),) and e_flat.unreplaced_flat_wheelsets == ()
    assert (e_flat.label, e_flat.confidence) == (e_clean.label, e_clean.confidence)
    # without the stand-in the impacts are read: the input changes, and the estimate says so
    off = DegreeEstimator.from_directory(out)                  # the default: no stand-in
    x_off, *_ = off.input_of("ca_void", start, flat_blocks, ref, twin.speed_mps, flat_wheelsets=[2])
    assert np.abs(x_off[1] - clean[1]).max() > 1.0
    e_off = off.estimate("ca_void", start, flat_blocks, ref, twin.speed_mps, flat_wheelsets=[2])
    assert e_off.substituted_wheelsets == () and e_off.unreplaced_flat_wheelsets == (2,)


def _flat_trained(meta, runs: int = 1):
    """Metadata that says the model learnt from ``runs`` training runs with a flat wheel."""
    return replace(meta, extra={**meta.extra, "wheel_flat_runs": runs})


def test_a_model_trained_with_wheel_flats_reads_only_a_vehicle_with_a_flat_wheelset(tiny_dataset, model_dir, tmp_path):
    import shutil

    out, d, m2, m3 = model_dir
    for f in ("stage2_ca_void_CRH3.pt", "stage3_ca_void_CRH3_to_CRH2.pt"):
        shutil.copy(out / f, tmp_path / f)
    st = DegreeTrainSettings(width=4, fc_dims=(16, 8))
    meta = stage2_metadata(m3, d, "CRH3", {}, st)
    assert meta.extra["wheel_flat_runs"] == 0          # the tiny sweep has no flat wheels
    save_torch_model(tmp_path / "stage2_ca_void_CRH3_wheel_flat.pt", m3, _flat_trained(meta))
    est = DegreeEstimator.from_directory(tmp_path)
    clean, flat = "stage2_ca_void_CRH3.pt", "stage2_ca_void_CRH3_wheel_flat.pt"
    assert est.choose("ca_void", "CRH3")[0].path.name == clean
    assert est.choose("ca_void", "CRH3", flat_wheelsets=[2])[0].path.name == flat
    assert est.choose("ca_void", "CRH3", flat_wheelsets=[5])[0].path.name == clean   # beyond the 4 it reads
    assert est.choose("ca_void", "CRH2", flat_wheelsets=[2])[0].path.name == "stage3_ca_void_CRH3_to_CRH2.pt"
    off = DegreeEstimator.from_directory(tmp_path, flat_models=False)
    assert off.choose("ca_void", "CRH3", flat_wheelsets=[2])[0].path.name == clean
    # the flat-trained model reads the flat wheelset as it is, as it learnt, even with the stand-in on
    run, spec, twin = _ca_run(tiny_dataset)
    start = spec.defect["start_m"]
    blocks, ref = _blocks(run, 250, "CRH3"), _reference(twin, start - 1.0, 8.0)
    for e_est in (est, DegreeEstimator.from_directory(tmp_path, flat_stand_in=True)):
        e = e_est.estimate("ca_void", start, blocks, ref, twin.speed_mps, flat_wheelsets=[2])
        assert e.flat_model and e.model_version.startswith("stage2_ca_void_CRH3_wheel_flat@")
        assert e.substituted_wheelsets == () and e.unreplaced_flat_wheelsets == (2,)
        j = int(np.flatnonzero(d.run_id == spec.run_id)[0])
        with torch.no_grad():
            p = torch.softmax(m3(torch.as_tensor(d.X[j:j + 1])), 1)[0].numpy()
        assert e.label == int(p.argmax()) and e.confidence == pytest.approx(float(p.max()), rel=1e-4)
    e = est.estimate("ca_void", start, blocks, ref, twin.speed_mps)
    assert not e.flat_model and e.model_version.startswith("stage2_ca_void_CRH3@")
    # a directory of flat-trained models only: they are all there is, so a clean vehicle gets them
    only = tmp_path / "only"
    only.mkdir()
    shutil.copy(tmp_path / flat, only / flat)
    assert DegreeEstimator.from_directory(only).choose("ca_void", "CRH3")[0].path.name == flat


def test_the_shipped_stage3_files_carry_their_choice_and_the_paper_case_follows_it():
    """Labels for one vehicle only: the other is read as each shipped stage-3 file's recorded choice
    says (README_degree, "Adapt or not, without target labels")."""
    est = DegreeEstimator.from_directory(None, stage2_vehicles=["CRH2"])
    for m in est.models:
        if m.stage == 3:
            assert m.metadata.extra["transfer_choice"]["chosen"] in ("adapted", "not transfer"), m.path.name
    expected = {"corrugation": ("stage2_corrugation_CRH2.pt", "resnet", True),
                "ca_void": ("stage2_ca_void_CRH2.pt", "resnet", True),
                "fastener_looseness": ("stage3_fastener_looseness_CRH2_to_CRH3.pt", "transfer", False)}
    for defect, (name, stage, mismatch) in expected.items():
        m, s, mm = est.select(defect, "CRH3")
        assert (m.path.name, s, mm) == (name, stage, mismatch), defect
    off = DegreeEstimator.from_directory(None, stage2_vehicles=["CRH2"], transfer_choices=False)
    assert off.select("corrugation", "CRH3")[0].path.name == "stage3_corrugation_CRH2_to_CRH3.pt"
