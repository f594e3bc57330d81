"""Tests of the corrugation features (rail_features.corrugation)."""

import numpy as np
import pytest
import scipy.signal

from rail_features.bispectrum import bispectrum
from rail_features.corrugation import (
    FEA1_NAMES,
    amplitude_at,
    CorrugationIndices,
    bispectral_features,
    corrugation_indices,
    depth_characteristic_index,
    fea1,
    main_frequency,
    screen_imfs,
)

FS_HZ = 10_000.0


def _corrugation_like(speed_kmh: float, wavelength_m: float, depth: float = 1.0, n: int = 10_000, seed: int = 0):
    """Axle-box-like vertical acceleration (m/s^2): corrugation tone + wheelset/track response.

    * corrugation: ``depth * sin(2 pi V / lambda t)``, 20 % amplitude modulation;
    * wheelset on random irregularity: white noise through a P2-like resonance
      (55 Hz, damping ratio 0.3), std 3 m/s^2 (dominates the raw signal);
    * rail/sleeper response: band-limited noise 300-3000 Hz, std 0.4 m/s^2;
    * sensor noise: white, std 0.2 m/s^2.
    """
    rng = np.random.default_rng(seed)
    t = np.arange(n) / FS_HZ
    speed_mps = speed_kmh / 3.6
    f_c = speed_mps / wavelength_m
    corrugation = depth * np.sin(2 * np.pi * f_c * t + 0.7) * (1 + 0.2 * np.sin(2 * np.pi * 2.0 * t))
    w0 = 2 * np.pi * 55.0
    b, a = scipy.signal.bilinear([w0**2], [1.0, 2 * 0.3 * w0, w0**2], fs=FS_HZ)
    p2 = scipy.signal.lfilter(b, a, rng.standard_normal(n))
    p2 *= 3.0 / p2.std()
    sos = scipy.signal.butter(4, [300.0, 3000.0], "bandpass", fs=FS_HZ, output="sos")
    rail = scipy.signal.sosfilt(sos, rng.standard_normal(n))
    rail *= 0.4 / rail.std()
    return corrugation + p2 + rail + 0.2 * rng.standard_normal(n), speed_mps, f_c


def test_main_frequency_of_off_bin_tone_is_sub_bin_accurate():
    t = np.arange(4000) / FS_HZ  # 2.5 Hz resolution, 0.625 Hz after zero padding
    x = np.sin(2 * np.pi * 613.37 * t + 0.2)
    assert main_frequency(x, FS_HZ) == pytest.approx(613.37, rel=1e-4)
    assert main_frequency(x + 3 * np.sin(2 * np.pi * 80 * t), FS_HZ, band_hz=(200, 2000)) == pytest.approx(613.37, rel=1e-4)


def test_sum_of_sinusoids_main_frequency_within_half_percent():
    rng = np.random.default_rng(2)
    t = np.arange(8192) / FS_HZ
    tone_hz = 613.7
    x = np.sin(2 * np.pi * tone_hz * t) + 2.0 * np.sin(2 * np.pi * 41.0 * t) + 0.2 * rng.standard_normal(t.size)
    ind = corrugation_indices(x, FS_HZ, speed_mps=83.3, seed=1)
    assert ind.main_frequency_hz == pytest.approx(tone_hz, rel=0.005)
    # the screened corrugation IMF is the tone, the 41 Hz component was left out
    imf_freq = ind.screening.dominant_frequencies_hz[ind.screening.corrugation_imf]
    assert imf_freq == pytest.approx(tone_hz, rel=0.01)
    assert abs(np.corrcoef(ind.high_frequency_signal, np.sin(2 * np.pi * 41.0 * t))[0, 1]) < 0.05


