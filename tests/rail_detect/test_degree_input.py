"""Stage-2 input builder: channel layout, alignment in distance, padding, errors."""

import numpy as np
import pytest

from rail_detect.degree_classes import DEGREE_CLASSES, degree_classes
from rail_detect.degree_input import DEGREE_CHANNELS, build_degree_input, time_aligned_samples

FS = 10_000.0
SPAN = 20.0


def _track_signal(x_m: np.ndarray) -> np.ndarray:
    """A track-fixed pattern: 0.5 m and 2.3 m wavelengths (the same at every speed)."""
    return np.sin(2 * np.pi * x_m / 0.5) + 0.5 * np.cos(2 * np.pi * x_m / 2.3)


def _record(speed_mps: float, n_extra: int = 5, nw: int = 4) -> tuple[np.ndarray, np.ndarray]:
    n = int(SPAN * FS / speed_mps) + n_extra
    x = np.arange(n) / FS * speed_mps
    s = _track_signal(x)
    meas = np.stack([np.stack([s * (i + 1), -0.5 * s]) for i in range(nw)])
    ref = np.stack([np.stack([0.1 * s, 0.2 * s]) for _ in range(nw)])
    return meas, ref


def test_channels_are_wavelength_reference_then_measured():
    meas, ref = _record(80.0)
    out = build_degree_input(meas, ref, FS, 80.0, np.array([0.12, 0.13, 0.14, 0.15]), SPAN, samples=1024)
    assert out.shape == (4, 5, 1024) and out.dtype == np.float32
    assert len(DEGREE_CHANNELS) == 5 and DEGREE_CHANNELS[0] == "corrugation_wavelength_m"
    np.testing.assert_allclose(out[:, 0, :], np.repeat([[0.12], [0.13], [0.14], [0.15]], 1024, axis=1), rtol=1e-6)
    grid = np.arange(1024) * SPAN / 1024
    s = _track_signal(grid)
    inner = slice(40, -40)
    for i in range(4):
        np.testing.assert_allclose(out[i, 1, inner], 0.1 * s[inner], atol=2e-3)
        np.testing.assert_allclose(out[i, 2, inner], 0.2 * s[inner], atol=2e-3)
        np.testing.assert_allclose(out[i, 3, inner], (i + 1) * s[inner], atol=2e-3 * (i + 1))
        np.testing.assert_allclose(out[i, 4, inner], -0.5 * s[inner], atol=2e-3)


@pytest.mark.parametrize("speed_kmh", [250.0, 300.0, 350.0, 287.3])
def test_space_alignment_puts_the_same_mileage_at_the_same_sample_at_any_speed(speed_kmh):
    v = speed_kmh / 3.6
    meas, ref = _record(v)
    out = build_degree_input(meas, ref, FS, v, None, SPAN, samples=2048)
    grid = np.arange(2048) * SPAN / 2048
    # analytic track pattern on the distance grid; the ends ring a little (Gibbs at the reflection)
    np.testing.assert_allclose(out[0, 3, 30:-30], _track_signal(grid)[30:-30], atol=2e-3)
    assert np.all(out[:, 0] == 0.0)  # no corrugation -> zero wavelength channel


def test_reference_run_at_another_speed_lines_up_in_mileage():
    meas, _ = _record(250 / 3.6)
    _, ref = _record(300 / 3.6)  # the normal-condition run went faster: fewer samples per metre
    assert ref.shape[-1] < meas.shape[-1]
    out = build_degree_input(meas, ref, FS, 250 / 3.6, None, SPAN, samples=2048, reference_speed_mps=300 / 3.6)
    s = _track_signal(np.arange(2048) * SPAN / 2048)
    np.testing.assert_allclose(out[0, 1, 30:-30], 0.1 * s[30:-30], atol=2e-3)
    np.testing.assert_allclose(out[0, 3, 30:-30], s[30:-30], atol=2e-3)


def test_space_resampling_removes_content_above_the_output_nyquist():
    v = 70.0
    n = int(SPAN * FS / v) + 5
    x = np.arange(n) / FS * v
    # 25 mm wavelength: 2.8 kHz at 70 m/s (below fs/2, so present in the record) but above the
    # Nyquist of a 20 m / 1024 grid (19.5 mm spacing: shortest wavelength 39 mm)
    fine = np.sin(2 * np.pi * x / 0.025)
    meas = np.tile(np.stack([fine, fine]), (4, 1, 1))
    out = build_degree_input(meas, meas, FS, v, None, SPAN, samples=1024)
    assert np.abs(out[:, 1:, 30:-30]).max() < 0.02


def test_short_record_is_zero_padded_at_the_end_of_the_span():
    v, n = 80.0, 1000  # covers (n - 1) * v / fs = 7.99 m of the 20 m span
    meas, ref = _record(v)
    out = build_degree_input(meas[:, :, :n], ref[:, :, :n], FS, v, 0.13, SPAN, samples=2048)
    covered = int(np.floor((n - 1) * v / FS / SPAN * 2048)) + 1
    assert np.all(out[:, :, covered:] == 0.0)
    assert np.all(out[:, 0, :covered] == np.float32(0.13))
    assert np.count_nonzero(out[0, 3, :covered]) > 0.95 * covered


