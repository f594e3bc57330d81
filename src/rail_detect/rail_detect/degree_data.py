"""Stage-2 training data: one ``(n_wheelsets, 5, L)`` input per defective run of a dataset.

For every defective run of a :mod:`rail_sim.dataset` dataset whose defect type has a degree
model (corrugation, loose fasteners, CA mortar void) the span of track around the defect,
``[start_m - span_before_m, start_m - span_before_m + span_length_m]`` with ``start_m`` the
defect's absolute track coordinate from its RunSpec, is cut from all wheelsets in passage order
(each wheelset from the sample where *it* enters the span) and stacked with the same span of
the run's healthy twin (the normal-condition reference) by
:func:`rail_detect.degree_input.build_degree_input` (seed 000 §5.2, Data_i).

Measurement noise
-----------------
The simulated records are noiseless and a twin runs over exactly the same irregularity, so a
noiseless reference would cancel the track's roughness exactly, which no recorded reference
does. As in :mod:`rail_detect.training_data`, the measured run gets white noise of
``noise_percent`` % of its RMS (seed: the run's ``noise_seed``) and the reference gets the same
level with another seed (a second pass over the same healthy track).

Wavelength channel
------------------
For a corrugation run the wavelength channel is the wavelength that
:func:`rail_features.corrugation.corrugation_indices` estimates from the measured vertical
acceleration of each wheelset over the corrugated stretch (EEMD, IMF screening, main frequency;
``lambda = V / f_m``); zero for the other defect types (the paper's convention).

Sampling rate
-------------
``sampling_hz`` below the dataset's rate decimates the records first (``scipy.signal.
resample_poly``, anti-aliased), which is how Table 12's 5 and 2.5 kHz rows are made from a
10 kHz dataset.

Several datasets
----------------
``dataset_dir`` may name several dataset directories (a sequence, or one string joined with
``os.pathsep`` as ``PATH`` is, which is how :attr:`DegreeData.dataset` records them): their
inputs are built alike and concatenated (:func:`concat_degree_data`), e.g. two sweeps of the
same defect with other irregularity seeds.

Grouping
--------
Every sample keeps its vehicle, speed (km/h) and irregularity seed, so that evaluation can hold
out whole speeds with their seeds (:func:`held_out_split`).
"""

from __future__ import annotations

import math
import os
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any, Iterable, Sequence

import numpy as np

from rail_msgs_py.channels import side_channels, wheelset_channels

from .degree_classes import degree_classes
from .degree_input import axle_box_half_difference, build_degree_input

try:
    from tqdm.auto import tqdm
except ImportError:  # pragma: no cover
    tqdm = None

__all__ = [
    "DEFECT_OF_LABEL",
    "LABEL_OF_DEFECT",
    "DegreeSpanConfig",
    "DegreeData",
    "span_start_m",
    "wheelset_span_records",
    "decimate_record",
    "estimate_wavelength_m",
    "transform_input",
    "lowpass_residual",
    "gain_scale",
    "GAIN_DEPTH_UNIT_M",
    "run_degree_input",
    "defect_place_targets",
    "build_degree_data",
    "concat_degree_data",
    "dataset_dirs",
    "runs_of",
    "held_out_split",
    "wheel_flat_runs",
]

#: Dataset label (RunSpec.label) -> degree model key (degree_classes.DEGREE_CLASSES).
DEFECT_OF_LABEL: dict[str, str] = {
    "rail_corrugation": "corrugation",
    "fastener_looseness": "fastener_looseness",
    "ca_mortar_disengagement": "ca_void",
}
LABEL_OF_DEFECT: dict[str, str] = {v: k for k, v in DEFECT_OF_LABEL.items()}