@pytest.mark.parametrize("speed_kmh, wavelength_m", [(300.0, 0.13), (250.0, 0.12), (350.0, 0.15)])
def test_wavelength_of_corrugation_like_signal_within_one_percent(speed_kmh, wavelength_m):
    x, speed_mps, _ = _corrugation_like(speed_kmh, wavelength_m, seed=int(speed_kmh))
    ind = corrugation_indices(x, FS_HZ, speed_mps, seed=0)
    assert ind.wavelength_m == pytest.approx(wavelength_m, rel=0.01)
    assert ind.wavelength_mm == pytest.approx(1000 * speed_kmh / (3.6 * ind.main_frequency_hz))  # seed 000 form
    assert ind.speed_kmh == pytest.approx(speed_kmh)


def test_fea1_names_and_layout():
    x, speed_mps, _ = _corrugation_like(300.0, 0.14, n=4096)
    names, values = fea1(x, FS_HZ, speed_mps, trials=20, noise_std=0.2, seed=3)
    assert names == ["speed_mps", "wavelength_m"] + [f"H{k}" for k in range(1, 10)] + ["amplitude_mps2"]
    assert tuple(names) == FEA1_NAMES
    assert values.shape == (12,)
    assert np.all(np.isfinite(values))
    ind = corrugation_indices(x, FS_HZ, speed_mps, trials=20, noise_std=0.2, seed=3)
    assert values[0] == speed_mps
    assert values[1] == ind.wavelength_m
    np.testing.assert_array_equal(values[2:11], ind.h)
    assert values[11] == ind.amplitude_mps2 == amplitude_at(x, FS_HZ, ind.main_frequency_hz)
    np.testing.assert_array_equal(ind.h, bispectral_features(bispectrum(ind.high_frequency_signal, FS_HZ, scaling="dft")))


def test_fea1_is_deterministic_for_a_seed():
    x, speed_mps, _ = _corrugation_like(300.0, 0.12, n=4096)
    _, a = fea1(x, FS_HZ, speed_mps, seed=4)
    _, b = fea1(x, FS_HZ, speed_mps, seed=4)
    np.testing.assert_array_equal(a, b)


def test_h_features_hand_values():
    """Table 6 on a 2x2 magnitude matrix (after the DC row/column), computed by hand."""
    b = np.zeros((3, 3))
    b[1:, 1:] = [[1.0, 2.0], [3.0, 4.0]]
    h = bispectral_features(b)
    ln = np.log
    h4 = 2 * ln(4)
    p1 = np.array([1, 2, 3, 4]) / 10
    p2 = np.array([1, 4, 9, 16]) / 30
    p3 = np.array([1, 8, 27, 64]) / 100
    expected = [
        10 / 4,  # H1 mean |B|
        ln(24),  # H2 sum of logs
        ln(4),  # H3 diagonal: log 1 + log 4
        h4,  # H4 1*log1 + 2*log4
        (2 - h4) ** 2 * ln(4),  # H5 (1-H4)^2 log1 + (2-H4)^2 log4
        np.sqrt(3) * 4,  # H6 i=2, j=1: sqrt(4-1) |B(2,2)|
        -(p1 * ln(p1)).sum(),
        -(p2 * ln(p2)).sum(),
        -(p3 * ln(p3)).sum(),
    ]
    np.testing.assert_allclose(h, expected, rtol=1e-12)
    assert depth_characteristic_index(h) == pytest.approx(np.sqrt(np.sum(np.square(expected))))


def test_h_features_scale_with_signal_amplitude_as_defined():
    """|B| scales as c^3: H1, H6 by c^3, H3 shifts by 3 Q log c, entropies unchanged."""
    rng = np.random.default_rng(7)
    x = rng.standard_normal(4096) ** 2
    c = 2.5
    h = bispectral_features(bispectrum(x, FS_HZ))
    hc = bispectral_features(bispectrum(c * x, FS_HZ))
    q = 127
    assert hc[0] == pytest.approx(c**3 * h[0], rel=1e-10)
    assert hc[5] == pytest.approx(c**3 * h[5], rel=1e-10)
    assert hc[2] == pytest.approx(h[2] + 3 * q * np.log(c), rel=1e-10)
    assert hc[1] == pytest.approx(h[1] + 3 * q * q * np.log(c), rel=1e-10)
    np.testing.assert_allclose(hc[6:], h[6:], rtol=1e-10)


