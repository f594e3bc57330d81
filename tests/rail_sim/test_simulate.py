"""Top-level run API: configuration checks, output shapes and units, streaming equals whole run."""
from dataclasses import replace

import numpy as np
import pytest

from rail_sim.defects import DippedJoint
from rail_sim.signal_out import WhiteNoise
from rail_sim.simulate import SimulationConfig, iter_blocks, simulate


def _cfg(**kw):
    base = dict(vehicle='CRH3', speed_kmh=300.0, length_m=12.0, start_m=30.0, psd='chinese_hsr',
                irregularity_seed=7)
    base.update(kw)
    return SimulationConfig(**base)


@pytest.fixture(scope='module')
def run_5k():
    return simulate(_cfg(rate_hz=5000.0, noise_percent=2.0, noise_seed=3,
                         defects=({'type': 'dipped_joint', 'start_m': 33.0, 'length_m': 0.5,
                                   'angle_rad': 0.005},)))


def test_output_shapes_units_and_mileage(run_5k):
    r = run_5k
    cfg = r.config
    nw = 4
    ns = r.time_s.size
    assert ns == int(np.ceil(cfg.n_steps / 2))
    assert r.acc_vertical.shape == r.acc_lateral.shape == r.mileage_m.shape == (nw, ns)
    assert r.normal_force.shape == r.lateral_force.shape == (nw, 2, ns)
    np.testing.assert_allclose(np.diff(r.time_s), 1 / 5000.0)
    # mileage: leading wheelset from start_m at the running speed; the others behind by their offsets
    np.testing.assert_allclose(r.mileage_m[0], cfg.start_m + cfg.speed_m_s * r.time_s)
    assert np.all(np.diff(r.mileage_m[0]) > 0)
    assert r.mileage_m[0, 0] - r.mileage_m[3, 0] == pytest.approx(19.875, abs=0.5)
    # normal forces near the static wheel load (N), compression positive
    assert 40e3 < np.mean(r.normal_force) < 110e3
    assert isinstance(cfg.defects[0], DippedJoint)          # mapping parsed into a defect object
    names = r.channel_names
    assert names[:2] == ['wheelset_1/vertical', 'wheelset_1/lateral']
    assert 'wheelset_4/right/lateral_force' in names
    assert r.channels().shape == (len(names), ns)


def test_iter_blocks_concatenated_equals_simulate(run_5k):
    blocks = list(iter_blocks(run_5k.config, block_s=0.013))
    assert len(blocks) > 3
    for name, axis in (('time_s', 0), ('acc_vertical', 1), ('acc_lateral', 1), ('normal_force', 2),
                       ('lateral_force', 2), ('mileage_m', 1)):
        cat = np.concatenate([getattr(b, name) for b in blocks], axis=axis)
        np.testing.assert_array_equal(cat, getattr(run_5k, name))


def test_runs_are_reproducible_and_seeds_matter(run_5k):
    again = simulate(run_5k.config)
    np.testing.assert_array_equal(again.acc_vertical, run_5k.acc_vertical)
    other = simulate(_cfg(rate_hz=5000.0, noise_percent=2.0, noise_seed=4,
                          defects=run_5k.config.defects))
    assert not np.array_equal(other.acc_vertical, run_5k.acc_vertical)
    np.testing.assert_array_equal(other.normal_force, run_5k.normal_force)   # noise only on accelerations


def test_decimated_output_follows_the_full_rate_signal():
    full = simulate(_cfg(length_m=8.0))
    dec = simulate(_cfg(length_m=8.0, rate_hz=2500.0))
    np.testing.assert_allclose(dec.time_s, full.time_s[::4])
    # the forces are dominated by content below 1 kHz: the 2.5 kHz stream tracks the 10 kHz one
    err = dec.normal_force - full.normal_force[..., ::4]
    assert np.sqrt(np.mean(err[..., 20:-20] ** 2)) < 0.05 * np.std(full.normal_force)


@pytest.mark.parametrize('field, value, match', [
    ('speed_kmh', -1.0, 'speed_kmh'), ('length_m', 0.0, 'length_m'), ('psd', 'us_class6', 'psd'),
    ('rate_hz', 3000.0, 'rate_hz'), ('noise_percent', 150.0, 'noise_percent'), ('dt_s', 1e-3, 'dt_s'),
])
def test_bad_configuration_raises_with_the_field_name(field, value, match):
    with pytest.raises(ValueError, match=match):
        _cfg(**{field: value})


def test_unknown_vehicle_and_defect_are_rejected():
    with pytest.raises(ValueError, match='vehicle'):
        simulate(_cfg(vehicle='TGV'))
    with pytest.raises(ValueError, match='defect type'):
        _cfg(defects=({'type': 'pothole'},))