@dataclass(frozen=True)
class DegreeSpanConfig:
    """How a stage-2 input is cut from a run.

    Attributes
    ----------
    span_length_m : float
        Length of track per input, m (must hold the longest defect: 15 x 0.65 m fasteners).
    span_before_m : float
        Track ahead of the defect start included in the span, m.
    samples : int
        Output length L (see build_degree_input).
    alignment : {"space", "time"}
    sampling_hz : float or None
        Rate of the input; None keeps the dataset's. Lower rates are decimated from it.
    noise_percent : float
        White measurement noise, % of RMS, on measured and reference records.
    wavelength_trials : int
        EEMD ensemble size of the wavelength estimate.
    wavelength_method : {"eemd", "spectral_peak"}
        ``eemd``: corrugation_indices (EEMD, IMF screening, main frequency of the reconstruction);
        ``spectral_peak``: main_frequency of the raw vertical record in the same wavelength band
        (about 20x cheaper; on the simulated runs both agree to < 0.5 mm).
    measured_minus_reference : bool
        Channels 3-4 carry ``A - Ahat`` instead of ``A`` (an invertible linear recombination of
        Data_i: the same information, with the defect response separated from the roughness).
    reference_rms_normalise : bool
        Divide the four acceleration channels of each input by the RMS of its own reference
        channels (all wheelsets): the response of the vehicle to the track grows with speed, and
        this takes the speed's overall scale out while the reference keeps the track's shape.
    log_amplitude_mps2 : float or None
        If set, acceleration channels become ``sign(x) log(1 + |x| / a0)`` with this ``a0``
        (m/s^2): the defect responses span three decades, which a linear input squashes.
    gain_normalise : bool
        Divide the four acceleration channels of wheelset ``w`` by ``G_w(V, lambda) x 0.1 mm``,
        the simulated axle-box acceleration amplitude per 0.1 mm of corrugation depth at the
        run's speed and the estimated wavelength (:mod:`rail_detect.corrugation_gain`, the
        median of the wheelsets' wavelength estimates). The corrugation response then reads
        directly in units of 0.1 mm of depth at every speed and wavelength; the speed- and
        wavelength-dependent vehicle-track transfer (including the bogie phase) is taken out by
        physics, not learned. Corrugation models only; needs a gain of the run's vehicle.
    start_jitter_m : float
        Training for an uncertain span start, m (0: the input starts exactly ``span_before_m``
        ahead of the true defect start). The detector node cuts the span from the stage-1 span
        start, which is off from the true start by metres (median localisation error 1.85 m on
        the stage-1 held-out runs), and a model trained on exactly aligned spans reads a shifted
        defect as another degree (the first CA models: 94 % aligned, 26-31 % at 0.25 m, 8-10 %
        at 1 m). With ``start_jitter_m > 0`` the inputs are built over ``margin`` extra samples
        of track on each side (``round(start_jitter_m / (span_length_m / samples))``) and
        training crops each one at a uniformly drawn offset in ``[-margin, margin]`` samples per
        epoch (:attr:`DegreeData.margin`). ``span_before_m`` must then leave room ahead of the
        defect for the earliest start. Space alignment only. The node builds the same margins
        and reads the span cut from their centre (the FFT resampling depends on the record length).
    side_channels : bool
        Add the half difference of the left and right axle boxes' vertical accelerations,
        reference and measured, as channels 5 and 6 of each wheelset
        (:data:`rail_detect.degree_input.SIDE_DEGREE_CHANNELS`): a group of loose fasteners on
        one rail shows in it at full strength. Needs datasets with ``axle_box_sides``; the
        measured-minus-reference, gain and RMS options act on these channels as on the others.
    residual_lowpass_m : float or None
        If set (m), the measured-minus-reference channels keep only wavelengths longer than this:
        a zero-phase 4th-order Butterworth low-pass along the track (:func:`lowpass_residual`),
        applied to the whole input with its margins before any crop. The part of a CA void's
        response that the static wheel loads drive (the extra deflection over the unsupported
        length) is the same on every track realisation; the part the irregularity drives is not, and
        lies at shorter wavelengths ("CA voids: the quasi-static response" in
        models/README_degree.md). Needs ``measured_minus_reference`` and space alignment;
        ``2 * span_length_m / samples < residual_lowpass_m <= span_length_m``.
    """

    span_length_m: float = 12.0
    span_before_m: float = 1.0
    samples: int = 1024
    alignment: str = "space"
    sampling_hz: float | None = None
    noise_percent: float = 2.0
    wavelength_trials: int = 8
    measured_minus_reference: bool = False
    log_amplitude_mps2: float | None = None
    wavelength_method: str = "eemd"
    reference_rms_normalise: bool = False
    gain_normalise: bool = False
    start_jitter_m: float = 0.0
    side_channels: bool = False
    residual_lowpass_m: float | None = None

    def __post_init__(self) -> None:
        if not (math.isfinite(self.start_jitter_m) and 0 <= self.start_jitter_m <= 0.5 * self.span_length_m):
            raise ValueError(f"start_jitter_m must be in [0, span_length_m / 2] m; got {self.start_jitter_m!r}")
        if self.start_jitter_m > 0 and self.reference_rms_normalise and self.log_amplitude_mps2 is not None:
            raise ValueError("start_jitter_m > 0 with reference_rms_normalise needs log_amplitude_mps2 None "
                             "(each crop is normalised again by its own reference RMS)")
        if self.start_jitter_m > 0 and self.alignment != "space":
            raise ValueError("start_jitter_m > 0 needs alignment 'space' (crops are whole samples of track)")
        if not self.span_length_m > 0 or self.span_before_m < 0:
            raise ValueError("span_length_m must be > 0 m and span_before_m >= 0 m")
        if self.alignment not in ("space", "time"):
            raise ValueError(f"alignment must be 'space' or 'time'; got {self.alignment!r}")
        if self.sampling_hz is not None and not self.sampling_hz > 0:
            raise ValueError(f"sampling_hz must be > 0 Hz or None; got {self.sampling_hz!r}")
        if self.wavelength_method not in ("eemd", "spectral_peak"):
            raise ValueError(f"wavelength_method must be 'eemd' or 'spectral_peak'; got {self.wavelength_method!r}")
        if self.log_amplitude_mps2 is not None and not self.log_amplitude_mps2 > 0:
            raise ValueError(f"log_amplitude_mps2 must be > 0 m/s^2 or None; got {self.log_amplitude_mps2!r}")
        if not 0 <= self.noise_percent <= 50:
            raise ValueError(f"noise_percent must be in [0, 50]; got {self.noise_percent!r}")
        if self.residual_lowpass_m is not None:
            lo = 2.0 * self.span_length_m / self.samples
            lam = self.residual_lowpass_m
            if not (isinstance(lam, (int, float)) and math.isfinite(lam) and lo < lam <= self.span_length_m):
                raise ValueError(f"residual_lowpass_m must be None or a wavelength in ({lo:.4g}, "
                                 f"{self.span_length_m:g}] m (twice the sample spacing to the span length); "
                                 f"got {lam!r}")
            if not self.measured_minus_reference or self.alignment != "space":
                raise ValueError("residual_lowpass_m needs measured_minus_reference and alignment 'space' "
                                 "(it filters the residual along the track)")

    def to_dict(self) -> dict[str, Any]:
        """JSON form (model metadata ``extra``); ``side_channels`` and ``residual_lowpass_m`` only
        when set, so the metadata of models without them stays as it was."""
        d = asdict(self)
        if not self.side_channels:
            del d["side_channels"]
        if self.residual_lowpass_m is None:
            del d["residual_lowpass_m"]
        return d

    @property
    def margin_samples(self) -> int:
        """Extra samples of track built on each side of the span for ``start_jitter_m``."""
        return int(round(self.start_jitter_m * self.samples / self.span_length_m))

    def with_margin(self) -> "DegreeSpanConfig":
        """The configuration that builds a span and its margins in one input (no jitter of its own)."""
        m = self.margin_samples
        if m == 0:
            return self
        dx = self.span_length_m / self.samples
        return replace(self, span_before_m=self.span_before_m + m * dx,
                       span_length_m=self.span_length_m + 2 * m * dx, samples=self.samples + 2 * m,
                       start_jitter_m=0.0)


