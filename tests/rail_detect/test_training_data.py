"""Stage-1 training data: windows labelled from the defect span, partial overlaps excluded,
split by (speed, seed) group, through the features pipeline."""
from __future__ import annotations

import numpy as np
import pytest

from rail_detect.training_data import (EXCLUDED, TrainingData, build_training_data,
                                       defect_span_m, group_split, label_windows, noise_plan,
                                       window_coverage)


def test_coverage_of_windows_by_a_span():
    start = np.array([60.0, 80.0, 100.0, 120.0])
    cov = window_coverage(start, start + 20.0, (70.0, 110.0))
    np.testing.assert_allclose(cov, [0.5, 1.0, 0.5, 0.0])
    # a span shorter than the window: the fraction of the span inside
    cov = window_coverage(np.array([65.0, 70.0]), np.array([70.0, 75.0]), (69.0, 71.0))
    np.testing.assert_allclose(cov, [0.5, 0.5])
    # a point-like span (one loose fastener) belongs to the window holding it
    np.testing.assert_allclose(window_coverage(np.array([65.0, 70.0]), np.array([70.0, 75.0]),
                                               (70.0, 70.0)), [0.0, 1.0])
    assert window_coverage(start, start + 20, None).sum() == 0


def test_partial_overlaps_are_excluded():
    lab = label_windows(np.array([0.0, 0.3, 0.5, 1.0]), 'fastener_looseness', 'normal', 0.5)
    assert lab.tolist() == ['normal', EXCLUDED, 'fastener_looseness', 'fastener_looseness']
    with pytest.raises(ValueError, match='min_coverage'):
        label_windows(np.zeros(2), 1, 0, 0.0)


def test_defect_spans_of_sweep_defects():
    assert defect_span_m({'type': 'fastener_looseness', 'start_m': 70.0, 'count': 3,
                          'rail': 'both'}) == pytest.approx((70.0, 71.3))
    assert defect_span_m({'type': 'ca_mortar_disengagement', 'start_m': 70.0,
                          'length_m': 3.25}) == pytest.approx((70.0, 73.25))
    assert defect_span_m(None) is None


def test_group_split_holds_out_every_seed_of_a_speed():
    v = np.array([250, 250, 300, 300, 350])
    assert group_split(v, [300]).tolist() == [False, False, True, True, False]
    with pytest.raises(ValueError, match='not in the data'):
        group_split(v, [275])


def test_noise_plan_cycles_levels_and_gives_heldout_runs_every_level():
    class S:
        def __init__(self, v):
            self.speed_kmh = v
    specs = [S(250), S(250), S(250), S(300)]
    plan = noise_plan(specs, [0, 1, 2, 3], (1.0, 3.0, 5.0), all_noise_speeds_kmh=[300])
    assert plan == [(0, 1.0), (1, 3.0), (2, 5.0), (3, 1.0), (3, 3.0), (3, 5.0)]


# -- through the features pipeline, on a dataset made by a fast synthetic runner ------------

def synthetic_run(spec):
    """Axle-box-like signals: noise, plus a corrugation tone or an impulse over the defect."""
    from rail_sim.dataset.store import RunData
    from rail_sim.dataset.sweep import RUN_START_M

    fs, v = spec.sampling_hz, spec.speed_kmh / 3.6
    n = int(spec.track_length_m / v * fs)
    rng = np.random.default_rng(spec.irregularity_seed % 2**32)
    offsets = np.array([0.0, 2.5, 17.5, 20.0])
    t = np.arange(n) / fs
    x = rng.normal(0, 5.0, size=(8, n))
    for w, off in enumerate(offsets):
        mil = RUN_START_M + v * t - off
        if spec.defect is not None:
            s, e = defect_span_m(spec.defect)
            inside = (mil >= s) & (mil <= max(e, s + 0.65))
            if spec.label == 'rail_corrugation':
                x[2 * w, inside] += 400 * spec.degree * np.sin(
                    2 * np.pi * v / spec.defect['wavelength_m'] * t[inside])
            else:
                x[2 * w, inside] += 30.0
    return RunData(accel=x.astype(np.float32),
                   channels=tuple(f'wheelset_{i + 1}/{d}' for i in range(4)
                                  for d in ('vertical', 'lateral')),
                   sample_rate_hz=fs, start_mileage_m=RUN_START_M, speed_mps=v,
                   wheelset_offsets_m=offsets)


@pytest.fixture(scope='module')
def tiny(tmp_path_factory):
    from rail_sim.dataset.factory import generate
    from rail_sim.dataset.sweep import SweepConfig
    sweep = SweepConfig.from_mapping({
        'name': 'tiny', 'seed': 1, 'vehicles': ['CRH3'], 'psds': ['chinese_hsr'],
        'speeds_kmh': [300], 'seeds_per_speed': 1, 'sampling_hz': 10000,
        'track': {'length_m': 100, 'defect_start_m': 40},
        'defects': {'rail_corrugation': {'depth_mm': [0.09], 'wavelength_m': [0.13],
                                         'length_m': 40},
                    'fastener_looseness': {'count': [3]}}})
    root = tmp_path_factory.mktemp('ds') / 'tiny'
    generate(sweep, root, workers=1, runner='test_training_data:synthetic_run', progress=False)
    return root, build_training_data(root, noise_levels=(3.0,), workers=1, progress=False)


