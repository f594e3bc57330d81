"""Stage-2 inputs from real (simulated) dataset runs: shapes, passage order, alignment, padding."""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from rail_detect.degree_classes import DEGREE_CLASSES
from rail_detect.degree_data import (DegreeSpanConfig, build_degree_data, held_out_split,
                                     wheelset_span_records)
from rail_sim.dataset.factory import generate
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
    """Two CA-void runs (250 and 350 km/h) with their twins, 2.5 kHz, 32 m of track."""
    out = tmp_path_factory.getbasetemp() / "degree_tiny"
    generate(SweepConfig.from_mapping(TINY), out, workers=1, progress=False, shard_size=4)
    return out


def test_inputs_from_dataset_runs_have_the_stage2_shape_labels_and_grouping_keys(tiny_dataset):
    d = build_degree_data(tiny_dataset, "ca_void", SPAN, progress=False)
    assert d.X.shape == (2, 4, 5, 512) and d.X.dtype == np.float32
    assert d.y.tolist() == [DEGREE_CLASSES["ca_void"].label_of(3.25)] * 2
    assert sorted(d.speed_kmh.tolist()) == [250.0, 350.0]
    assert len(set(d.irregularity_seed.tolist())) == 2
    assert np.all(d.wavelength_m == 0) and np.all(d.X[:, :, 0] == 0)  # no corrugation: zero channel
    # the 8 m span lies inside every wheelset's record at both speeds: no padding anywhere
    assert np.all(np.abs(d.X[:, :, 1:, -8:]).max(axis=-1) > 0)
    assert d.fs_hz == 2500.0


def test_the_void_response_sits_at_the_same_span_sample_at_both_speeds(tiny_dataset):
    """Space alignment: the defect is at one mileage, so at one input sample, whatever the speed."""
    d = build_degree_data(tiny_dataset, "ca_void", SPAN, progress=False)
    diff = np.abs(d.X[:, :, 3] - d.X[:, :, 1])  # measured - reference vertical, (runs, wheelsets, L)
    energy = np.cumsum(diff ** 2, axis=-1)
    centre = np.argmax(energy >= 0.5 * energy[..., -1:], axis=-1)  # energy centroid sample
    # the void spans 1..4.25 m of the 8 m span: its response is centred inside it for every wheelset
    assert np.all((centre > 1.0 / 8 * 512) & (centre < 4.25 / 8 * 512))
    assert np.all(np.abs(centre[0] - centre[1]) < 0.06 * 512)
    # and the defect adds energy against the healthy twin
    assert np.all(energy[..., -1] > 0)


def test_wheelset_records_start_where_each_wheelset_enters_the_span():
    fs, v, mil0 = 1000.0, 50.0, 100.0
    offsets = np.array([0.0, 2.5, 17.5, 20.0])
    n = 2000
    ref_point = mil0 + v * np.arange(n) / fs
    accel = np.repeat(ref_point[None] - offsets[:, None], 2, axis=0)  # each channel = its wheelset mileage
    rec = wheelset_span_records(accel, fs, v, mil0, offsets, span_start=130.0, span_length_m=5.0)
    assert rec.shape == (4, 2, int(5.0 * fs / v) + 2)
    np.testing.assert_allclose(rec[:, :, 0], 130.0, atol=v / fs)
    np.testing.assert_allclose(rec[:, 0, 100] - rec[:, 0, 0], 5.0, atol=1e-9)
    # a span past the end of the record is zero-padded
    late = wheelset_span_records(accel, fs, v, mil0, offsets, span_start=170.0, span_length_m=20.0)
    assert np.all(late[3, :, -5:] == 0) and np.all(late[0, :, -5:] != 0)
    with pytest.raises(ValueError, match="before the record starts"):
        wheelset_span_records(accel, fs, v, mil0, offsets, span_start=90.0, span_length_m=5.0)


def test_lower_sampling_rates_are_decimated_from_the_dataset(tiny_dataset):
    d = build_degree_data(tiny_dataset, "ca_void", DegreeSpanConfig(**{**SPAN.to_dict(), "sampling_hz": 1250.0}),
                          progress=False)
    assert d.fs_hz == 1250.0 and d.X.shape == (2, 4, 5, 512)
    with pytest.raises(ValueError, match="integer"):
        build_degree_data(tiny_dataset, "ca_void", DegreeSpanConfig(**{**SPAN.to_dict(), "sampling_hz": 1000.0}),
                          progress=False)