@dataclass
class DegreeData:
    """Stage-2 inputs of one defect type with labels and grouping keys.

    Attributes
    ----------
    defect : str
        Degree model key (``corrugation``, ``fastener_looseness``, ``ca_void``).
    X : ndarray, shape (N, n_wheelsets, 5, L), float32
    y : ndarray, shape (N,), int64
        Degree labels (degree_classes).
    degree : ndarray, shape (N,)
        Degree values in the class unit (mm, count, m).
    vehicle, run_id : ndarray of str, shape (N,)
    speed_kmh : ndarray, shape (N,)
    irregularity_seed : ndarray of int, shape (N,)
    wavelength_m : ndarray, shape (N, n_wheelsets)
        Wavelength channel values (0 for non-corrugation runs).
    fs_hz : float
        Sampling rate of the input records, Hz.
    config : DegreeSpanConfig
    dataset : str
        Dataset directory it came from (several: joined with ``os.pathsep``).
    gains : dict of str to CorrugationGain
        The corrugation gains the inputs were normalised with (``config.gain_normalise``).
    margin : int
        Samples of extra track before and after the span in ``X`` (``config.start_jitter_m``):
        the input proper of a sample is ``X[..., margin:margin + config.samples]``
        (:meth:`centred`), and :meth:`crops` / :meth:`jittered` cut it at other starts.
    """

    defect: str
    X: np.ndarray
    y: np.ndarray
    degree: np.ndarray
    vehicle: np.ndarray
    run_id: np.ndarray
    speed_kmh: np.ndarray
    irregularity_seed: np.ndarray
    wavelength_m: np.ndarray
    fs_hz: float
    config: DegreeSpanConfig = field(default_factory=DegreeSpanConfig)
    dataset: str = ""
    gains: dict[str, Any] = field(default_factory=dict)
    margin: int = 0

    def __len__(self) -> int:
        return int(self.y.shape[0])

    @property
    def input_shape(self) -> tuple[int, int, int]:
        """Shape of one sample, (n_wheelsets, 5, L), margins included."""
        return tuple(int(s) for s in self.X.shape[1:])  # type: ignore[return-value]

    def crops(self, offsets: Any) -> "DegreeData":
        """The samples cut at per-sample starts ``offsets`` (int, shape (N,), in ``[0, 2 margin]``
        samples; ``margin`` is the true span start), without margins. With
        ``config.reference_rms_normalise`` each cut is normalised again by its own reference RMS,
        as the node normalises the span it reads."""
        k = np.asarray(offsets)
        if k.shape != (len(self),) or not np.issubdtype(k.dtype, np.integer):
            raise ValueError(f"offsets must be integers of shape ({len(self)},); got {k.dtype} {k.shape}")
        if k.size and (k.min() < 0 or k.max() > 2 * self.margin):
            raise ValueError(f"offsets must lie in [0, {2 * self.margin}] samples (margin {self.margin})")
        n = self.X.shape[-1] - 2 * self.margin
        idx = k[:, None] + np.arange(n)[None, :]
        X = np.take_along_axis(self.X, idx[:, None, None, :], axis=-1)
        if self.config.reference_rms_normalise and self.margin:
            # normalised over span + margins; the node normalises the span it reads
            normalise_reference_rms(X)
        return replace(self, X=X, margin=0)

    def centred(self) -> "DegreeData":
        """The inputs proper (span start exactly ``span_before_m`` ahead of the defect start)."""
        return self if self.margin == 0 else self.crops(np.full(len(self), self.margin))

    def jittered(self, seed: int, within_m: float | None = None) -> "DegreeData":
        """Each sample cut at a start drawn uniformly within ``within_m`` (m; default
        ``config.start_jitter_m``, the whole margins) of the exact one (``seed``): the span as a
        stage-1 start off by up to that much gives it. ``within_m`` 0 gives :meth:`centred`."""
        if self.margin == 0:
            return self
        return self.crops(self.start_offsets(seed, within_m))

    def start_offsets(self, seed: int, within_m: float | None = None) -> np.ndarray:
        """The crop starts :meth:`jittered` cuts at (int, shape (N,), samples into ``X``;
        ``margin`` is the exact start)."""
        w = self.margin
        if within_m is not None:
            w = int(round(float(within_m) * self.config.samples / self.config.span_length_m))
            if not 0 <= w <= self.margin:
                raise ValueError(f"within_m must be in [0, {self.config.start_jitter_m:g}] m (the margins); "
                                 f"got {within_m!r}")
        if self.margin == 0:
            return np.zeros(len(self), dtype=np.int64)
        rng = np.random.default_rng(seed)
        return self.margin + rng.integers(-w, w + 1, len(self))

    def subset(self, mask: np.ndarray) -> "DegreeData":
        """Samples selected by a boolean mask or an index array."""
        idx = np.asarray(mask)
        if idx.dtype == bool:
            if idx.shape != (len(self),):
                raise ValueError(f"mask must have shape ({len(self)},); got {idx.shape}")
            idx = np.flatnonzero(idx)
        return replace(self, X=self.X[idx], y=self.y[idx], degree=self.degree[idx],
                       vehicle=self.vehicle[idx], run_id=self.run_id[idx],
                       speed_kmh=self.speed_kmh[idx], irregularity_seed=self.irregularity_seed[idx],
                       wavelength_m=self.wavelength_m[idx])

    def for_vehicle(self, vehicle: str) -> "DegreeData":
        """Samples of one vehicle type; ValueError naming the available ones if none."""
        mask = self.vehicle == vehicle
        if not mask.any():
            raise ValueError(f"vehicle {vehicle!r} is not in the data; available: {sorted(set(self.vehicle))}")
        return self.subset(mask)

    def manifest(self) -> dict[str, Any]:
        """What the samples are made of (hashed into the model metadata)."""
        return {"dataset": self.dataset, "defect": self.defect, "fs_hz": self.fs_hz,
                "config": self.config.to_dict(), "run_ids": [str(r) for r in self.run_id]}


