"""Stage-2 network input: per wheelset 5 channels over a fixed length of track (seed 000 §5.2).

For wheelset ``i`` the paper's data matrix is

    Data_i = [lambda_i; Ahat_i^V; Ahat_i^L; A_i^V; A_i^L]      (5 rows, N columns)

with ``lambda_i`` the estimated corrugation wavelength (zero when there is no corrugation),
``Ahat`` the vertical / lateral axle-box accelerations of the same wheelset under normal
conditions and ``A`` the measured ones. The four wheelsets are stacked in passage order
(index 0 is the first wheelset to run over the span), giving ``(n_wheelsets, 5, L)``.

How the padding is interpreted
------------------------------
The paper keeps the sampling rate fixed, so a fixed length of track gives fewer samples at a
higher speed; it zero-pads the *end* of each record to one length, so that the data align and
the non-zero length carries the speed. Two alignments are offered:

``alignment="space"`` (default)
    Each channel is resampled (band-limited FFT resampling, see Notes) from time onto a uniform
    grid in distance, ``samples`` points over ``span_length_m`` (spacing
    ``span_length_m / samples``). Sample ``j`` is then the same mileage at every speed, so
    corrugation of a given wavelength has the same period in samples at 250 and at 350 km/h.
    Zero padding fills only the part of the span the record does not cover (a record that ends
    before the span does); speed information stays in the amplitudes and in where the
    vehicle's fixed-frequency resonances fall on the distance grid.
``alignment="time"`` (the paper's literal scheme)
    The first ``round(span_length_m * fs_hz / speed_mps)`` samples are kept at the original rate
    and zeros are appended up to ``samples``, which must be at least the span's sample count at
    the slowest speed (:func:`time_aligned_samples`).

In both modes all five channels are zero in the padded part (the wavelength channel is
constant over the covered part only), so "no data" is one unambiguous value.

Axle-box side channels (an extension beyond the paper)
------------------------------------------------------
A wheelset's centre vertical acceleration averages the two rails, so a defect on one rail
reaches it at about half strength and the same as on the other rail. Where each axle box has its
own accelerometer, records of shape ``(n_wheelsets, 3, n)`` carry a third channel, the half
difference ``(a_left - a_right) / 2`` of the left and right axle boxes' vertical accelerations
(m/s^2; :func:`axle_box_half_difference`), and the input gains two channels per wheelset,
:data:`SIDE_CHANNELS` (reference, measured), after the paper's five: ``(n_wheelsets, 7, L)``.

Notes
-----
Space resampling is band-limited (FFT) resampling of the record extended by reflected copies
of its ends (to avoid wrap-around ringing), with the fractional grid offset applied as a linear
phase, so sample ``j`` lies at ``j * span_length_m / samples`` to ~1e-3 of a sample. Decimation
is anti-aliased by the spectral truncation (content above the output Nyquist is dropped).
"""

from __future__ import annotations

import math
from typing import Literal

import numpy as np

__all__ = [
    "DEGREE_CHANNELS",
    "N_DEGREE_CHANNELS",
    "SIDE_CHANNELS",
    "SIDE_DEGREE_CHANNELS",
    "axle_box_half_difference",
    "build_degree_input",
    "degree_channels",
    "time_aligned_samples",
]

#: Channel names of one wheelset's data matrix, in order (SI units in the suffix).
DEGREE_CHANNELS: tuple[str, ...] = (
    "corrugation_wavelength_m",
    "reference_vertical_accel_mps2",
    "reference_lateral_accel_mps2",
    "measured_vertical_accel_mps2",
    "measured_lateral_accel_mps2",
)
N_DEGREE_CHANNELS = len(DEGREE_CHANNELS)

#: The two channels the axle-box side records add, after :data:`DEGREE_CHANNELS`.
SIDE_CHANNELS: tuple[str, ...] = (
    "reference_side_difference_accel_mps2",
    "measured_side_difference_accel_mps2",
)
#: Channel names of one wheelset's data matrix with axle-box side channels.
SIDE_DEGREE_CHANNELS: tuple[str, ...] = DEGREE_CHANNELS + SIDE_CHANNELS


def degree_channels(side_channels: bool = False) -> tuple[str, ...]:
    """Channel names of one wheelset's input: the paper's five, or seven with the side channels."""
    return SIDE_DEGREE_CHANNELS if side_channels else DEGREE_CHANNELS


def axle_box_half_difference(left: np.ndarray, right: np.ndarray) -> np.ndarray:
    """``(left - right) / 2`` of the left and right axle boxes' vertical accelerations, m/s^2.

    With rigid-wheelset kinematics this is ``b * roll''`` (``b`` the axle boxes' lateral
    position): the part of the axle-box response that tells one rail from the other.
    """
    return 0.5 * (np.asarray(left, dtype=np.float64) - np.asarray(right, dtype=np.float64))

Alignment = Literal["space", "time"]