def test_held_out_split_keeps_speeds_and_seeds_apart_and_bad_requests_fail(tiny_dataset):
    d = build_degree_data(tiny_dataset, "ca_void", SPAN, progress=False)
    train, test = held_out_split(d, [350])
    assert d.speed_kmh[test].tolist() == [350.0] and d.speed_kmh[train].tolist() == [250.0]
    assert not set(d.irregularity_seed[test]) & set(d.irregularity_seed[train])
    with pytest.raises(ValueError, match="some but not all"):
        held_out_split(d, [300])
    with pytest.raises(ValueError, match="defect must be one of"):
        build_degree_data(tiny_dataset, "squat", SPAN, progress=False)
    with pytest.raises(ValueError, match="no generated rail_corrugation runs"):
        build_degree_data(tiny_dataset, "corrugation", SPAN, progress=False)
    with pytest.raises(ValueError, match="alignment"):
        DegreeSpanConfig(alignment="sideways")


def test_input_recombination_is_invertible_and_the_reference_scale_is_removed_per_input():
    from rail_detect.degree_data import transform_input

    x = np.random.default_rng(0).normal(size=(3, 4, 5, 64)).astype(np.float32)
    x[1] = 10.0 * x[0]  # the same run, faster: every acceleration larger
    x[1, :, 0] = x[0, :, 0]
    cfg = DegreeSpanConfig(measured_minus_reference=True, reference_rms_normalise=True)
    y = transform_input(x, cfg)
    np.testing.assert_allclose(np.sqrt((y[:, :, 1:3] ** 2).mean(axis=(1, 2, 3))), 1.0, rtol=1e-5)
    np.testing.assert_allclose(y[0], y[1], rtol=1e-5, atol=1e-6)  # scale gone, shape kept
    np.testing.assert_allclose(transform_input(x[2], cfg), y[2], rtol=1e-6)  # one input = one row of a stack
    rms = np.sqrt((x[:, :, 1:3] ** 2).mean(axis=(1, 2, 3)))[:, None, None, None]
    np.testing.assert_allclose(y[:, :, 3:5] * rms + x[:, :, 1:3], x[:, :, 3:5], rtol=1e-4, atol=1e-5)
    np.testing.assert_array_equal(y[:, :, 0], x[:, :, 0])  # wavelength channel untouched
    assert transform_input(x, DegreeSpanConfig()) is x
    # with side channels (5: reference, 6: measured) the same recombination and scale act on them;
    # the scale is still the reference vertical and lateral RMS
    s = np.concatenate([x, 3.0 * x[:, :, 1:2], x[:, :, 3:4]], axis=2)
    ys = transform_input(s, cfg)
    np.testing.assert_allclose(ys[:, :, :5], y, rtol=1e-6)
    np.testing.assert_allclose(ys[:, :, 5] * rms[:, :, 0], 3.0 * x[:, :, 1], rtol=1e-4, atol=1e-5)
    np.testing.assert_allclose(ys[:, :, 6] * rms[:, :, 0], x[:, :, 3] - 3.0 * x[:, :, 1], rtol=1e-4, atol=1e-4)


def _linear_gain(vehicle: str = "CRH3"):
    """A gain that cubic interpolation reproduces exactly: log G linear in V, 1 / lambda and w."""
    from rail_detect.corrugation_gain import CorrugationGain

    speeds = (60.0, 75.0, 90.0, 105.0)
    lams = (0.20, 0.15, 0.12, 0.10)
    w = np.arange(1, 5)[:, None, None]
    v = np.asarray(speeds)[None, :, None]
    k = 1.0 / np.asarray(lams)[None, None, :]
    log_g = np.log(2e5) + 0.01 * (v - 60.0) + 0.02 * (k - 5.0) + 0.1 * (w - 1)
    return CorrugationGain(vehicle, (1, 2, 3, 4), speeds, lams, log_g, 0.07)