#: Depth unit of gain-normalised channels, m (0.1 mm: the deepest corrugation class reads ~1).
GAIN_DEPTH_UNIT_M = 1e-4


def gain_scale(gain: Any, speed_mps: Any, wavelength_m: Any) -> np.ndarray:
    """Per-wheelset factors ``1 / (G_w(V, lambda) x 0.1 mm)`` of :attr:`DegreeSpanConfig.gain_normalise`.

    Parameters
    ----------
    gain : rail_detect.corrugation_gain.CorrugationGain
    speed_mps : float or array, shape (N,)
    wavelength_m : array, shape (n_wheelsets,) or (N, n_wheelsets)
        Wavelength estimates per wheelset (m); the median of the positive ones is used.

    Returns
    -------
    ndarray, shape (n_wheelsets,) or (N, n_wheelsets), in (m/s^2)^-1

    Raises
    ------
    ValueError
        No positive wavelength estimate, or a wheelset without a gain.
    """
    lam = np.asarray(wavelength_m, dtype=float)
    lam2 = np.atleast_2d(lam)
    v = np.broadcast_to(np.asarray(speed_mps, dtype=float).reshape(-1), (lam2.shape[0],))
    pos = np.where(lam2 > 0, lam2, np.nan)
    if np.any(np.all(np.isnan(pos), axis=1)):
        raise ValueError("wavelength_m: gain normalisation needs a positive wavelength estimate (m)")
    lam_mid = np.nanmedian(pos, axis=1)
    nw = lam2.shape[1]
    w = np.arange(1, nw + 1)
    g = gain.gain(v[:, None], lam_mid[:, None], w[None, :])
    out = 1.0 / (g * GAIN_DEPTH_UNIT_M)
    return out.reshape(lam.shape)


def normalise_reference_rms(x: np.ndarray) -> np.ndarray:
    """Divide the acceleration channels (1 onwards) of each input by the RMS of its own reference
    vertical and lateral channels over all its wheelsets and samples, in place
    (:attr:`DegreeSpanConfig.reference_rms_normalise`).

    ``x`` is one input ``(nw, C, L)`` or a stack ``(N, nw, C, L)``, C = 5 or 7; returns ``x``.
    """
    ref = x[..., 1:3, :].astype(np.float64)
    rms = np.sqrt((ref ** 2).mean(axis=(-3, -2, -1), keepdims=True))
    x[..., 1:, :] /= np.maximum(rms, 1e-12).astype(x.dtype)
    return x


def transform_input(x: np.ndarray, config: DegreeSpanConfig, *, gain: Any = None, speed_mps: Any = None,
                    wavelength_m: Any = None) -> np.ndarray:
    """Apply the optional input recombination / compression of ``config`` to ``(..., C, L)`` inputs
    (C = 5, or 7 with side channels).

    ``gain`` (a CorrugationGain of the vehicle), ``speed_mps`` (m/s; shape (N,) for a stack) and
    ``wavelength_m`` (per wheelset, m) are needed when ``config.gain_normalise`` is set.
    """
    if (not config.measured_minus_reference and config.log_amplitude_mps2 is None
            and not config.reference_rms_normalise and not config.gain_normalise):
        return x
    y = np.array(x, dtype=np.float32, copy=True)
    if config.measured_minus_reference:
        y[..., 3:5, :] -= y[..., 1:3, :]
        if y.shape[-2] == 7:
            y[..., 6, :] -= y[..., 5, :]
    if config.residual_lowpass_m is not None:
        residual = [3, 4, 6] if y.shape[-2] == 7 else [3, 4]
        y[..., residual, :] = lowpass_residual(y[..., residual, :], config.span_length_m / config.samples,
                                               config.residual_lowpass_m)
    if config.gain_normalise:
        if gain is None or speed_mps is None or wavelength_m is None:
            raise ValueError("gain_normalise: gain, speed_mps and wavelength_m are required")
        scale = gain_scale(gain, speed_mps, wavelength_m)
        if scale.shape != y.shape[:-2]:
            raise ValueError(f"wavelength_m: shape {np.shape(wavelength_m)} does not match inputs {y.shape}")
        y[..., 1:, :] *= scale[..., None, None].astype(np.float32)
    if config.reference_rms_normalise:
        normalise_reference_rms(y)
    if config.log_amplitude_mps2 is not None:
        a = y[..., 1:, :]
        y[..., 1:, :] = np.sign(a) * np.log1p(np.abs(a) / config.log_amplitude_mps2)
    return y