def test_time_alignment_keeps_samples_and_pads_zeros_so_length_carries_speed():
    samples = time_aligned_samples(SPAN, FS, 250 / 3.6)
    assert samples == int(np.ceil(SPAN * FS / (250 / 3.6)))  # 2880
    for speed_kmh in (250.0, 350.0):
        v = speed_kmh / 3.6
        meas, ref = _record(v)
        out = build_degree_input(meas, ref, FS, v, None, SPAN, samples=samples, alignment="time")
        n_span = int(round(SPAN * FS / v))
        np.testing.assert_array_equal(out[:, 3, :n_span], meas[:, 0, :n_span].astype(np.float32))
        assert np.all(out[:, :, n_span:] == 0.0)
    with pytest.raises(ValueError, match="samples=2000 is too short"):
        build_degree_input(meas, ref, FS, 250 / 3.6, None, SPAN, samples=2000, alignment="time")


def test_bad_shapes_and_values_name_the_field():
    meas, ref = _record(80.0)
    with pytest.raises(ValueError, match=r"measured must have shape \(n_wheelsets, 2, n_samples\)"):
        build_degree_input(meas[:, :1], ref, FS, 80.0, None, SPAN)
    with pytest.raises(ValueError, match=r"reference must have shape \(n_wheelsets, channels, n_reference_samples\)"):
        build_degree_input(meas, ref[:3], FS, 80.0, None, SPAN)
    with pytest.raises(ValueError, match=r"\(n_wheelsets, channels\) = \(4, 3\) as measured"):
        build_degree_input(np.concatenate([meas, meas[:, :1]], axis=1), ref, FS, 80.0, None, SPAN)
    with pytest.raises(ValueError, match="alignment='time' needs the reference at the measured speed"):
        build_degree_input(meas, ref, FS, 80.0, None, SPAN, samples=4000, alignment="time",
                           reference_speed_mps=70.0)
    with pytest.raises(ValueError, match="wavelength_m must be a scalar, None or shape"):
        build_degree_input(meas, ref, FS, 80.0, [0.1, 0.2], SPAN)
    with pytest.raises(ValueError, match="wavelength_m must be finite and >= 0"):
        build_degree_input(meas, ref, FS, 80.0, -0.1, SPAN)
    with pytest.raises(ValueError, match="speed_mps"):
        build_degree_input(meas, ref, FS, 0.0, None, SPAN)
    with pytest.raises(ValueError, match="alignment must be"):
        build_degree_input(meas, ref, FS, 80.0, None, SPAN, alignment="mileage")
    bad = meas.copy()
    bad[0, 0, 3] = np.nan
    with pytest.raises(ValueError, match="measured contains NaN"):
        build_degree_input(bad, ref, FS, 80.0, None, SPAN)


def test_degree_classes_match_the_paper_grids():
    corr, fast, ca = (DEGREE_CLASSES[k] for k in ("corrugation", "fastener_looseness", "ca_void"))
    assert (corr.num_classes, fast.num_classes, ca.num_classes) == (7, 15, 20)
    np.testing.assert_allclose(corr.values, [0.04, 0.05, 0.06, 0.07, 0.08, 0.09, 0.10])
    assert corr.unit == "mm" and fast.values[0] == 1 and fast.values[-1] == 15
    np.testing.assert_allclose(ca.values[-1], 6.5)
    np.testing.assert_allclose(np.diff(ca.values), 0.325)
    labels = np.arange(20)
    np.testing.assert_array_equal(ca.label_of(ca.value_of(labels)), labels)
    assert corr.label_of(0.07) == 3
    with pytest.raises(ValueError, match="not a class"):
        corr.label_of(0.065)
    with pytest.raises(ValueError, match="defect must be one of"):
        degree_classes("squat")
    assert type(corr).from_dict(corr.to_dict()) == corr


def test_a_third_record_channel_becomes_the_two_side_channels_after_the_papers_five():
    from rail_detect.degree_input import SIDE_DEGREE_CHANNELS, axle_box_half_difference

    meas, ref = _record(80.0)
    half_m, half_r = axle_box_half_difference(meas[:, :1], -meas[:, 1:]), 0.25 * ref[:, :1]
    out = build_degree_input(np.concatenate([meas, half_m], 1), np.concatenate([ref, half_r], 1), FS, 80.0, None,
                             SPAN, samples=512)
    plain = build_degree_input(meas, ref, FS, 80.0, None, SPAN, samples=512)
    assert out.shape == (4, len(SIDE_DEGREE_CHANNELS), 512)
    np.testing.assert_array_equal(out[:, :5], plain)
    # the side channels are placed on the span exactly as the vertical and lateral channels are
    both = build_degree_input(np.concatenate([half_m, half_m], 1), np.concatenate([half_r, half_r], 1), FS, 80.0,
                              None, SPAN, samples=512)
    np.testing.assert_allclose(out[:, 6], both[:, 3], atol=1e-6)
    np.testing.assert_allclose(out[:, 5], both[:, 1], atol=1e-6)
    np.testing.assert_allclose(half_m[:, 0], 0.5 * (meas[:, 0] + meas[:, 1]))