def _positive(value: float, name: str) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise TypeError(f"{name} must be a positive real number; got {value!r}") from None
    if not math.isfinite(v) or v <= 0:
        raise ValueError(f"{name} must be a positive finite number; got {value!r}")
    return v


def _accel_array(x: object, name: str) -> np.ndarray:
    try:
        arr = np.asarray(x, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise TypeError(f"{name} must be a real array of shape (n_wheelsets, 2, n_samples): {exc}") from None
    if arr.ndim != 3 or arr.shape[1] not in (2, 3) or arr.shape[0] < 1 or arr.shape[2] < 2:
        raise ValueError(
            f"{name} must have shape (n_wheelsets, 2, n_samples) with channels "
            f"(vertical, lateral), or (n_wheelsets, 3, n_samples) with the axle-box side "
            f"half-difference third, and n_samples >= 2; got shape {arr.shape}"
        )
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} contains NaN or inf")
    return arr


def time_aligned_samples(span_length_m: float, fs_hz: float, min_speed_mps: float) -> int:
    """Sample count that holds ``span_length_m`` of track at the slowest speed (``alignment="time"``).

    Parameters
    ----------
    span_length_m : float
        Length of track per input, m.
    fs_hz : float
        Sampling rate, Hz.
    min_speed_mps : float
        Slowest speed the model must accept, m/s.

    Returns
    -------
    int
        ``ceil(span_length_m * fs_hz / min_speed_mps)``.
    """
    return int(math.ceil(_positive(span_length_m, "span_length_m") * _positive(fs_hz, "fs_hz")
                         / _positive(min_speed_mps, "min_speed_mps") - 1e-9))