def lowpass_residual(x: np.ndarray, spacing_m: float, wavelength_m: float) -> np.ndarray:
    """Zero-phase low-pass of ``x (..., n)`` sampled every ``spacing_m`` along the track, keeping
    wavelengths longer than ``wavelength_m`` (m): a 4th-order Butterworth run forward and back
    (``scipy.signal.sosfiltfilt``, odd extension at the ends), so -6 dB at the cut-off. float32 out."""
    from scipy.signal import butter, sosfiltfilt

    wn = 2.0 * spacing_m / wavelength_m  # the cut-off over the Nyquist wavenumber 1 / (2 spacing)
    if not 0 < wn < 1:
        raise ValueError(f"wavelength_m must exceed twice spacing_m ({2 * spacing_m:.4g} m); got {wavelength_m!r}")
    sos = butter(4, wn, "low", output="sos")
    return sosfiltfilt(sos, np.asarray(x, dtype=np.float64), axis=-1).astype(np.float32)


def span_start_m(defect: dict[str, Any], config: DegreeSpanConfig) -> float:
    """Track coordinate where the stage-2 span of a defect starts, m."""
    return float(defect["start_m"]) - config.span_before_m


def decimate_record(accel: np.ndarray, fs_hz: float, target_hz: float | None) -> tuple[np.ndarray, float]:
    """Anti-aliased decimation of ``accel (..., n)`` from ``fs_hz`` to ``target_hz`` (an integer factor)."""
    if target_hz is None or math.isclose(target_hz, fs_hz, rel_tol=1e-9):
        return np.asarray(accel, dtype=np.float64), float(fs_hz)
    q = fs_hz / target_hz
    if q < 1 or abs(q - round(q)) > 1e-9:
        raise ValueError(f"sampling_hz {target_hz} Hz must divide the dataset rate {fs_hz} Hz by an integer")
    from scipy.signal import resample_poly

    return resample_poly(np.asarray(accel, dtype=np.float64), 1, int(round(q)), axis=-1), float(target_hz)


def wheelset_span_records(accel: np.ndarray, fs_hz: float, speed_mps: float, start_mileage_m: float,
                          wheelset_offsets_m: Sequence[float], span_start: float,
                          span_length_m: float) -> np.ndarray:
    """Cut one span of track from every wheelset's record, in passage order.

    Parameters
    ----------
    accel : ndarray, shape (c * n_wheelsets, n)
        ``c`` channels per wheelset in wheelset order, m/s^2: ``wheelset_i/vertical,
        wheelset_i/lateral`` (c = 2), and the axle-box side half-difference third (c = 3).
    fs_hz, speed_mps : float
        Rate (Hz) and speed (m/s).
    start_mileage_m : float
        Track coordinate of the reference point at sample 0, m.
    wheelset_offsets_m : sequence of float
        Distance of each wheelset behind the reference point, m (passage order = increasing).
    span_start, span_length_m : float
        Track coordinate of the span start and its length, m.

    Returns
    -------
    ndarray, shape (n_wheelsets, c, m)
        ``m = floor(span_length_m * fs / v) + 2`` samples from where each wheelset enters the
        span; zero where the record ends first (build_degree_input pads those anyway).
    """
    a = np.asarray(accel, dtype=np.float64)
    offsets = np.asarray(wheelset_offsets_m, dtype=np.float64)
    nw = offsets.size
    if a.ndim != 2 or a.shape[0] not in (2 * nw, 3 * nw):
        raise ValueError(f"accel must have shape (2 * n_wheelsets, n) = ({2 * nw}, n), or ({3 * nw}, n) "
                         f"with side channels; got {a.shape}")
    c = a.shape[0] // nw
    m = int(math.floor(span_length_m * fs_hz / speed_mps)) + 2
    out = np.zeros((nw, c, m))
    for w in range(nw):
        k0 = int(math.ceil((span_start + offsets[w] - start_mileage_m) * fs_hz / speed_mps - 1e-9))
        if k0 < 0:
            raise ValueError(f"wheelset {w + 1} enters the span at {span_start} m before the record starts")
        seg = a[c * w:c * w + c, k0:k0 + m]
        out[w, :, :seg.shape[1]] = seg
    return out


def estimate_wavelength_m(vertical: np.ndarray, fs_hz: float, speed_mps: float, trials: int = 8,
                          seed: int = 0, method: str = "eemd",
                          wavelength_range_m: tuple[float, float] = (0.03, 0.5)) -> float:
    """Corrugation wavelength (m) of a vertical record (see DegreeSpanConfig.wavelength_method)."""
    from rail_features.corrugation import corrugation_indices, main_frequency

    if method == "spectral_peak":
        band = (speed_mps / wavelength_range_m[1], min(speed_mps / wavelength_range_m[0], 0.45 * fs_hz))
        return float(speed_mps / main_frequency(vertical, fs_hz, band))
    if method != "eemd":
        raise ValueError(f"method must be 'eemd' or 'spectral_peak'; got {method!r}")
    return float(corrugation_indices(vertical, fs_hz, speed_mps, wavelength_range_m, trials=trials,
                                     seed=seed).wavelength_m)