def test_gain_normalisation_reads_the_corrugation_response_in_tenths_of_a_millimetre():
    from rail_detect.degree_data import GAIN_DEPTH_UNIT_M, gain_scale, transform_input

    gain = _linear_gain()
    speed, lam, depth_m = 80.0, np.array([0.13, 0.131, 0.129, 0.0]), 0.06e-3
    g_w = gain.gain(speed, 0.13, np.arange(1, 5))  # median of the positive estimates: 0.13 m
    expected_g = 2e5 * np.exp(0.01 * 20.0 + 0.02 * (1 / 0.13 - 5.0) + 0.1 * np.arange(4))
    np.testing.assert_allclose(g_w, expected_g, rtol=1e-9)
    s = np.linspace(0.0, 12.0, 512, endpoint=False)
    rng = np.random.default_rng(3)
    x = np.zeros((4, 5, 512), np.float32)
    x[:, 0] = lam[:, None]
    x[:, 1:3] = rng.normal(scale=5.0, size=(4, 2, 512))  # reference: the healthy track's response
    x[:, 3] = x[:, 1] + (depth_m * g_w)[:, None] * np.sin(2 * np.pi * s / 0.13)
    x[:, 4] = x[:, 2]
    cfg = DegreeSpanConfig(measured_minus_reference=True, gain_normalise=True)
    y = transform_input(x, cfg, gain=gain, speed_mps=speed, wavelength_m=lam)
    # the corrugation response of every wheelset reads depth / 0.1 mm = 0.6
    np.testing.assert_allclose(np.abs(y[:, 3]).max(axis=-1), depth_m / GAIN_DEPTH_UNIT_M, rtol=1e-3)
    np.testing.assert_array_equal(y[:, 0], x[:, 0])
    np.testing.assert_allclose(y[:, 1], x[:, 1] / (g_w * GAIN_DEPTH_UNIT_M)[:, None], rtol=1e-5)
    # a stack of inputs with their own speeds is one call
    stack = transform_input(np.stack([x, x]), cfg, gain=gain, speed_mps=np.array([speed, 90.0]),
                            wavelength_m=np.stack([lam, lam]))
    np.testing.assert_allclose(stack[0], y, rtol=1e-6)
    np.testing.assert_allclose(gain_scale(gain, 90.0, lam)[:, None] * x[:, 1], stack[1, :, 1], rtol=1e-5)
    with pytest.raises(ValueError, match="gain, speed_mps and wavelength_m"):
        transform_input(x, cfg)
    with pytest.raises(ValueError, match="positive wavelength"):
        transform_input(x, cfg, gain=gain, speed_mps=speed, wavelength_m=np.zeros(4))


def test_gain_normalisation_names_what_is_missing(tiny_dataset):
    cfg = DegreeSpanConfig(**{**SPAN.to_dict(), "gain_normalise": True})
    with pytest.raises(ValueError, match="corrugation model only"):
        build_degree_data(tiny_dataset, "ca_void", cfg, progress=False, gains={"CRH3": _linear_gain()})


def test_svm_feature_vectors_are_the_same_from_one_or_two_processes(tiny_dataset):
    from rail_detect.degree_pipeline import svm_features

    # FEA2 needs >= 256 samples: 12 m at 350 km/h and 2.5 kHz is 309
    span = DegreeSpanConfig(span_length_m=12.0, span_before_m=1.0, samples=256, noise_percent=2.0)
    d = build_degree_data(tiny_dataset, "ca_void", span, progress=False)
    names, one = svm_features(tiny_dataset, d, workers=1)
    names2, two = svm_features(tiny_dataset, d, workers=2)
    assert one.shape == (2, len(names)) and names2 == names and np.all(np.isfinite(one))
    np.testing.assert_array_equal(one, two)  # rows in the data's order, whatever the pool does
    assert not np.allclose(one[0], one[1])  # 250 and 350 km/h runs give different features


@pytest.fixture(scope="module")
def second_tiny_dataset(tmp_path_factory):
    """One more CA-void run (300 km/h, another sweep seed) with its twin."""
    out = tmp_path_factory.getbasetemp() / "degree_tiny_second"
    generate(SweepConfig.from_mapping({**TINY, "name": "degree_tiny_second", "seed": 8, "speeds_kmh": [300]}),
             out, workers=1, progress=False, shard_size=4)
    return out


