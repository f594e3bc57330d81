"""The corrugation gain: fit of log(A / d) per wheelset, its inverse, and its storage."""
import numpy as np
import pytest

from rail_detect.corrugation_gain import (DEPTH_ESTIMATE_NAME, CorrugationGain,
                                          append_depth_estimate, fit_corrugation_gain)
from rail_features.corrugation import FEA1_NAMES


def _true_gain(v, f, w):
    """A receptance-like gain with a resonance-free cubic shape in log f (m/s^2 per m)."""
    lf = np.log(f / 600.0)
    return np.exp(12.0 + 0.1 * w + 0.5 * np.log(v / 80.0) + 2.9 * lf - 0.4 * lf ** 2 + 0.2 * lf ** 3)


def _windows(speeds_kmh, wavelengths, depths_mm, wheelsets=(1, 2, 3, 4)):
    v, lam, d, w = (a.ravel() for a in np.meshgrid(np.asarray(speeds_kmh) / 3.6, wavelengths,
                                                    depths_mm, wheelsets, indexing='ij'))
    amp = 1e-3 * d * _true_gain(v, v / lam, w)
    return amp, d, v, lam, w


def test_fit_recovers_depth_between_training_speeds():
    amp, d, v, lam, w = _windows([250, 275, 300, 350], [0.12, 0.14], [0.04, 0.07, 0.1])
    gain = fit_corrugation_gain(amp, d, v, lam, w)
    assert gain.residual_std < 1e-9
    # held-out speed 325 km/h and an unseen depth
    a2, d2, v2, l2, w2 = _windows([325], [0.12, 0.14], [0.055])
    np.testing.assert_allclose(gain.depth_mm(a2, v2, l2, w2), d2, rtol=1e-6)


def test_depth_is_linear_in_amplitude_and_wheelsets_keep_their_own_gain():
    amp, d, v, lam, w = _windows([250, 300, 350], [0.12, 0.13, 0.14], [0.05, 0.08])
    gain = fit_corrugation_gain(amp, d, v, lam, w)
    g = gain.gain(300 / 3.6, 0.13, np.array([1, 4]))
    assert g[1] / g[0] == pytest.approx(np.exp(0.3), rel=1e-6)
    assert gain.depth_mm(2 * amp[:5], v[:5], lam[:5], w[:5]) == pytest.approx(2 * d[:5])


def test_inputs_outside_the_training_range_are_clamped():
    amp, d, v, lam, w = _windows([250, 300, 350], [0.12, 0.14], [0.05, 0.08])
    gain = fit_corrugation_gain(amp, d, v, lam, w)
    assert gain.gain(500 / 3.6, 0.01, 1) == pytest.approx(gain.gain(350 / 3.6, 0.12, 1))


def test_unknown_wheelset_and_bad_inputs_are_refused():
    amp, d, v, lam, w = _windows([250, 300], [0.12, 0.14], [0.05, 0.08], wheelsets=(1, 2))
    gain = fit_corrugation_gain(amp, d, v, lam, w)
    with pytest.raises(ValueError, match=r'wheelset: positions \[3\]'):
        gain.gain(80.0, 0.13, 3)
    with pytest.raises(ValueError, match='depth_mm'):
        fit_corrugation_gain(amp, np.zeros_like(d), v, lam, w)
    with pytest.raises(ValueError, match='wheelset 2: 1 corrugated windows'):
        fit_corrugation_gain(amp[:9], d[:9], v[:9], lam[:9], np.r_[np.ones(8), 2], min_windows=8)


def test_round_trip_through_json_dict():
    amp, d, v, lam, w = _windows([250, 300, 350], [0.12, 0.14], [0.05, 0.08])
    gain = fit_corrugation_gain(amp, d, v, lam, w)
    import json
    again = CorrugationGain.from_dict(json.loads(json.dumps(gain.to_dict())))
    assert again == gain


def test_append_depth_estimate_adds_one_named_column():
    amp, d, v, lam, w = _windows([250, 300, 350], [0.12, 0.14], [0.05, 0.08])
    gain = fit_corrugation_gain(amp, d, v, lam, w)
    X = np.zeros((amp.size, len(FEA1_NAMES)))
    names = list(FEA1_NAMES)
    X[:, names.index('speed_mps')] = v
    X[:, names.index('wavelength_m')] = lam
    X[:, names.index('amplitude_mps2')] = amp
    out, out_names = append_depth_estimate(X, FEA1_NAMES, w, gain)
    assert out_names == tuple(FEA1_NAMES) + (DEPTH_ESTIMATE_NAME,)
    np.testing.assert_array_equal(out[:, :-1], X)
    np.testing.assert_allclose(out[:, -1], d, rtol=1e-6)
    with pytest.raises(ValueError, match="need a 'amplitude_mps2' column"):
        append_depth_estimate(X[:, :11], FEA1_NAMES[:11], w, gain)