def _noisy(x: np.ndarray, percent: float, seed: int) -> np.ndarray:
    if percent <= 0:
        return x
    from rail_sim.signal_out import add_white_noise

    return add_white_noise(x, percent, int(seed) % (2 ** 63))


def _measured_records(run: Any, config: DegreeSpanConfig, noise_seed: int) -> tuple[np.ndarray, float]:
    """A run's records at the input rate with the input's measurement noise: ``(2 nw, n)``
    (vertical, lateral per wheelset), or ``(3 nw, n)`` with ``config.side_channels`` (the axle-box
    half-difference third, from left and right axle boxes that each get their own noise)."""
    nw = len(run.wheelset_offsets_m)
    rec, fs = decimate_record(run.accel[:2 * nw], run.sample_rate_hz, config.sampling_hz)
    rec = _noisy(rec, config.noise_percent, noise_seed)
    if not config.side_channels:
        return rec, fs
    boxes, _ = decimate_record(run.accel[2 * nw:4 * nw], run.sample_rate_hz, config.sampling_hz)
    boxes = _noisy(boxes, config.noise_percent, (noise_seed * 6151 + 2) % (2 ** 63))
    out = np.empty((3 * nw, rec.shape[1]))
    out[0::3], out[1::3] = rec[0::2], rec[1::2]
    out[2::3] = axle_box_half_difference(boxes[0::2], boxes[1::2])
    return out, fs


def run_degree_input(spec: Any, run: Any, twin_run: Any, twin_spec: Any,
                     config: DegreeSpanConfig, gain: Any = None) -> tuple[np.ndarray, np.ndarray, float]:
    """Stage-2 input of one defective run and its healthy twin (``gain``: the vehicle's
    CorrugationGain, needed with ``config.gain_normalise``).

    Returns
    -------
    x : ndarray, shape (n_wheelsets, 5, L) (7 with ``config.side_channels``), float32
    wavelength_m : ndarray, shape (n_wheelsets,)
    fs_hz : float
        Rate of the records used.
    """
    for r, sp in ((run, spec), (twin_run, twin_spec)):
        nw = len(r.wheelset_offsets_m)
        expected = wheelset_channels(nw)
        sides = side_channels(nw, ("vertical",))
        if tuple(r.channels) not in (expected, expected + sides):
            raise ValueError(f"run channels must be {expected}, optionally followed by {sides}; "
                             f"got {tuple(r.channels)}")
        if config.side_channels and tuple(r.channels) != expected + sides:
            raise ValueError(f"side_channels needs the axle-box channels {sides} (a sweep with "
                             f"axle_box_sides: true); run {sp.run_id} has {tuple(r.channels)}")
    twin_seed = (int(twin_spec.noise_seed) * 7919 + 1) % (2 ** 63)
    meas, fs = _measured_records(run, config, int(spec.noise_seed))
    ref, fs_ref = _measured_records(twin_run, config, twin_seed)
    if not math.isclose(fs, fs_ref):
        raise ValueError(f"run {spec.run_id} and its twin have different rates ({fs} / {fs_ref} Hz)")
    start = span_start_m(spec.defect, config)
    m_rec = wheelset_span_records(meas, fs, run.speed_mps, run.start_mileage_m, run.wheelset_offsets_m,
                                  start, config.span_length_m)
    r_rec = wheelset_span_records(ref, fs, twin_run.speed_mps, twin_run.start_mileage_m,
                                  twin_run.wheelset_offsets_m, start, config.span_length_m)
    nw = m_rec.shape[0]
    lam = np.zeros(nw)
    if spec.label == "rail_corrugation":
        length = float(spec.defect.get("length_m", config.span_length_m))
        corr = wheelset_span_records(meas, fs, run.speed_mps, run.start_mileage_m, run.wheelset_offsets_m,
                                     float(spec.defect["start_m"]),
                                     min(length, config.span_length_m - config.span_before_m))
        for w in range(nw):
            lam[w] = estimate_wavelength_m(corr[w, 0], fs, run.speed_mps, config.wavelength_trials,
                                           seed=int(spec.noise_seed) % (2 ** 32), method=config.wavelength_method)
    x = build_degree_input(m_rec, r_rec, fs, run.speed_mps, lam, config.span_length_m, config.samples,
                           config.alignment, reference_speed_mps=twin_run.speed_mps)
    return transform_input(x, config, gain=gain, speed_mps=run.speed_mps, wavelength_m=lam), lam, fs


def _job(args: tuple) -> tuple:
    root, i, config, gains = args
    from rail_sim.dataset.store import Dataset

    with Dataset(root) as ds:
        spec = ds.specs[i]
        t = ds.twin_of(i)
        x, lam, fs = run_degree_input(spec, ds[i], ds[t], ds.specs[t], config, gains.get(spec.vehicle))
    return i, x, lam, fs


def dataset_dirs(dataset_dir: str | Path | Sequence[str | Path]) -> list[str]:
    """The dataset directories ``dataset_dir`` names: a path, a sequence of paths, or paths
    joined with ``os.pathsep``. ValueError if it names none or one twice."""
    parts = [dataset_dir] if isinstance(dataset_dir, (str, Path)) else list(dataset_dir)
    dirs = [d for p in parts for d in str(p).split(os.pathsep) if d]
    if not dirs:
        raise ValueError(f"dataset_dir names no dataset directory; got {dataset_dir!r}")
    if len(set(dirs)) != len(dirs):
        raise ValueError(f"dataset_dir names a directory twice: {dirs}")
    return dirs