def test_several_datasets_give_the_inputs_of_each_in_order(tiny_dataset, second_tiny_dataset):
    import os

    from rail_detect.degree_data import concat_degree_data, dataset_dirs

    a = build_degree_data(tiny_dataset, "ca_void", SPAN, progress=False)
    b = build_degree_data(second_tiny_dataset, "ca_void", SPAN, progress=False)
    both = build_degree_data([tiny_dataset, second_tiny_dataset], "ca_void", SPAN, progress=False)
    assert len(both) == len(a) + len(b) == 3
    np.testing.assert_array_equal(both.X, np.concatenate([a.X, b.X]))
    assert both.run_id.tolist() == a.run_id.tolist() + b.run_id.tolist()
    assert sorted(both.speed_kmh.tolist()) == [250.0, 300.0, 350.0]
    # the joined form the model metadata records names the same data
    assert both.dataset == os.pathsep.join([str(tiny_dataset), str(second_tiny_dataset)])
    assert dataset_dirs(both.dataset) == [str(tiny_dataset), str(second_tiny_dataset)]
    again = build_degree_data(both.dataset, "ca_void", SPAN, progress=False)
    np.testing.assert_array_equal(again.X, both.X)
    assert both.manifest() != a.manifest()
    train, test = held_out_split(both, [300.0])
    assert both.run_id[test].tolist() == b.run_id.tolist()
    with pytest.raises(ValueError, match="twice"):
        build_degree_data([tiny_dataset, tiny_dataset], "ca_void", SPAN, progress=False)
    with pytest.raises(ValueError, match="share run ids"):
        concat_degree_data([a, a])
    other = build_degree_data(second_tiny_dataset, "ca_void", DegreeSpanConfig(**{**SPAN.to_dict(), "samples": 256}),
                              progress=False)
    with pytest.raises(ValueError, match="config differs"):
        concat_degree_data([a, other])


def test_svm_features_find_each_run_in_its_own_dataset(tiny_dataset, second_tiny_dataset):
    from rail_detect.degree_pipeline import svm_features

    span = DegreeSpanConfig(span_length_m=12.0, span_before_m=1.0, samples=256, noise_percent=2.0)
    both = build_degree_data([tiny_dataset, second_tiny_dataset], "ca_void", span, progress=False)
    _, rows = svm_features(both.dataset, both)
    _, first = svm_features(tiny_dataset, build_degree_data(tiny_dataset, "ca_void", span, progress=False))
    _, second = svm_features(second_tiny_dataset,
                             build_degree_data(second_tiny_dataset, "ca_void", span, progress=False))
    np.testing.assert_array_equal(rows, np.concatenate([first, second]))


JITTER = DegreeSpanConfig(span_length_m=8.0, span_before_m=1.5, samples=512, noise_percent=0.0, start_jitter_m=0.5)


def test_start_jitter_is_validated_with_the_field_named():
    with pytest.raises(ValueError, match="start_jitter_m"):
        DegreeSpanConfig(span_length_m=8.0, start_jitter_m=-0.1)
    with pytest.raises(ValueError, match="start_jitter_m"):
        DegreeSpanConfig(span_length_m=8.0, start_jitter_m=4.5)
    with pytest.raises(ValueError, match="alignment 'space'"):
        DegreeSpanConfig(span_length_m=8.0, alignment="time", start_jitter_m=0.5)


def test_inputs_with_margins_centre_on_the_inputs_proper(tiny_dataset):
    """The margins are extra track on the same distance grid: the centred crop is the span the
    node reads for an exact start, and a crop at offset k is the span starting k samples later."""
    d = build_degree_data(tiny_dataset, "ca_void", JITTER, progress=False)
    m = JITTER.margin_samples
    assert m == 32 and d.margin == m and d.X.shape == (2, 4, 5, 512 + 2 * m)
    plain = build_degree_data(tiny_dataset, "ca_void", replace(JITTER, start_jitter_m=0.0), progress=False)
    c = d.centred()
    assert c.margin == 0 and c.X.shape == plain.X.shape
    # the same track samples, up to the band-limited resampling of a record with other ends
    # (measured: 1.7 % RMS here, below the 2 % measurement noise the training inputs carry)
    assert _rel_rms(c.X[..., 1:, :], plain.X[..., 1:, :]) < 0.03
    # a start 0.5 m later (k = 2 m) is the plain span built 0.5 m later
    later = build_degree_data(tiny_dataset, "ca_void", replace(JITTER, start_jitter_m=0.0, span_before_m=1.0),
                              progress=False)
    # (6.2 % RMS: this crop ends where the built record ends, and the two resamplings' end
    # effects differ there)
    k = d.crops(np.full(2, 2 * m))
    assert _rel_rms(k.X[..., 1:, :], later.X[..., 1:, :]) < 0.08
    # and not the span it was cut from (the check can fail)
    assert _rel_rms(k.X[..., 1:, :], plain.X[..., 1:, :]) > 0.3