def test_dci_relative_against_a_normal_condition_reference():
    healthy, speed_mps, _ = _corrugation_like(300.0, 0.13, depth=0.2, n=4096, seed=5)
    worn, _, _ = _corrugation_like(300.0, 0.13, depth=1.5, n=4096, seed=5)
    kw = dict(trials=20, noise_std=0.2, seed=0)
    ref = corrugation_indices(healthy, FS_HZ, speed_mps, **kw)
    same = corrugation_indices(healthy, FS_HZ, speed_mps, reference_h=ref.h, **kw)
    assert same.dci_relative == pytest.approx(1.0)
    assert ref.dci_relative is None
    worse = corrugation_indices(worn, FS_HZ, speed_mps, reference_signal=healthy, **kw)
    assert isinstance(worse, CorrugationIndices)
    assert worse.dci_relative > 1.0
    assert worse.h[0] > ref.h[0]  # deeper corrugation, larger mean bispectral magnitude


@pytest.mark.parametrize(
    "signal, kwargs, match",
    [
        (np.array([]), {}, "empty"),
        (np.ones(40), {}, "too short"),
        (np.r_[np.ones(500), np.nan], {}, "finite"),
        (np.r_[np.ones(500), -np.inf], {}, "finite"),
        (np.ones(500), {"speed_mps": 0.0}, "speed_mps"),
        (np.ones(500), {"speed_mps": float("nan")}, "speed_mps"),
        (np.ones(500), {"fs_hz": -1.0}, "fs_hz"),
        (np.ones(500), {"wavelength_range_m": (0.5, 0.1)}, "wavelength_range_m"),
        (np.ones(500), {"fs_hz": 100.0}, "band"),
    ],
)
def test_bad_inputs_raise_clear_errors(signal, kwargs, match):
    args = dict(fs_hz=FS_HZ, speed_mps=80.0) | kwargs
    with pytest.raises(ValueError, match=match):
        fea1(signal, **args)


def test_screening_without_in_band_imf_raises():
    t = np.arange(4096) / FS_HZ
    imfs = np.vstack([np.sin(2 * np.pi * 20 * t), 0.5 * np.sin(2 * np.pi * 7 * t)])
    with pytest.raises(ValueError, match="no IMF"):
        screen_imfs(imfs, imfs.sum(axis=0), FS_HZ, band_hz=(160.0, 2700.0))


def test_screening_keeps_in_band_correlated_imfs_only():
    t = np.arange(4096) / FS_HZ
    tone = np.sin(2 * np.pi * 640 * t)
    faint = 1e-3 * np.sin(2 * np.pi * 1500 * t)  # in band, correlation far below 1/10 of the tone's
    slow = 3 * np.sin(2 * np.pi * 30 * t)
    imfs = np.vstack([faint, tone, slow])
    scr = screen_imfs(imfs, imfs.sum(axis=0), FS_HZ, band_hz=(160.0, 2700.0))
    np.testing.assert_array_equal(scr.selected, [False, True, False])
    assert scr.corrugation_imf == 1
    np.testing.assert_allclose(scr.dominant_frequencies_hz, [1500, 640, 30], rtol=1e-3)


def test_dci_grows_with_corrugation_amplitude_on_synthetic_signals():
    """Seed 000 Fig. 8 trend: DCI rises with corrugation depth (here: tone amplitude)."""
    dci = []
    for depth in (0.25, 1.0, 4.0):
        x, speed_mps, _ = _corrugation_like(300.0, 0.13, depth=depth, n=8192, seed=1)
        dci.append(corrugation_indices(x, FS_HZ, speed_mps, trials=20, noise_std=0.2, seed=0).dci)
    assert dci[0] < dci[1] < dci[2]