def runs_of(dataset_dir: str | Path | Sequence[str | Path], run_ids: Iterable[str]) -> list[tuple[str, Any]]:
    """``(dataset directory, RunSpec)`` of each run id among the directories ``dataset_dir``
    names (:func:`dataset_dirs`); ValueError naming the ids found in none of them."""
    from rail_sim.dataset.store import Dataset

    where: dict[str, tuple[str, Any]] = {}
    for d in dataset_dirs(dataset_dir):
        with Dataset(d) as ds:
            where.update({s.run_id: (d, s) for s in ds.specs})
    ids = [str(r) for r in run_ids]
    missing = [r for r in ids if r not in where]
    if missing:
        raise ValueError(f"runs {missing[:3]} are in none of the datasets {dataset_dirs(dataset_dir)}")
    return [where[r] for r in ids]


def wheel_flat_runs(dataset_dir: str | Path | Sequence[str | Path], run_ids: Iterable[str]) -> int:
    """How many of the runs ``run_ids`` had a flat wheel on the running vehicle (``RunSpec.wheel_flat``).

    A degree model records this count of its training runs (metadata ``extra.wheel_flat_runs``);
    the estimator reads a vehicle judged to have a flat wheel with a model trained on such runs,
    where there is one (``DegreeEstimator``, "A flat wheel on the running vehicle").
    """
    return sum(1 for _, spec in runs_of(dataset_dir, run_ids) if getattr(spec, "wheel_flat", None))


def defect_place_targets(data: DegreeData) -> np.ndarray:
    """Where each sample's defect starts against the slab track, as regression targets.

    The start is the run's ``defect.start_m`` (track coordinate, m; read from the datasets
    ``data.dataset`` names). Its phase in the slab pitch (slab joints at multiples of
    :attr:`rail_sim.track.SlabParameters.pitch_m`, 6.5 m, from mileage 0) and in the fastener
    spacing (fasteners at ``(f + 1/2) a``, a = 0.65 m) are each encoded as ``(cos 2 pi p, sin 2 pi p)``,
    so a defect at the end of one slab and one at the start of the next are neighbours.

    Returns
    -------
    ndarray, shape (N, 4), float32
        ``cos, sin`` of the slab phase, then of the fastener phase, in ``[-1, 1]``.
    """
    from rail_sim.track import FastenerParameters, SlabParameters

    if not data.dataset:
        raise ValueError("defect_place_targets needs the data's dataset directories (DegreeData.dataset is empty)")
    starts = np.empty(len(data))
    for i, (_, spec) in enumerate(runs_of(data.dataset, data.run_id)):
        start = (spec.defect or {}).get("start_m")
        if start is None:
            raise ValueError(f"run {spec.run_id} has no defect.start_m (label {spec.label!r}): "
                             "place targets need defective runs")
        starts[i] = float(start)
    out = np.empty((len(data), 4), dtype=np.float32)
    for j, period in enumerate((SlabParameters().pitch_m, FastenerParameters().spacing_m)):
        angle = 2 * np.pi * np.mod(starts, period) / period
        out[:, 2 * j], out[:, 2 * j + 1] = np.cos(angle), np.sin(angle)
    return out


def concat_degree_data(parts: Sequence[DegreeData]) -> DegreeData:
    """One :class:`DegreeData` of the samples of ``parts``, in order.

    The parts must be of one defect, one span configuration, one sampling rate and one input
    shape, and share no run id (ValueError naming the field otherwise). ``dataset`` joins the
    parts' datasets with ``os.pathsep``; ``gains`` merges theirs."""
    if not parts:
        raise ValueError("concat_degree_data needs at least one DegreeData")
    first = parts[0]
    for p in parts[1:]:
        for name, a, b in (("defect", first.defect, p.defect), ("config", first.config, p.config),
                           ("fs_hz", first.fs_hz, p.fs_hz), ("input_shape", first.input_shape, p.input_shape)):
            if a != b:
                raise ValueError(f"concat_degree_data: {name} differs between {first.dataset!r} ({a!r}) "
                                 f"and {p.dataset!r} ({b!r})")
    ids = np.concatenate([p.run_id for p in parts])
    if len(set(ids.tolist())) != len(ids):
        raise ValueError("concat_degree_data: the parts share run ids (the same dataset twice?)")
    gains: dict[str, Any] = {}
    for p in parts:
        gains.update(p.gains)
    return replace(first, X=np.concatenate([p.X for p in parts]), y=np.concatenate([p.y for p in parts]),
                   degree=np.concatenate([p.degree for p in parts]),
                   vehicle=np.concatenate([p.vehicle for p in parts]), run_id=ids,
                   speed_kmh=np.concatenate([p.speed_kmh for p in parts]),
                   irregularity_seed=np.concatenate([p.irregularity_seed for p in parts]),
                   wavelength_m=np.concatenate([p.wavelength_m for p in parts]),
                   dataset=os.pathsep.join(p.dataset for p in parts), gains=gains)