def _resample_to_distance(seg: np.ndarray, ratio: float, n_out: int) -> np.ndarray:
    """Band-limited resampling of ``seg`` (channels, n): output ``j`` is input position ``j / ratio``.

    The record is extended by reflected copies of its ends (no wrap-around jump); the right
    extension is chosen so that the extended length times ``ratio`` is (nearly) an integer, and
    the fractional start offset is applied as a linear phase, so the grid is exact to ~1e-3
    samples rather than to the nearest output sample.
    """
    n = seg.shape[-1]
    pad = min(n - 1, max(8, n // 8))
    cand = np.arange(pad, min(n - 1, pad + 256) + 1)
    frac = (n + pad + cand) * ratio
    right = int(cand[np.argmin(np.abs(frac - np.round(frac)))])
    ext = np.concatenate([seg[..., pad:0:-1], seg, seg[..., -2:-right - 2:-1]], axis=-1)
    n_in = ext.shape[-1]
    total_out = max(2, int(round(n_in * ratio)))
    start_exact = pad * total_out / n_in
    s0 = int(math.floor(start_exact))
    phi = start_exact - s0
    spec = np.fft.rfft(ext, axis=-1)
    n_bins = min(spec.shape[-1], total_out // 2 + 1)
    out_spec = np.zeros(ext.shape[:-1] + (total_out // 2 + 1,), dtype=complex)
    out_spec[..., :n_bins] = spec[..., :n_bins]
    # drop the Nyquist bin of either length: it cannot carry a fractional shift
    if n_in % 2 == 0 and n_bins == spec.shape[-1]:
        out_spec[..., n_bins - 1] = 0.0
    if total_out % 2 == 0:
        out_spec[..., -1] = 0.0
    k = np.arange(out_spec.shape[-1])
    out_spec *= np.exp(2j * np.pi * k * phi / total_out)
    out = np.fft.irfft(out_spec, total_out, axis=-1) * (total_out / n_in)
    res = out[..., s0:s0 + n_out]
    if res.shape[-1] < n_out:  # rounding at the far end: repeat the last sample
        res = np.concatenate([res, np.repeat(res[..., -1:], n_out - res.shape[-1], axis=-1)], axis=-1)
    return res


def _place(acc: np.ndarray, fs: float, v: float, span: float, samples: int,
           alignment: Alignment) -> tuple[np.ndarray, int]:
    """Put records (nw, c, n) taken at speed ``v`` onto the span's L samples; returns (out, covered)."""
    nw, c, n = acc.shape
    out = np.zeros((nw, c, samples))
    n_span_exact = span * fs / v  # samples the span takes at this speed
    if alignment == "time":
        n_cov = min(n, int(round(n_span_exact)))
        out[..., :n_cov] = acc[..., :n_cov]
        return out, n_cov
    # one input sample beyond the span (when recorded) so the last grid point is interpolated
    n_use = min(n, int(math.floor(n_span_exact)) + 2)
    ratio = samples / n_span_exact  # output samples per input sample
    n_cov = min(samples, int(math.floor((n_use - 1) * ratio + 1e-9)) + 1)
    out[..., :n_cov] = _resample_to_distance(acc[..., :n_use], ratio, n_cov)
    return out, n_cov


def build_degree_input(
    measured: np.ndarray,
    reference: np.ndarray,
    fs_hz: float,
    speed_mps: float,
    wavelength_m: float | np.ndarray | None,
    span_length_m: float,
    samples: int = 2048,
    alignment: Alignment = "space",
    reference_speed_mps: float | None = None,
    dtype: type = np.float32,
) -> np.ndarray:
    """Stack the 5-channel data matrices of all wheelsets over one span of track.

    Parameters
    ----------
    measured : array_like, shape (n_wheelsets, 2, n_samples) or (n_wheelsets, 3, n_samples)
        Measured axle-box accelerations (vertical, lateral[, side half-difference]), m/s^2,
        wheelsets in passage order; sample 0 of wheelset ``i`` is where that wheelset enters the
        span.
    reference : array_like, the same number of channels as ``measured``
        Normal-condition accelerations of the same wheelsets over the same span, from sample 0 at
        the span start, m/s^2, at the same rate; taken at ``reference_speed_mps``.
    fs_hz : float
        Sampling rate of both records, Hz.
    speed_mps : float
        Vehicle speed over the span, m/s.
    wavelength_m : float, array_like of shape (n_wheelsets,), or None
        Estimated corrugation wavelength per wheelset (or one for all), m; ``None`` or 0 when
        there is no corrugation.
    span_length_m : float
        Fixed length of track of one input, m.
    samples : int, default 2048
        Output length ``L`` (samples along the span).
    alignment : {"space", "time"}, default "space"
        Resample onto a distance grid, or keep time samples and zero-pad (see module notes).
    reference_speed_mps : float, optional
        Speed of the reference run, m/s (default ``speed_mps``). With ``alignment="space"`` the
        reference is resampled with its own speed, so a reference run at another speed still
        lines up in mileage; ``alignment="time"`` needs the same speed.
    dtype : numpy dtype, default float32
        Output dtype.

    Returns
    -------
    numpy.ndarray, shape (n_wheelsets, 5, samples), or (n_wheelsets, 7, samples) for 3-channel records
        Channels in the order of :data:`DEGREE_CHANNELS` (:data:`SIDE_DEGREE_CHANNELS`); zeros
        where a record does not cover the span (the wavelength channel follows the measured
        record's coverage).

    Raises
    ------
    ValueError
        On a wrong shape (the message names the field and the expected shape), a non-positive
        rate, speed or length, a negative wavelength, or (``alignment="time"``) a span longer
        than ``samples`` at this speed or a reference at another speed.
    """
    meas = _accel_array(measured, "measured")
    ref = _accel_array(reference, "reference")
    if ref.shape[:2] != meas.shape[:2]:
        raise ValueError(
            f"reference must have shape (n_wheelsets, channels, n_reference_samples) with "
            f"(n_wheelsets, channels) = {meas.shape[:2]} as measured; got shape {ref.shape}"
        )
    fs = _positive(fs_hz, "fs_hz")
    v = _positive(speed_mps, "speed_mps")
    v_ref = v if reference_speed_mps is None else _positive(reference_speed_mps, "reference_speed_mps")
    span = _positive(span_length_m, "span_length_m")
    if isinstance(samples, bool) or not isinstance(samples, (int, np.integer)) or samples < 8:
        raise ValueError(f"samples must be an integer >= 8; got {samples!r}")
    if alignment not in ("space", "time"):
        raise ValueError(f"alignment must be 'space' or 'time'; got {alignment!r}")
    nw = meas.shape[0]

    if wavelength_m is None:
        lam = np.zeros(nw)
    else:
        lam = np.asarray(wavelength_m, dtype=np.float64)
        if lam.ndim == 0:
            lam = np.full(nw, float(lam))
        elif lam.shape != (nw,):
            raise ValueError(
                f"wavelength_m must be a scalar, None or shape (n_wheelsets,) = ({nw},); got shape {lam.shape}"
            )
        if not np.all(np.isfinite(lam)) or np.any(lam < 0):
            raise ValueError(f"wavelength_m must be finite and >= 0 m (0 = no corrugation); got {wavelength_m!r}")

    if alignment == "time":
        n_span = int(round(span * fs / v))
        if n_span > samples:
            raise ValueError(
                f"samples={samples} is too short for alignment='time': {span} m at {v} m/s and "
                f"{fs} Hz takes {n_span} samples (use time_aligned_samples for the slowest speed)"
            )
        if not math.isclose(v_ref, v, rel_tol=1e-6):
            raise ValueError(
                f"alignment='time' needs the reference at the measured speed {v} m/s; got "
                f"reference_speed_mps={v_ref} (use alignment='space')"
            )

    sides = meas.shape[1] == 3
    out = np.zeros((nw, len(degree_channels(sides)), samples), dtype=np.float64)
    r, _ = _place(ref, fs, v_ref, span, samples, alignment)
    m, n_cov = _place(meas, fs, v, span, samples, alignment)
    out[:, 1:3], out[:, 3:5] = r[:, :2], m[:, :2]
    if sides:
        out[:, 5], out[:, 6] = r[:, 2], m[:, 2]
    out[:, 0, :n_cov] = lam[:, None]
    return out.astype(dtype, copy=False)