def test_windows_are_labelled_from_the_defect_span(tiny):
    _, td = tiny
    f1 = td.fea1
    corr = f1.degree == 0.09
    assert set(f1.label[corr & (f1.mileage_start_m == 80.0)].tolist()) == {3}  # inside 70-110
    assert set(f1.label[corr & (f1.mileage_start_m == 60.0)].tolist()) == {EXCLUDED}
    assert set(f1.label[corr & (f1.mileage_start_m == 20.0)].tolist()) == {0}
    assert set(f1.wheelset[corr & (f1.mileage_start_m == 80.0)].tolist()) == {1, 2, 3, 4}
    f2 = td.fea2
    fast = f2.degree == 3.0
    assert set(f2.label[fast & (f2.mileage_start_m == 70.0)].tolist()) == {'fastener_looseness'}
    # the window before, within the rail decay length (2.3 m) of the loose seats 70-71.3 m, is
    # excluded; the one after (75 m) lies beyond it
    near = f2.mileage_start_m == 65.0
    assert set(f2.label[fast & near].tolist()) == {EXCLUDED}
    assert set(f2.label[fast & (f2.mileage_start_m != 70.0) & ~near].tolist()) == {'normal'}
    assert set(f2.label[np.isnan(f2.degree)].tolist()) == {'normal'}  # the twin
    assert f2.X.shape[1] == len(f2.names) == 27 and np.all(np.isfinite(f2.X))
    # the twin's wheels give the healthy statistics of the rules
    assert td.healthy.rev_crest_factor.size > 20 and td.healthy.ptp_vertical_mps2.size > 20
    # fea2 of the defect window differs from the twin's at the same place (EIV vs reference)
    eiv = f2.names.index('EIV')
    at = f2.mileage_start_m == 70.0
    assert np.median(np.abs(f2.X[fast & at, eiv])) > 5 * np.median(
        np.abs(f2.X[np.isnan(f2.degree) & at, eiv]))


def test_training_data_roundtrip(tiny, tmp_path):
    _, td = tiny
    back = TrainingData.load(td.save(tmp_path / 'f.npz'))
    np.testing.assert_array_equal(back.fea1.X, td.fea1.X)
    assert back.fea1.label.tolist() == td.fea1.label.tolist()
    assert back.fea2.label.tolist() == td.fea2.label.tolist()
    assert back.manifest_sha256 == td.manifest_sha256 and len(td.manifest_sha256) == 64
    assert back.feature_config == td.feature_config


def test_noise_levels_must_be_positive(tiny):
    root, _ = tiny
    with pytest.raises(ValueError, match='noise_levels'):
        build_training_data(root, noise_levels=(0.0,), progress=False)


def test_rail_decay_length_of_crts2_from_beam_on_elastic_foundation():
    from rail_detect.training_data import rail_decay_length_m
    # pi / beta with beta = (k / (4 EI))^(1/4): CHN60 vertical EI = 2.059e11 * 3.217e-5 N m^2,
    # k = 60 MN/m per seat / 0.65 m (by hand: beta = 1.3662 /m)
    assert rail_decay_length_m() == pytest.approx(np.pi / 1.3662, rel=1e-4)


def test_influence_span_covers_the_slab_of_a_void_and_the_rail_decay_of_fasteners():
    from rail_detect.training_data import influence_span_m, rail_decay_length_m
    d = rail_decay_length_m()
    # a 0.65 m void at 40 m lies on the slab [39.0, 45.45] (pitch 6.5 m, slab 6.45 m)
    s, e = influence_span_m({'type': 'ca_mortar_disengagement', 'start_m': 40.0, 'length_m': 0.65})
    assert (s, e) == pytest.approx((39.0 - d, 45.45 + d))
    # a void across a joint spans both slabs
    s, e = influence_span_m({'type': 'ca_mortar_disengagement', 'start_m': 44.0, 'length_m': 3.0})
    assert (s, e) == pytest.approx((39.0 - d, 45.5 + 6.45 + d))
    s, e = influence_span_m({'type': 'fastener_looseness', 'start_m': 70.0, 'count': 3})
    assert (s, e) == pytest.approx((70.0 - d, 71.3 + d))
    corr = {'type': 'rail_corrugation', 'start_m': 70.0, 'length_m': 40.0, 'wavelength_m': 0.13,
            'depth_mm': 0.05}
    assert influence_span_m(corr) == defect_span_m(corr)
    assert influence_span_m(None) is None


def test_windows_near_a_support_defect_are_excluded_not_normal():
    cov = np.array([0.0, 0.0, 0.3, 1.0, 0.0])
    near = np.array([False, True, True, True, True])
    lab = label_windows(cov, 'ca_mortar_disengagement', 'normal', 0.5, near)
    assert lab.tolist() == ['normal', EXCLUDED, EXCLUDED, 'ca_mortar_disengagement', EXCLUDED]


def test_a_run_with_axle_box_channels_gives_stage_1_its_wheelset_channels():
    from rail_detect.training_data import run_block
    from rail_sim.dataset.store import RunData

    names = tuple(f'wheelset_{w}/{d}' for w in (1, 2) for d in ('vertical', 'lateral'))
    boxes = tuple(f'wheelset_{w}/{s}/vertical' for w in (1, 2) for s in ('left', 'right'))
    accel = np.arange(8 * 10, dtype=np.float32).reshape(8, 10)
    run = RunData(accel=accel, channels=names + boxes, sample_rate_hz=100.0, start_mileage_m=30.0,
                  speed_mps=10.0, wheelset_offsets_m=np.array([0.0, 2.5]))
    block = run_block(run)
    assert block.channels == names
    np.testing.assert_array_equal(block.data, accel[:4])