def _simulated_vertical(depth_mm: float, length_m: float, noise_percent: float = 0.0) -> tuple[np.ndarray, float, float]:
    """Leading-wheelset vertical axle-box acceleration from rail_sim over a corrugated stretch."""
    simulate_mod = pytest.importorskip("rail_sim.simulate")
    from rail_sim.defects import RailCorrugation

    corrugation = RailCorrugation(start_m=30.0, length_m=60.0, wavelength_m=0.13, depth_mm=depth_mm)
    cfg = simulate_mod.SimulationConfig(
        vehicle="CRH3", speed_kmh=300.0, length_m=length_m, start_m=30.0, defects=(corrugation,),
        noise_percent=noise_percent, noise_seed=1,
    )
    res = simulate_mod.simulate(cfg)
    return res.acc_vertical[0], cfg.speed_m_s, float(res.rate_hz)


def test_wavelength_from_simulated_corrugation_run_within_one_percent():
    x, speed_mps, fs_hz = _simulated_vertical(0.08, length_m=12.0)
    ind = corrugation_indices(x, fs_hz, speed_mps, seed=0)
    assert ind.wavelength_m == pytest.approx(0.13, rel=0.01)


@pytest.mark.slow
def test_dci_grows_monotonically_with_simulated_corrugation_depth():
    """Seed 000 Fig. 8: DCI rises with depth (CRH3, 300 km/h, 130 mm, 3 % noise)."""
    dci = []
    for depth_mm in (0.04, 0.07, 0.1):
        x, speed_mps, fs_hz = _simulated_vertical(depth_mm, length_m=30.0, noise_percent=3.0)
        ind = corrugation_indices(x, fs_hz, speed_mps, seed=0)
        assert ind.wavelength_m == pytest.approx(0.13, rel=0.0025)  # seed 000: error under 0.25 %
        dci.append(ind.dci)
    assert dci[0] < dci[1] < dci[2]


@pytest.mark.parametrize("freq_hz, amp, phase", [(641.03, 2.5, 0.3), (123.4, 0.01, 2.0), (3001.7, 7.0, -1.0)])
def test_amplitude_at_recovers_a_sinusoid_off_the_fft_grid(freq_hz, amp, phase):
    t = np.arange(3000) / FS_HZ
    x = amp * np.sin(2 * np.pi * freq_hz * t + phase) + 4.0  # an offset does not count
    assert amplitude_at(x, FS_HZ, freq_hz) == pytest.approx(amp, rel=1e-3)


def test_amplitude_at_separates_two_tones_and_rejects_bad_frequency():
    t = np.arange(4000) / FS_HZ
    x = 1.0 * np.sin(2 * np.pi * 600.0 * t) + 3.0 * np.sin(2 * np.pi * 900.0 * t)
    assert amplitude_at(x, FS_HZ, 600.0) == pytest.approx(1.0, rel=1e-3)
    assert amplitude_at(x, FS_HZ, 900.0) == pytest.approx(3.0, rel=1e-3)
    with pytest.raises(ValueError, match="frequency_hz"):
        amplitude_at(x, FS_HZ, 0.6 * FS_HZ)


def test_amplitude_of_corrugation_like_signal_is_proportional_to_depth():
    """The feature the corrugation gain turns into a depth: the tone's amplitude, linear in the
    depth even under a response 3x larger than the tone (the 20 % modulation averages out)."""
    amps = []
    for depth in (0.5, 1.0, 2.0):
        x, speed_mps, _ = _corrugation_like(300.0, 0.13, depth=depth, seed=5)
        amps.append(corrugation_indices(x, FS_HZ, speed_mps, seed=0).amplitude_mps2)
    assert amps[1] == pytest.approx(1.0, rel=0.1)
    assert amps[2] / amps[0] == pytest.approx(4.0, rel=0.1)