def _rel_rms(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.sqrt(np.mean((a - b) ** 2) / np.mean(b ** 2)))


def test_jittered_crops_are_seeded_and_stay_inside_the_margins(tiny_dataset):
    d = build_degree_data(tiny_dataset, "ca_void", JITTER, progress=False)
    a, b = d.jittered(3), d.jittered(3)
    assert np.array_equal(a.X, b.X) and a.X.shape == (2, 4, 5, 512)
    with pytest.raises(ValueError, match="offsets must lie in"):
        d.crops(np.array([0, 2 * d.margin + 1]))
    with pytest.raises(ValueError, match="offsets must be integers"):
        d.crops(np.array([0.5, 1.0]))
    # every offset in [0, 2m] reproduces X[..., k:k+512]
    ks = np.array([0, 2 * d.margin])
    cut = d.crops(ks)
    for i, k in enumerate(ks):
        assert np.array_equal(cut.X[i], d.X[i, ..., k:k + 512])
    assert d.subset(np.array([True, False])).margin == d.margin
    # a narrower jitter than the margins (a saved model read at other starts): within_m 0 is the
    # centre, and the full margins draw the same starts as the default
    assert np.array_equal(d.jittered(3, within_m=0.0).X, d.centred().X)
    assert np.array_equal(d.jittered(3, within_m=JITTER.start_jitter_m).X, a.X)
    with pytest.raises(ValueError, match=r"within_m must be in \[0, 0.5\] m"):
        d.jittered(3, within_m=1.0)


def test_rms_normalised_crops_read_as_the_node_normalises_the_span(tiny_dataset):
    """With reference_rms_normalise the inputs are normalised over span + margins; a crop is the
    span the node reads only once it is normalised by its own reference RMS."""
    cfg = replace(JITTER, measured_minus_reference=True, reference_rms_normalise=True)
    raw = build_degree_data(tiny_dataset, "ca_void", replace(cfg, reference_rms_normalise=False), progress=False)
    d = build_degree_data(tiny_dataset, "ca_void", cfg, progress=False)
    ks = np.array([0, 2 * d.margin])
    cut = d.crops(ks)
    for i, k in enumerate(ks):
        span = raw.X[i, ..., k:k + 512].astype(np.float64)
        expected = span.copy()
        expected[:, 1:5] /= np.sqrt(np.mean(span[:, 1:3] ** 2))  # the formula, over wheelsets, channels, samples
        np.testing.assert_allclose(cut.X[i], expected, rtol=1e-5, atol=1e-6)
        # the margin-normalised slice differs by the ratio of the two RMS values
        ref = span[:, 1:3]
        full = raw.X[i, :, 1:3].astype(np.float64)
        ratio = np.sqrt(np.mean(ref ** 2) / np.mean(full ** 2))
        np.testing.assert_allclose(d.X[i, ..., k:k + 512], cut.X[i] * ratio, rtol=1e-4, atol=1e-6)
    assert np.array_equal(d.centred().X[:, :, 0], raw.centred().X[:, :, 0])  # wavelength channel untouched


def test_jitter_with_rms_normalise_refuses_a_log_amplitude():
    with pytest.raises(ValueError, match="log_amplitude_mps2"):
        DegreeSpanConfig(span_length_m=8.0, start_jitter_m=0.5, reference_rms_normalise=True,
                         log_amplitude_mps2=0.1)


@pytest.fixture(scope="module")
def one_rail_sides_dataset(tmp_path_factory):
    """Loose fasteners on the left rail and on the right rail, with the axle boxes stored."""
    out = tmp_path_factory.getbasetemp() / "degree_sides"
    sweep = {**TINY, "name": "degree_sides", "speeds_kmh": [300], "axle_box_sides": True,
             "track": {"length_m": 14, "defect_start_m": 4},
             "defects": {"fastener_looseness": {"count": [3], "rail": ["left", "right"]}}}
    generate(SweepConfig.from_mapping(sweep), out, workers=1, progress=False, shard_size=4)
    return out


