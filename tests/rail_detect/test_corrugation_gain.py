"""The corrugation gain: its grid, interpolation and storage, and the calibration runs against
the physics they rest on (the wheel follows a long-wave rail profile; linear in depth)."""
import json

import numpy as np
import pytest

from rail_detect.corrugation_gain import (DEPTH_ESTIMATE_NAME, CorrugationGain,
                                          append_depth_estimate, measure_corrugation_gain,
                                          wavelength_grid)
from rail_features.corrugation import FEA1_NAMES

WHEELBASE = 2.5


def _log_gain(v, lam, w):
    """Smooth in frequency, oscillating with the bogie phase 2 pi a / lambda (as rail_sim's is)."""
    lf = np.log(v / lam / 600.0)
    sign = 1.0 if w % 2 else -1.0
    return 12.0 + 0.1 * w + 2.9 * lf - 0.4 * lf ** 2 + sign * 0.4 * np.cos(2 * np.pi * WHEELBASE / lam)


def _gain(points_per_cycle=10, wheelsets=(1, 2, 3, 4)):
    speeds = np.array([200, 240, 280, 320, 360, 400]) / 3.6
    lams = wavelength_grid(0.10, 0.16, WHEELBASE, points_per_cycle)
    lg = np.array([[[_log_gain(v, lam, w) for lam in lams] for v in speeds] for w in wheelsets])
    return CorrugationGain('TEST', tuple(wheelsets), tuple(speeds), tuple(lams), lg)


def test_wavelength_grid_is_uniform_in_wavenumber_with_points_per_bogie_cycle():
    lams = wavelength_grid(0.06, 0.20, WHEELBASE, 10)
    k = 1.0 / lams
    assert lams[0] == pytest.approx(0.20) and lams[-1] == pytest.approx(0.06)
    np.testing.assert_allclose(np.diff(k), np.diff(k)[0])
    # one period of the phase 2 pi a k is 1 / a in k: at least 10 points in it
    assert np.diff(k)[0] <= 1.0 / (10 * WHEELBASE)
    with pytest.raises(ValueError, match='shortest_m < longest_m'):
        wavelength_grid(0.2, 0.1, WHEELBASE)


def test_interpolation_follows_the_bogie_oscillation_between_grid_points():
    gain = _gain()
    rng = np.random.default_rng(0)
    v = rng.uniform(210, 390, 200) / 3.6
    lam = rng.uniform(0.101, 0.159, 200)
    w = rng.integers(1, 5, 200)
    truth = np.exp([_log_gain(*a) for a in zip(v, lam, w)])
    np.testing.assert_allclose(gain.gain(v, lam, w), truth, rtol=0.01)
    # the depth estimate inverts it
    d = gain.depth_mm_of(1e-3 * 0.07 * truth, v, lam, w)
    np.testing.assert_allclose(d, 0.07, rtol=0.01)


def test_inputs_outside_the_grid_are_clamped_and_unknown_wheelsets_refused():
    gain = _gain()
    assert gain.gain(500 / 3.6, 0.5, 1) == pytest.approx(gain.gain(400 / 3.6, 0.16, 1))
    with pytest.raises(ValueError, match=r'wheelset: positions \[7\]'):
        gain.gain(80.0, 0.13, 7)
    with pytest.raises(ValueError, match='must be > 0'):
        gain.gain(-1.0, 0.13, 1)
    with pytest.raises(ValueError, match='log_gain: shape'):
        CorrugationGain('X', (1,), gain.speeds_mps, gain.wavelengths_m, gain.log_gain)


def test_round_trip_through_json():
    gain = _gain()
    back = CorrugationGain.from_dict(json.loads(json.dumps(gain.to_dict())))
    assert back == gain
    np.testing.assert_allclose(back.gain(80.0, 0.13, 2), gain.gain(80.0, 0.13, 2), rtol=1e-5)


def test_append_depth_estimate_adds_one_named_column():
    gain = _gain()
    n = 5
    names = list(FEA1_NAMES)
    X = np.ones((n, len(names)))
    X[:, names.index('speed_mps')] = 300 / 3.6
    X[:, names.index('wavelength_m')] = 0.13
    w = np.array([1, 2, 3, 4, 1])
    X[:, names.index('amplitude_mps2')] = 1e-3 * 0.05 * gain.gain(300 / 3.6, 0.13, w)
    out, out_names = append_depth_estimate(X, FEA1_NAMES, w, gain)
    assert out_names == tuple(FEA1_NAMES) + (DEPTH_ESTIMATE_NAME,)
    np.testing.assert_array_equal(out[:, :-1], X)
    np.testing.assert_allclose(out[:, -1], 0.05)
    with pytest.raises(ValueError, match="need a 'amplitude_mps2' column"):
        append_depth_estimate(X[:, :11], FEA1_NAMES[:11], w, gain)


def test_a_long_wave_profile_is_followed_by_the_wheel():
    """At 16.7 Hz (5 m at 300 km/h) the wheelset rides the profile: the axle-box amplitude is
    the profile's (d / 2) (2 pi f)^2 times a dynamic amplification just above 1, which grows
    towards the wheelset-on-track resonance (27.8 Hz: 3 m)."""
    f = 300 / 3.6 / 5.0
    _, g5 = measure_corrugation_gain('CRH3', 300, 5.0, depth_mm=0.5, window_length_m=25.0)
    ratio5 = g5 / (0.5 * (2 * np.pi * f) ** 2)
    assert np.all((ratio5 > 1.0) & (ratio5 < 1.15))
    f3 = 300 / 3.6 / 3.0
    _, g3 = measure_corrugation_gain('CRH3', 300, 3.0, depth_mm=0.5, window_length_m=25.0)
    assert np.all(g3 / (0.5 * (2 * np.pi * f3) ** 2) > ratio5)


def test_gain_does_not_depend_on_depth():
    _, g1 = measure_corrugation_gain('CRH3', 300, 0.13, depth_mm=0.04)
    _, g2 = measure_corrugation_gain('CRH3', 300, 0.13, depth_mm=0.10)
    np.testing.assert_allclose(g1, g2, rtol=0.02)


@pytest.mark.parametrize("vehicle", ["CRH3", "CRH2"])
def test_the_shipped_models_gain_matches_fresh_calibration_runs_between_its_grid_speeds(vehicle):
    """The gain a shipped corrugation model carries (grid 200-400 km/h, 40 km/h apart) against a
    calibration run at the held-out 275 and 325 km/h: within 4 % at the paper's four wavelengths
    (the stage-2 depth classes are 11-25 % apart)."""
    from rail_detect.degree_estimator import DegreeEstimator

    est = DegreeEstimator.from_directory()
    model = next(m for m in est.models if m.path.name == f"stage2_corrugation_{vehicle}.pt")
    gain = est.gain_of(model)
    for speed_kmh in (275.0, 325.0):
        for lam in (0.12, 0.13, 0.14, 0.15):
            wheelsets, g = measure_corrugation_gain(vehicle, speed_kmh, lam, depth_mm=gain.depth_mm)
            assert tuple(wheelsets) == tuple(gain.wheelsets)
            np.testing.assert_allclose(gain.gain(speed_kmh / 3.6, lam, np.array(wheelsets)), g, rtol=0.04,
                                       err_msg=f"{vehicle} at {speed_kmh} km/h, {lam} m")