def test_too_large_time_step_is_rejected_before_running():
    with pytest.raises(ValueError, match='dt_s'):
        simulate(_cfg(dt_s=4e-4, rate_hz=2500.0))


def test_a_wheel_flat_takes_the_vehicles_wheel_radius():
    """The flat's angular extent comes from the running vehicle's radius (CRH2: 0.43 m)."""
    import dataclasses

    from rail_sim.defects import WheelFlat
    from rail_sim.simulate import _Excitation
    from rail_sim.vehicle import build_vehicle, load_vehicle
    veh = build_vehicle(load_vehicle('CRH2'))
    flat = WheelFlat(wheelset=1, side='left', length_mm=60.0, depth_mm=0.5)
    cfg = SimulationConfig(vehicle='CRH2', length_m=10.0, psd='none', defects=(flat,))
    table = _Excitation(cfg).flat_tables(veh, n_theta=8192)
    r0 = veh.ws_geom[0, 1]
    th = np.arange(8192) * 2 * np.pi / 8192
    expected = dataclasses.replace(flat, wheel_radius_m=float(r0)).radius_deviation(th)
    np.testing.assert_allclose(table[0, 0], expected)
    assert np.count_nonzero(table[0, 0]) != np.count_nonzero(flat.radius_deviation(th))


def test_axle_boxes_mirror_a_one_rail_defect_and_see_no_roll_from_a_symmetric_one():
    """On a track without irregularity the vehicle and the track are mirror-symmetric: loose
    fasteners on the left rail give the same vertical response as on the right rail and an
    opposite left-right half difference; on both rails, none. Each axle box reads the wheelset
    centre plus or minus its lateral position (1.0 m) times the roll acceleration."""
    from rail_sim.vehicle import axle_box_half_distances, build_vehicle, load_vehicle

    def run(rail):
        return simulate(SimulationConfig(vehicle='CRH3', speed_kmh=300, length_m=8, start_m=100, psd='none',
                                         defects=({'type': 'fastener_looseness', 'start_m': 102.0, 'count': 3,
                                                   'rail': rail},)))

    left, right, both = run('left'), run('right'), run('both')
    half = lambda r: 0.5 * (r.acc_axle_box_vertical[:, 0] - r.acc_axle_box_vertical[:, 1])  # noqa: E731
    scale = np.abs(half(left)).max()
    assert scale > 0.1                                   # m/s^2: the one-rail group is felt
    np.testing.assert_allclose(left.acc_vertical, right.acc_vertical, atol=1e-6 * np.abs(left.acc_vertical).max())
    np.testing.assert_allclose(half(left), -half(right), atol=1e-6 * scale)
    assert np.abs(half(both)).max() < 1e-6 * scale
    np.testing.assert_array_equal(axle_box_half_distances(build_vehicle(load_vehicle('CRH3'))), [1.0] * 4)
    np.testing.assert_allclose(left.acc_axle_box_vertical[:, 0], left.acc_vertical + 1.0 * left.acc_roll)
    np.testing.assert_allclose(left.acc_axle_box_vertical[:, 1], left.acc_vertical - 1.0 * left.acc_roll)


def test_axle_box_noise_is_drawn_apart_so_the_other_channels_keep_their_noise():
    cfg = SimulationConfig(vehicle='CRH3', speed_kmh=300, length_m=3, start_m=100, psd='chinese_hsr',
                           irregularity_seed=4, noise_percent=5.0, noise_seed=11)
    noisy, clean = simulate(cfg), simulate(replace(cfg, noise_percent=0.0))
    expect = WhiteNoise(5.0, 11).process(np.concatenate([clean.acc_vertical, clean.acc_lateral]))
    np.testing.assert_array_equal(np.concatenate([noisy.acc_vertical, noisy.acc_lateral]), expect)
    for name in ('acc_axle_box_vertical', 'acc_axle_box_lateral'):
        d = getattr(noisy, name) - getattr(clean, name)
        rms = np.sqrt((getattr(clean, name) ** 2).mean(axis=-1))
        # 5 % of each box's causal running RMS: over this short run 3.4-5.8 %, as the centre channels
        assert np.all(np.abs(np.sqrt((d ** 2).mean(axis=-1)) / rms - 0.05) < 0.02)
    # both boxes of a wheelset move laterally with its centre; only their noise differs
    np.testing.assert_array_equal(clean.acc_axle_box_lateral, np.repeat(clean.acc_lateral[:, None], 2, axis=1))
    assert not np.array_equal(noisy.acc_axle_box_lateral[:, 0], noisy.acc_axle_box_lateral[:, 1])
    np.testing.assert_array_equal(noisy.acc_roll, clean.acc_roll)                # the roll itself is not a sensor