def test_side_channels_add_the_axle_boxes_half_difference_and_keep_the_papers_five(one_rail_sides_dataset):
    from rail_detect.degree_input import SIDE_DEGREE_CHANNELS
    from rail_sim.dataset.store import Dataset

    span = DegreeSpanConfig(span_length_m=6.0, span_before_m=1.0, samples=256, noise_percent=0.0)
    five = build_degree_data(one_rail_sides_dataset, "fastener_looseness", span, progress=False)
    seven = build_degree_data(one_rail_sides_dataset, "fastener_looseness", replace(span, side_channels=True),
                              progress=False)
    assert five.X.shape == (2, 4, 5, 256) and seven.X.shape == (2, 4, len(SIDE_DEGREE_CHANNELS), 256)
    np.testing.assert_array_equal(seven.X[:, :, :5], five.X)
    # channel 6 is the measured (left - right) / 2, placed on the span as the vertical is
    with Dataset(one_rail_sides_dataset) as ds:
        i = next(k for k, s in enumerate(ds.specs) if s.run_id == seven.run_id[0])
        run, spec = ds[i], ds.specs[i]
    half = 0.5 * (run.accel[8::2].astype(float) - run.accel[9::2])            # (4, n)
    rec = wheelset_span_records(np.stack([run.accel[0:8:2], run.accel[1:8:2], half], 1).reshape(12, -1),
                                run.sample_rate_hz, run.speed_mps, run.start_mileage_m, run.wheelset_offsets_m,
                                spec.defect["start_m"] - span.span_before_m, span.span_length_m)
    from rail_detect.degree_input import build_degree_input
    direct = build_degree_input(rec, rec, run.sample_rate_hz, run.speed_mps, None, span.span_length_m, 256)
    np.testing.assert_allclose(seven.X[0, :, 6], direct[:, 6], atol=1e-5 * np.abs(direct[:, 6]).max())
    # both groups (one per rail) show in the side channel against the healthy twin
    defect = seven.X[:, :, 6] - seven.X[:, :, 5]
    assert np.all(np.abs(defect[:, :2]).max(axis=-1) > 1e-3)


def test_side_channels_need_runs_with_the_axle_boxes(tiny_dataset):
    span = replace(SPAN, side_channels=True)
    with pytest.raises(ValueError, match="side_channels needs the axle-box channels"):
        build_degree_data(tiny_dataset, "ca_void", span, progress=False)
    assert "side_channels" not in SPAN.to_dict() and span.to_dict()["side_channels"] is True


def test_place_targets_name_where_each_void_starts_against_the_slabs_and_fasteners(tiny_dataset,
                                                                                   second_tiny_dataset):
    import os

    from rail_detect.degree_data import concat_degree_data, defect_place_targets
    from rail_sim.dataset.sweep import RUN_START_M

    parts = [build_degree_data(d, "ca_void", SPAN, progress=False) for d in (tiny_dataset, second_tiny_dataset)]
    d = concat_degree_data(parts)
    t = defect_place_targets(d)
    assert t.shape == (3, 4) and t.dtype == np.float32
    # the sweep puts every void 4 m into the run: 34 m of track coordinate, slab joints every 6.5 m
    # (34 = 5 x 6.5 + 1.5) and fasteners at (f + 1/2) 0.65 m (34 = 52 x 0.65 + 0.2)
    assert RUN_START_M + 4 == 34.0
    slab, fastener = 2 * np.pi * 1.5 / 6.5, 2 * np.pi * 0.2 / 0.65
    np.testing.assert_allclose(t, np.tile([np.cos(slab), np.sin(slab), np.cos(fastener), np.sin(fastener)], (3, 1)),
                               atol=1e-6)
    assert d.dataset.split(os.pathsep) == [str(tiny_dataset), str(second_tiny_dataset)]
    with pytest.raises(ValueError, match="dataset"):
        defect_place_targets(replace(d, dataset=""))