def build_degree_data(dataset_dir: str | Path | Sequence[str | Path], defect: str,
                      config: DegreeSpanConfig | None = None,
                      vehicles: Iterable[str] | None = None, speeds_kmh: Iterable[float] | None = None,
                      workers: int = 1, progress: bool = True,
                      gains: dict[str, Any] | None = None) -> DegreeData:
    """Stage-2 inputs of every generated defective run of one defect type.

    Parameters
    ----------
    dataset_dir : path, or several
        A :mod:`rail_sim.dataset` directory (may be incomplete: generated runs are used), or
        several (see :func:`dataset_dirs`): each must hold matching runs, and the inputs are
        concatenated in the order given.
    defect : {"corrugation", "fastener_looseness", "ca_void"}
    config : DegreeSpanConfig, optional
    vehicles, speeds_kmh : optional filters
    workers : int
        Processes (the wavelength estimate of corrugation runs is the slow part).
    progress : bool
        tqdm bar.
    gains : dict of str to CorrugationGain, optional
        Corrugation gain per vehicle type; required for every vehicle with
        ``config.gain_normalise``.

    Raises
    ------
    ValueError
        Unknown defect type, no matching runs, runs without a generated healthy twin, or gain
        normalisation without a gain of a vehicle.
    """
    from rail_sim.dataset.store import Dataset

    dirs = dataset_dirs(dataset_dir)
    if len(dirs) > 1:
        veh_list = None if vehicles is None else list(vehicles)
        spd_list = None if speeds_kmh is None else list(speeds_kmh)
        return concat_degree_data([build_degree_data(d, defect, config, veh_list, spd_list, workers, progress, gains)
                                   for d in dirs])
    classes = degree_classes(defect)
    cfg = config or DegreeSpanConfig()
    label = LABEL_OF_DEFECT[defect]
    veh = None if vehicles is None else {str(v) for v in vehicles}
    spd = None if speeds_kmh is None else [float(s) for s in speeds_kmh]
    root = dirs[0]
    with Dataset(root) as ds:
        avail = set(ds.available)
        idx = []
        for i in sorted(avail):
            s = ds.specs[i]
            if s.label != label or (veh is not None and s.vehicle not in veh):
                continue
            if spd is not None and not any(math.isclose(s.speed_kmh, v, abs_tol=1e-6) for v in spd):
                continue
            t = ds.twin_of(i)
            if t is None or t not in avail:
                continue
            idx.append(i)
        specs = [ds.specs[i] for i in idx]
    if not idx:
        raise ValueError(f"dataset {root} has no generated {label} runs with healthy twins"
                         + (f" for vehicles {sorted(veh)}" if veh else "")
                         + (f" at speeds {spd} km/h" if spd is not None else ""))
    used_gains: dict[str, Any] = {}
    if cfg.gain_normalise:
        if defect != "corrugation":
            raise ValueError(f"gain_normalise applies to the corrugation model only; got defect {defect!r}")
        given = gains or {}
        run_vehicles = {s.vehicle for s in specs}
        missing = sorted(run_vehicles - set(given))
        if missing:
            raise ValueError(f"gain_normalise: no corrugation gain for vehicles {missing}; "
                             f"gains given for {sorted(given)}")
        used_gains = {v: given[v] for v in run_vehicles}
    build_cfg = cfg.with_margin()
    jobs = [(root, i, build_cfg, used_gains) for i in idx]
    results: dict[int, tuple] = {}
    bar = tqdm(total=len(jobs), desc=f"stage-2 inputs {defect}", disable=not progress) if tqdm else None
    if workers > 1:
        from concurrent.futures import ProcessPoolExecutor

        with ProcessPoolExecutor(workers) as pool:
            for i, x, lam, fs in pool.map(_job, jobs, chunksize=4):
                results[i] = (x, lam, fs)
                if bar is not None:
                    bar.update()
    else:
        for job in jobs:
            i, x, lam, fs = _job(job)
            results[i] = (x, lam, fs)
            if bar is not None:
                bar.update()
    if bar is not None:
        bar.close()
    fs_set = {results[i][2] for i in idx}
    if len(fs_set) != 1:
        raise ValueError(f"runs of {root} have different sampling rates {sorted(fs_set)}")
    degree = np.array([float(s.degree) for s in specs])
    return DegreeData(
        defect=defect,
        X=np.stack([results[i][0] for i in idx]).astype(np.float32),
        y=np.asarray(classes.label_of(degree), dtype=np.int64).reshape(-1),
        degree=degree,
        vehicle=np.array([s.vehicle for s in specs]),
        run_id=np.array([s.run_id for s in specs]),
        speed_kmh=np.array([float(s.speed_kmh) for s in specs]),
        irregularity_seed=np.array([int(s.irregularity_seed) for s in specs], dtype=np.uint64),
        wavelength_m=np.stack([results[i][1] for i in idx]),
        fs_hz=float(fs_set.pop()),
        config=cfg,
        dataset=root,
        gains=used_gains,
        margin=cfg.margin_samples,
    )


def held_out_split(data: DegreeData, test_speeds_kmh: Iterable[float]) -> tuple[np.ndarray, np.ndarray]:
    """Boolean (train, test) masks: test = runs at ``test_speeds_kmh``.

    Each (speed, repeat) of a sweep has its own irregularity seed, so holding out speeds also
    holds out their seeds; the function checks that no irregularity seed of the test runs
    appears in training (ValueError otherwise).
    """
    speeds = [float(s) for s in test_speeds_kmh]
    test = np.zeros(len(data), dtype=bool)
    for s in speeds:
        test |= np.isclose(data.speed_kmh, s, atol=1e-6)
    if not test.any() or test.all():
        raise ValueError(f"test_speeds_kmh {speeds} must select some but not all runs; "
                         f"speeds in the data: {sorted(set(data.speed_kmh.tolist()))}")
    shared = set(data.irregularity_seed[test].tolist()) & set(data.irregularity_seed[~test].tolist())
    if shared:
        raise ValueError(f"irregularity seeds {sorted(shared)[:3]}... occur in both the test and training runs")
    return ~test, test