def test_residual_lowpass_keeps_long_wavelengths_and_halves_the_one_at_the_cut_off():
    """Zero-phase 4th-order Butterworth: |H|^2 = 1 / (1 + (k / k_c)^8) for the analog prototype;
    the digital design is exact at the cut-off (-3 dB each way, 1/2 in amplitude forward and back)."""
    from rail_detect.degree_data import lowpass_residual

    dx, cut = 0.02, 4.0
    s = dx * np.arange(3000)  # 60 m of track
    long_, at_cut, short = (np.sin(2 * np.pi * s / 10.0), np.cos(2 * np.pi * s / cut), np.sin(2 * np.pi * s / 0.5))
    y = lowpass_residual(np.stack([long_ + short, at_cut]), dx, cut)
    inner = slice(750, 2250)  # 15 m from each end: the end transients have died out
    h2_long = 1.0 / (1.0 + (cut / 10.0) ** 8)
    np.testing.assert_allclose(y[0, inner], h2_long * long_[inner], atol=2e-3)
    np.testing.assert_allclose(y[1, inner], 0.5 * at_cut[inner], atol=2e-3)
    assert y.dtype == np.float32
    # white noise keeps the share of its power under |H|^4: (2 dx / cut) * int_0^inf dx / (1 + x^8)^2,
    # and int_0^inf dx / (1 + x^n)^2 = (n - 1) / n * pi / (n sin(pi / n))
    noise = np.random.default_rng(2).normal(size=(8, 20000))
    share = float(np.mean(lowpass_residual(noise, dx, cut) ** 2) / np.mean(noise ** 2))
    assert share == pytest.approx(2 * dx / cut * 7 / 8 * np.pi / (8 * np.sin(np.pi / 8)), rel=0.03)
    with pytest.raises(ValueError, match="wavelength_m must exceed twice spacing_m"):
        lowpass_residual(long_, dx, 0.04)


def test_residual_lowpass_filters_measured_minus_reference_only():
    from rail_detect.degree_data import lowpass_residual, transform_input

    x = np.random.default_rng(1).normal(size=(2, 4, 5, 256)).astype(np.float32)
    cfg = DegreeSpanConfig(span_length_m=8.0, samples=256, measured_minus_reference=True, residual_lowpass_m=2.0)
    y = transform_input(x, cfg)
    np.testing.assert_array_equal(y[:, :, :3], x[:, :, :3])  # wavelength and reference untouched
    np.testing.assert_allclose(y[:, :, 3:5], lowpass_residual(x[:, :, 3:5] - x[:, :, 1:3], 8.0 / 256, 2.0),
                               rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(transform_input(x[1], cfg), y[1], rtol=1e-5, atol=1e-6)  # one input = a stack row
    # side channels: the measured-minus-reference half difference (channel 6) is filtered too
    s = np.concatenate([x, x[:, :, 1:2], x[:, :, 3:4]], axis=2)
    ys = transform_input(s, cfg)
    np.testing.assert_allclose(ys[:, :, :5], y, rtol=1e-5, atol=1e-6)
    np.testing.assert_array_equal(ys[:, :, 5], x[:, :, 1])
    np.testing.assert_allclose(ys[:, :, 6], y[:, :, 3], rtol=1e-5, atol=1e-6)


def test_residual_lowpass_is_validated_with_the_field_named_and_recorded_only_when_set():
    ok = DegreeSpanConfig(span_length_m=8.0, samples=256, measured_minus_reference=True, start_jitter_m=0.5,
                          residual_lowpass_m=4.0)
    assert ok.to_dict()["residual_lowpass_m"] == 4.0 and DegreeSpanConfig(**ok.to_dict()) == ok
    assert ok.with_margin().residual_lowpass_m == 4.0
    assert "residual_lowpass_m" not in DegreeSpanConfig().to_dict()  # older model files stay as they were
    for bad in (0.0625, 0.01, 8.5, float("nan"), -1.0):
        with pytest.raises(ValueError, match=r"residual_lowpass_m must be None or a wavelength in \(0.0625, 8\] m"):
            DegreeSpanConfig(span_length_m=8.0, samples=256, measured_minus_reference=True, residual_lowpass_m=bad)
    with pytest.raises(ValueError, match="residual_lowpass_m needs measured_minus_reference"):
        DegreeSpanConfig(span_length_m=8.0, samples=256, residual_lowpass_m=4.0)
    with pytest.raises(ValueError, match="residual_lowpass_m needs measured_minus_reference and alignment 'space'"):
        DegreeSpanConfig(span_length_m=8.0, samples=256, measured_minus_reference=True, alignment="time",
                         residual_lowpass_m=4.0)
