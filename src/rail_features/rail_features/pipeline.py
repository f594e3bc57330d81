"""Streaming feature extractor: AccelerationBlock records in, feature records out (no rclpy).

One :class:`FeatureExtractor` follows one vehicle's axle-box stream. Each block is
validated (:class:`BlockRejected` and its subclasses name what is wrong; a rejected block
leaves the state exactly as it was), cut into windows along the track on fixed mileage grids
(:class:`rail_features.windows.TrackWindower`, each wheelset mapped to track mileage through its
offset), and every completed window gives :class:`~rail_msgs_py.codecs.TrackFeatureVector`
records; every completed revolution record gives one
:class:`~rail_msgs_py.codecs.WheelRevolutions` per wheel.

Feature sets (``FeatureConfig.feature_sets``)
---------------------------------------------
``fea1``
    Seed 000 §4.1 on the vertical channel: ``FEA1 = [V, lambda, H1..H9]`` and the window's
    amplitude at the main frequency (:data:`rail_features.corrugation.FEA1_NAMES`), one per
    corrugation window.
``fea2``
    Seed 000 §4.2: ``FEA2 = [V, EIV, T1V..T12V, EIL, T1L..T12L]``
    (:data:`rail_features.support_indices.FEA2_NAMES`), one per support window, only where a
    normal-condition reference covers the window's track span (EIV/EIL need one).
``indices``
    What an engineer plots. Per corrugation window: :data:`CORRUGATION_INDEX_NAMES` (DCI of
    Eq. 14, wavelength, main frequency, RMS of the high-frequency reconstruction). Per support
    window: :data:`SUPPORT_INDEX_NAMES` (VDI, LDI, EIV, EIL; NaN without a reference; RMS and
    peak-to-peak of both directions, the peak-to-peak being seed 003's dipped-joint measure).
    The two kinds share ``feature_set='indices'`` and are told apart by their names and spans.
``wheel``
    Seed 004 §4: per wheel and revolution record, the revolution period from the cepstrum of
    the autocorrelation of both directions (cross-checked against ``2 pi R / V`` when
    ``wheel_radius_m`` is known), and per revolution RMS, crest factor, WFI and mileage.

Window lengths (metres of track, so results do not depend on speed)
-------------------------------------------------------------------
* Support windows (fea2, support indices): **5 m**, hop 5 m. Fastener spacing is 0.65 m and
  the defects of seed 000 span 0.65 m (one loose fastener) to 6.5 m (a CA void under a
  slab); a 5 m window holds the larger defects almost whole and still localises a single
  loose fastener to a few metres (issue 6's target: median error <= 2 m with the window
  centre). Shorter windows cost more per metre (per-window overheads) and make the Welch PSD
  noisier (600 samples at 300 km/h and 10 kHz).
* Corrugation windows (fea1, corrugation indices): **20 m**, hop 20 m. Corrugation covers
  tens of metres; 20 m holds 40 to 670 wavelengths of 30-500 mm, enough for a stable
  bispectrum average (18 segments of 128 samples at 300 km/h) and a main frequency to better
  than 1 % (the wavelength).

Speed trades (measured, see ``benchmarks/features_node_throughput.py``)
-----------------------------------------------------------------------
The defaults are chosen for throughput on one core: EEMD with a fixed ensemble of 4 trials at
noise 0.2 std (the automatic selection of :func:`rail_features.eemd.select_eemd_parameters`
costs 4-8x more per window: set ``eemd_trials=None`` and ``eemd_noise_std=None`` to use it),
bispectrum segments of 128 samples (78 Hz bins at 10 kHz; 256 is 1.3x slower), and a
time-frequency grid of 128 frequency bins x 32 time columns for T1..T12 (the library default
1024 x 256 is 6-8x slower). These change the feature values (not their meaning): a model
must be trained on features computed with the same :class:`FeatureConfig`.

Measured with the benchmark (4 wheelsets x 2 directions x 10 kHz, CPU time of one core on the
shared development machine): about 4x real time at 300 km/h and 4.6x at 200 km/h, 4.6-5.3x
faster than the full-resolution settings; the goal of 10x is **not** reached. The CPU goes to
the corrugation windows (about 40 %: EEMD, the IMF screening's zero-padded spectra, the
bispectrum) and the support windows (about 50 %: per call overheads of Welch, wavelet packet,
SPWVD of two 600-sample signals per window), so the cost grows with speed (windows per
second). Coarser settings (10 m / 40 m windows, 2 trials, a 64 x 16 grid) gain only 1.6x more.

Streaming rules
---------------
* The channel layout, sample rate and wheelset offsets of the first accepted block are the
  stream's; a later block that differs is rejected (:class:`ChannelMismatch`,
  :class:`InconsistentBlock`).
* A block holding NaN or inf is rejected (:class:`NonFiniteData`).
* ``sequence`` must be the previous accepted one plus one (or a rejected block's plus one: a
  sender that moves on after a bad block is followed; the lost samples show as a mileage jump,
  which restarts the windows in progress when above ``max_mileage_jump_m``, else as a window
  with ``contiguous=False``). Sequence 0 after a stream means its source restarted (a new
  simulator run, a bag played again): windows in progress are discarded and the stream,
  layout included, starts afresh. Any other older or repeated sequence is rejected with the
  state intact; a forward gap (:class:`SequenceGap`) is rejected too, and the
  windows in progress are discarded (they would span missing track) so that the block after
  the rejected one starts clean. :meth:`FeatureExtractor.reset` does the same on request (the
  node calls it after dropping blocks itself).
* A block whose mileage lies before the previous block's start is rejected
  (:class:`NonMonotonicMileage`).
* Windows are emitted when complete. :meth:`FeatureExtractor.flush` (end of stream) also emits
  the last, partial window of each wheelset and feature set when it covers at least
  ``flush_min_fraction`` (default 0.9) of the window length, with ``mileage_end_m`` set to the
  mileage actually covered; a shorter tail is dropped, because indices over a fraction of a
  window are not comparable with full-window ones. The partial revolution record is dropped.

Channels
--------
Names follow ``rail_msgs/AxleBoxAcceleration``: ``wheelset_<i>/vertical`` and
``wheelset_<i>/lateral``, one axle box per wheelset; ``wheelset_<i>/<left|right>/<direction>``
names an axle box per wheel. Track features use the wheelset's unsided channel, or the mean
of its two sides. Wheel records are per side when the names carry one; an unsided axle box is
reported with ``FeatureConfig.unsided_axle_box_side`` (the side where the sensor is mounted).
"""
from __future__ import annotations

import math
import re
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Any, Sequence

import numpy as np

from rail_features.corrugation import FEA1_NAMES, corrugation_indices
from rail_features.support_indices import FEA2_NAMES, SupportConfig, support_indices
from rail_features.wheel_flat import RevolutionRecorder
from rail_features.windows import TrackWindow, TrackWindower
from rail_msgs_py.codecs import AccelerationBlock, TrackFeatureVector, WheelRevolutions

if TYPE_CHECKING:  # pragma: no cover
    from rail_features.reference import TrackReference

__all__ = [
    'FEATURE_SETS', 'CORRUGATION_INDEX_NAMES', 'SUPPORT_INDEX_NAMES',
    'BlockRejected', 'ChannelMismatch', 'NonFiniteData', 'SequenceGap', 'NonMonotonicMileage',
    'InconsistentBlock', 'ChannelLayout', 'parse_channels', 'FeatureConfig', 'FeatureExtractor',
    'Output', 'extract_record',
]

FEATURE_SETS: tuple[str, ...] = ('fea1', 'fea2', 'indices', 'wheel')
CORRUGATION_INDEX_NAMES: tuple[str, ...] = ('DCI', 'wavelength_m', 'main_frequency_hz',
                                            'hf_rms_mps2')
SUPPORT_INDEX_NAMES: tuple[str, ...] = ('VDI', 'LDI', 'EIV_percent', 'EIL_percent',
                                        'rms_vertical_mps2', 'rms_lateral_mps2',
                                        'ptp_vertical_mps2', 'ptp_lateral_mps2')
SIDES = ('left', 'right')
_CHANNEL_RE = re.compile(r'^wheelset_(\d+)/(?:(left|right)/)?(vertical|lateral)$')

Output = TrackFeatureVector | WheelRevolutions


# --------------------------------------------------------------------------------------------
# rejection types

class BlockRejected(ValueError):
    """A block that cannot be used; the extractor's state is unchanged (see the subclass).

    Attributes
    ----------
    reason : str
        Short machine-readable cause (``'channels'``, ``'non_finite'``, ``'sequence_gap'``,
        ``'mileage'``, ``'inconsistent'``).
    """

    reason = 'rejected'

    def __init__(self, message: str) -> None:
        super().__init__(message)
        self.message = message


class ChannelMismatch(BlockRejected):
    """Channel names or count differ from the first block, or a name is not understood."""

    reason = 'channels'


class NonFiniteData(BlockRejected):
    """The block holds NaN or inf samples."""

    reason = 'non_finite'


class SequenceGap(BlockRejected):
    """``sequence`` is not the previous one plus one (windows in progress are discarded)."""

    reason = 'sequence_gap'


class NonMonotonicMileage(BlockRejected):
    """The block starts before the previous block's start (mileage must grow)."""

    reason = 'mileage'


class InconsistentBlock(BlockRejected):
    """Sample rate, wheelset offsets, speed or shape inconsistent with the stream."""

    reason = 'inconsistent'


# --------------------------------------------------------------------------------------------
# channels

@dataclass(frozen=True)
class ChannelLayout:
    """Where each wheelset's and wheel's signals are in a block.

    Attributes
    ----------
    channels : tuple of str
        The block's channel names.
    wheelsets : tuple of int
        Wheelset numbers (1-based, as in the names), ascending.
    vertical, lateral : tuple of tuple of int
        Per wheelset, the rows averaged into its track-feature signal (one unsided row, or the
        left and right rows); ``lateral`` entries may be empty (no lateral channel).
    wheels : tuple of (int, str, int, int)
        ``(wheelset position, side, vertical row, lateral row or -1)`` per wheel record.
    """

    channels: tuple[str, ...]
    wheelsets: tuple[int, ...]
    vertical: tuple[tuple[int, ...], ...]
    lateral: tuple[tuple[int, ...], ...]
    wheels: tuple[tuple[int, str, int, int], ...]


def parse_channels(channels: Sequence[str], unsided_side: str = '') -> ChannelLayout:
    """Read channel names into a :class:`ChannelLayout`.

    Raises
    ------
    ChannelMismatch
        A name that is not ``wheelset_<i>/[left|right/]vertical|lateral``, a duplicate, a
        wheelset without a vertical channel, or a wheelset mixing sided and unsided names.
    """
    if unsided_side not in SIDES + ('',):
        raise ValueError(f"unsided_side: must be '', 'left' or 'right', got {unsided_side!r}")
    rows: dict[int, dict[tuple[str, str], int]] = {}
    for i, name in enumerate(channels):
        m = _CHANNEL_RE.match(name)
        if m is None:
            raise ChannelMismatch(
                f"channel {i} '{name}': expected 'wheelset_<i>/vertical', "
                f"'wheelset_<i>/lateral' or 'wheelset_<i>/<left|right>/<vertical|lateral>'")
        ws, side, direction = int(m.group(1)), m.group(2) or '', m.group(3)
        key = (side, direction)
        if key in rows.setdefault(ws, {}):
            raise ChannelMismatch(f"channel '{name}' appears twice")
        rows[ws][key] = i
    if not rows:
        raise ChannelMismatch('block has no channels')
    wheelsets = tuple(sorted(rows))
    vertical, lateral, wheels = [], [], []
    for pos, ws in enumerate(wheelsets):
        r = rows[ws]
        sides = {s for s, _ in r}
        if '' in sides and len(sides) > 1:
            raise ChannelMismatch(f'wheelset_{ws}: mixes sided and unsided channel names')
        used_sides = [''] if '' in sides else [s for s in SIDES if s in sides]
        v = tuple(r[(s, 'vertical')] for s in used_sides if (s, 'vertical') in r)
        if len(v) != len(used_sides):
            raise ChannelMismatch(f'wheelset_{ws}: every axle box needs a vertical channel')
        lat = tuple(r[(s, 'lateral')] for s in used_sides if (s, 'lateral') in r)
        vertical.append(v)
        lateral.append(lat if len(lat) == len(used_sides) else ())
        for s in used_sides:
            wheels.append((pos, s or unsided_side, r[(s, 'vertical')], r.get((s, 'lateral'), -1)))
    return ChannelLayout(tuple(channels), wheelsets, tuple(vertical), tuple(lateral),
                         tuple(wheels))


# --------------------------------------------------------------------------------------------
# configuration

@dataclass(frozen=True)
class FeatureConfig:
    """Settings of a :class:`FeatureExtractor` (lengths in m of track, see the module doc).

    Attributes
    ----------
    window_length_m, hop_m : float
        Support windows (fea2 and support indices); ``hop_m`` None = no overlap.
    corrugation_window_length_m, corrugation_hop_m : float
        Corrugation windows (fea1 and corrugation indices).
    grid_origin_m : float
        Mileage of window 0's start on both grids.
    feature_sets : tuple of str
        Subset of :data:`FEATURE_SETS`.
    eemd_trials, eemd_noise_std : int, float or None
        EEMD ensemble (None and None: automatic selection, slow).
    eemd_max_imfs, bispectrum_nfft : int
    wavelength_range_m : (float, float)
        Corrugation wavelengths searched, m.
    seed : int
        Base seed; each window's EEMD seed is derived from it, the wheelset and the window's
        grid index, so results do not depend on how the stream is cut into blocks.
    support : SupportConfig
        T1..T12 settings (shared with the reference).
    revolution_record_m : float
        Length of a revolution record (one WheelRevolutions per wheel), m of track.
    wheel_radius_m : float or None
        Rolling radius for the nominal period check, m (None: unknown).
    unsided_axle_box_side : {'', 'left', 'right'}
        Side reported for a wheelset whose channel names carry no side ('' = unknown: a
        wheelset-centre signal cannot tell which wheel is flat).
    min_speed_mps : float
        Below this speed windows are discarded and revolution records restart.
    max_mileage_jump_m : float
        Mileage mismatch between blocks above which windowing restarts (windows.py).
    flush_min_fraction : float
        Smallest covered fraction of a window that :meth:`FeatureExtractor.flush` emits.
    """

    window_length_m: float = 5.0
    hop_m: float | None = None
    corrugation_window_length_m: float = 20.0
    corrugation_hop_m: float | None = None
    grid_origin_m: float = 0.0
    feature_sets: tuple[str, ...] = FEATURE_SETS
    eemd_trials: int | None = 4
    eemd_noise_std: float | None = 0.2
    eemd_max_imfs: int = 6
    bispectrum_nfft: int = 128
    wavelength_range_m: tuple[float, float] = (0.03, 0.5)
    seed: int = 0
    support: SupportConfig = field(default_factory=lambda: SupportConfig(n_fbins=128, n_times=32))
    revolution_record_m: float = 100.0
    wheel_radius_m: float | None = None
    unsided_axle_box_side: str = ''
    min_speed_mps: float = 1.0
    max_mileage_jump_m: float = 1.0
    flush_min_fraction: float = 0.9

    def __post_init__(self) -> None:
        sets = tuple(self.feature_sets)
        bad = [s for s in sets if s not in FEATURE_SETS]
        if bad:
            raise ValueError(f'feature_sets: {bad} not in {list(FEATURE_SETS)}')
        object.__setattr__(self, 'feature_sets', sets)
        for name in ('window_length_m', 'corrugation_window_length_m', 'revolution_record_m',
                     'max_mileage_jump_m'):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f'{name}: must be a finite number > 0 m, got {v!r}')
        for name in ('hop_m', 'corrugation_hop_m', 'wheel_radius_m', 'eemd_noise_std'):
            v = getattr(self, name)
            if v is not None and not (math.isfinite(v) and v > 0):
                raise ValueError(f'{name}: must be None or a finite number > 0, got {v!r}')
        if self.eemd_trials is not None and (int(self.eemd_trials) != self.eemd_trials
                                             or self.eemd_trials < 1):
            raise ValueError(f'eemd_trials: must be None or an int >= 1, got {self.eemd_trials!r}')
        if self.unsided_axle_box_side not in SIDES + ('',):
            raise ValueError(f"unsided_axle_box_side: must be '', 'left' or 'right', "
                             f'got {self.unsided_axle_box_side!r}')
        if not 0.0 < self.flush_min_fraction <= 1.0:
            raise ValueError(
                f'flush_min_fraction: must be in (0, 1], got {self.flush_min_fraction!r}')
        if not (math.isfinite(self.min_speed_mps) and self.min_speed_mps > 0):
            raise ValueError(f'min_speed_mps: must be > 0 m/s, got {self.min_speed_mps!r}')
        if not isinstance(self.support, SupportConfig):
            raise TypeError('support: must be a rail_features.support_indices.SupportConfig')

    def wants(self, feature_set: str) -> bool:
        """True when ``feature_set`` is enabled."""
        return feature_set in self.feature_sets


def _window_seed(base: int, wheelset: int, index: int) -> int:
    state = np.random.SeedSequence([int(base) & 0xFFFFFFFF, int(wheelset),
                                    int(index) & 0xFFFFFFFFFFFF]).generate_state(1)
    return int(state[0])


# --------------------------------------------------------------------------------------------
# per-window features (shared by the streaming and the batch path)

@dataclass(frozen=True)
class _StreamInfo:
    fs_hz: float
    wheelsets: tuple[int, ...]
    has_lateral: tuple[bool, ...]
    origin_ns: int
    frame_id: str
    vehicle_id: str
    vehicle_type: str


def _vector(info: _StreamInfo, win: TrackWindow, feature_set: str, names: Sequence[str],
            values: np.ndarray, end_m: float | None = None) -> TrackFeatureVector:
    return TrackFeatureVector(
        names=tuple(names), values=np.asarray(values, dtype=np.float64),
        wheelset=info.wheelsets[win.wheelset], mileage_start_m=win.mileage_start_m,
        mileage_end_m=win.mileage_end_m if end_m is None else end_m,
        speed_mps=win.speed_mps, feature_set=feature_set,
        stamp_ns=info.origin_ns + int(round(float(win.time_s[0]) * 1e9)),
        frame_id=info.frame_id, vehicle_id=info.vehicle_id, vehicle_type=info.vehicle_type)


def corrugation_window_features(config: FeatureConfig, info: _StreamInfo, win: TrackWindow,
                                end_m: float | None = None) -> list[TrackFeatureVector]:
    """fea1 and the corrugation indices of one corrugation window (raises ValueError)."""
    ind = corrugation_indices(
        win.data[0], info.fs_hz, win.speed_mps, config.wavelength_range_m,
        trials=config.eemd_trials, noise_std=config.eemd_noise_std,
        seed=_window_seed(config.seed, info.wheelsets[win.wheelset], win.index),
        max_imfs=config.eemd_max_imfs, nfft=config.bispectrum_nfft)
    out = []
    if config.wants('fea1'):
        out.append(_vector(info, win, 'fea1', FEA1_NAMES,
                           np.concatenate([[ind.speed_mps, ind.wavelength_m], ind.h,
                                           [ind.amplitude_mps2]]), end_m))
    if config.wants('indices'):
        hf = ind.high_frequency_signal
        out.append(_vector(info, win, 'indices', CORRUGATION_INDEX_NAMES,
                           [ind.dci, ind.wavelength_m, ind.main_frequency_hz,
                            float(np.sqrt(np.mean(hf * hf)))], end_m))
    return out


def support_window_features(config: FeatureConfig, info: _StreamInfo, win: TrackWindow,
                            reference: 'TrackReference | None',
                            end_m: float | None = None) -> list[TrackFeatureVector]:
    """fea2 (with a reference) and the support indices of one support window."""
    v = win.data[0]
    lat = win.data[1] if info.has_lateral[win.wheelset] else None
    end = win.mileage_end_m if end_m is None else end_m
    res = None
    if lat is not None and reference is not None and reference.covers(
            win.wheelset, win.mileage_start_m, end):
        if reference.fs_hz != info.fs_hz:
            raise ValueError(f'reference sampled at {reference.fs_hz:g} Hz, stream at '
                             f'{info.fs_hz:g} Hz; they must match')
        ref_v, ref_l = reference.direction_features(win.wheelset, win.mileage_start_m, end,
                                                    config.support)
        res = support_indices(v, lat, info.fs_hz, win.speed_mps, ref_v, ref_l, config.support)
    out = []
    if res is not None and config.wants('fea2'):
        out.append(_vector(info, win, 'fea2', FEA2_NAMES, res.values, end_m))
    if config.wants('indices'):
        nan = math.nan
        lat_rms = float(np.sqrt(np.mean(lat * lat))) if lat is not None else nan
        lat_ptp = float(np.ptp(lat)) if lat is not None else nan
        values = [res.vdi, res.ldi, res.eiv_percent, res.eil_percent] if res else [nan] * 4
        values += [float(np.sqrt(np.mean(v * v))), lat_rms, float(np.ptp(v)), lat_ptp]
        out.append(_vector(info, win, 'indices', SUPPORT_INDEX_NAMES, values, end_m))
    return out


def _wheel_record(config: FeatureConfig, info: _StreamInfo, wheel: tuple[int, str, int, int],
                  estimate: Any, feats: Any) -> WheelRevolutions:
    pos, side = wheel[0], wheel[1]
    if estimate.within_nominal_tolerance is not None:
        consistent = bool(estimate.within_nominal_tolerance)
    else:  # no nominal: the directions must agree on a cepstral period
        consistent = bool(estimate.reliable and estimate.channels_agree)
    t0 = float(feats.time_start_s[0]) if feats.n_revolutions else 0.0
    return WheelRevolutions(
        wheelset=info.wheelsets[pos], side=side, revolution_period_s=estimate.period_s,
        mileage_m=feats.mileage_start_m, rms=feats.rms, crest_factor=feats.crest_factor,
        wfi=feats.wfi, period_consistent=consistent,
        stamp_ns=info.origin_ns + int(round(t0 * 1e9)), frame_id=info.frame_id,
        vehicle_id=info.vehicle_id, vehicle_type=info.vehicle_type)


# --------------------------------------------------------------------------------------------
# the streaming extractor

class FeatureExtractor:
    """Streaming feature extractor for one vehicle's AccelerationBlock stream.

    Parameters
    ----------
    config : FeatureConfig, optional
    reference : rail_features.reference.TrackReference, optional
        Normal-condition reference by mileage; without it fea2 is not produced and VDI/LDI
        are NaN.
    **overrides
        Fields of :class:`FeatureConfig` (e.g. ``window_length_m=4.0``).

    Attributes
    ----------
    blocks_accepted, blocks_rejected, windows_failed, stream_restarts : int
        Counters (a failed window: a feature function raised, e.g. no IMF in the band; a
        stream restart: a block with sequence 0 after others).
    last_window_error : str
        Message of the last failed window.
    """

    def __init__(self, config: FeatureConfig | None = None,
                 reference: 'TrackReference | None' = None, **overrides: Any) -> None:
        cfg = FeatureConfig() if config is None else config
        self.config = replace(cfg, **overrides) if overrides else cfg
        self.reference = reference
        self.blocks_accepted = 0
        self.blocks_rejected = 0
        self.windows_failed = 0
        self.stream_restarts = 0
        self.last_window_error = ''
        self._layout: ChannelLayout | None = None
        self._info: _StreamInfo | None = None
        self._offsets: np.ndarray | None = None
        self._last_sequence: int | None = None
        self._rejected_sequence: int | None = None
        self._next_time_s = 0.0
        self._last_mileage: float | None = None
        self._corr: TrackWindower | None = None
        self._supp: TrackWindower | None = None
        self._wheels: list[RevolutionRecorder | None] = []
        self._tail: list[_Tail] = []

    # -- state -----------------------------------------------------------------------------
    @property
    def layout(self) -> ChannelLayout | None:
        """Channel layout of the stream (None before the first accepted block)."""
        return self._layout

    def reset(self) -> None:
        """Discard windows and revolution records in progress; the next block starts clean.

        The stream's layout (channels, rate, offsets) is kept; the sequence check restarts.
        """
        self._last_sequence = None
        self._rejected_sequence = None
        self._last_mileage = None
        for tw in (self._corr, self._supp):
            if tw is not None:
                tw.reset()
        for i, rec in enumerate(self._wheels):
            if rec is not None:
                self._wheels[i] = None
        for tail in self._tail:
            tail.clear()

    def _restart_stream(self) -> None:
        """Forget the stream (layout included): its source restarted at sequence 0."""
        self.stream_restarts += 1
        self.reset()
        self._layout = self._info = self._offsets = None
        self._corr = self._supp = None
        self._wheels, self._tail = [], []

    # -- validation ----------------------------------------------------------------------
    def validate(self, block: AccelerationBlock) -> None:
        """Raise the :class:`BlockRejected` subclass describing what is wrong with ``block``.

        Does not change any state except the one for a forward sequence gap (windows in
        progress discarded, see the module docstring).
        """
        if not isinstance(block, AccelerationBlock):
            raise InconsistentBlock(f'expected an AccelerationBlock, got {type(block).__name__}')
        if block.samples < 1:
            raise InconsistentBlock('block has no samples')
        if self._layout is None:
            layout = parse_channels(block.channels, self.config.unsided_axle_box_side)
            n_off = block.wheelset_offsets_m.size
            if layout.wheelsets[-1] > n_off:
                raise InconsistentBlock(
                    f'wheelset_offsets_m has {n_off} entries; channel wheelset_'
                    f'{layout.wheelsets[-1]} needs at least {layout.wheelsets[-1]}')
        else:
            if block.channels != self._layout.channels:
                raise ChannelMismatch(
                    f'block has {len(block.channels)} channels {list(block.channels)}; the '
                    f'stream has {len(self._layout.channels)} {list(self._layout.channels)}')
            assert self._info is not None and self._offsets is not None
            if block.sample_rate_hz != self._info.fs_hz:
                raise InconsistentBlock(f'sample_rate_hz {block.sample_rate_hz:g} Hz differs '
                                        f'from the stream\'s {self._info.fs_hz:g} Hz')
            if (block.wheelset_offsets_m.shape != self._offsets.shape
                    or not np.allclose(block.wheelset_offsets_m, self._offsets, atol=1e-6)):
                raise InconsistentBlock(
                    f'wheelset_offsets_m {block.wheelset_offsets_m.tolist()} differ from the '
                    f"stream's {self._offsets.tolist()}")
        if not np.all(np.isfinite(block.data)):
            bad = int(np.count_nonzero(~np.isfinite(block.data)))
            raise NonFiniteData(f'block {block.sequence} holds {bad} NaN/inf samples '
                                f'of {block.data.size}')
        if not (math.isfinite(block.speed_mps) and block.speed_mps >= 0):
            raise InconsistentBlock(f'speed_mps must be finite and >= 0, got {block.speed_mps!r}')
        if not math.isfinite(block.mileage_m):
            raise InconsistentBlock(f'mileage_m must be finite, got {block.mileage_m!r}')
        if not np.all(np.isfinite(block.wheelset_offsets_m)):
            raise InconsistentBlock('wheelset_offsets_m must be finite')
        if self._last_sequence is not None:
            if block.sequence <= self._last_sequence:
                raise SequenceGap(f'sequence {block.sequence} repeats or goes back '
                                  f'(last accepted {self._last_sequence}); block skipped')
            if block.mileage_m < self._last_mileage:
                raise NonMonotonicMileage(
                    f'block {block.sequence} starts at {block.mileage_m:.3f} m, before the '
                    f'previous block\'s start {self._last_mileage:.3f} m (mileage must grow)')
            expected = {self._last_sequence + 1}
            if self._rejected_sequence is not None:
                expected.add(self._rejected_sequence + 1)
            if block.sequence not in expected:
                missing = block.sequence - self._last_sequence - 1
                self.reset()
                self._last_sequence = block.sequence  # the next block continues from here
                self._last_mileage = block.mileage_m
                raise SequenceGap(f'{missing} block(s) missing before sequence {block.sequence}'
                                  f' (last accepted {block.sequence - missing - 1}); windows in '
                                  f'progress discarded, block skipped')

    # -- streaming -----------------------------------------------------------------------
    def push(self, block: AccelerationBlock) -> list[Output]:
        """Add one block; return the feature records it completed.

        Raises
        ------
        BlockRejected
            (a subclass) when the block is inconsistent; nothing of it is used.
        """
        if (isinstance(block, AccelerationBlock) and block.sequence == 0
                and self._last_sequence is not None):
            self._restart_stream()
        try:
            self.validate(block)
        except SequenceGap:
            self.blocks_rejected += 1
            raise
        except BlockRejected:
            self.blocks_rejected += 1
            # the sender moved on: its next block continues this one's sequence (the hole in
            # the data shows as a mileage/time jump to the windowers)
            if self._last_sequence is not None and block.sequence > self._last_sequence:
                self._rejected_sequence = max(self._rejected_sequence or -1, block.sequence)
            raise
        self._rejected_sequence = None
        if self._layout is None:
            self._start(block)
        assert self._info is not None and self._layout is not None
        self._last_sequence = block.sequence
        self._last_mileage = block.mileage_m
        self.blocks_accepted += 1
        x = self._track_signals(block)
        if block.stamp_ns == 0 and self._info.origin_ns == 0 and self.blocks_accepted > 1:
            t0 = self._next_time_s  # unstamped blocks: time continues sample by sample
        else:
            t0 = (block.stamp_ns - self._info.origin_ns) * 1e-9
        self._next_time_s = t0 + block.samples / self._info.fs_hz
        out: list[Output] = []
        for kind, tw in enumerate((self._corr, self._supp)):
            if tw is None:
                continue
            restarts = tw.restarts
            wins = tw.push(x, block.mileage_m, block.speed_mps, t0)
            if tw.restarts != restarts:  # a mileage jump: the tail before it is not this track
                self._tail[kind].clear()
            for win in wins:
                self._tail_done(kind, win)
                if kind == 0:
                    out.extend(self._guard(corrugation_window_features, self.config,
                                           self._info, win))
                else:
                    out.extend(self._guard(support_window_features, self.config, self._info,
                                           win, self.reference))
        for tail in self._tail:
            tail.append(x, block.mileage_m, block.speed_mps, t0, self._info.fs_hz)
        if self.config.wants('wheel'):
            out.extend(self._push_wheels(block, t0))
        return out

    def flush(self) -> list[Output]:
        """Emit the last partial windows covering >= ``flush_min_fraction`` (end of stream)."""
        if self._info is None:
            return []
        out: list[Output] = []
        jobs = ((0, self.config.corrugation_window_length_m, self.config.corrugation_hop_m,
                 corrugation_window_features, ()),
                (1, self.config.window_length_m, self.config.hop_m, support_window_features,
                 (self.reference,)))
        for kind, length, hop, func, extra in jobs:
            if kind >= len(self._tail) or not self._tail[kind].active:
                continue
            for win in self._tail[kind].partial_windows(length, hop or length,
                                                        self.config.grid_origin_m,
                                                        self.config.flush_min_fraction):
                out.extend(self._guard(func, self.config, self._info, win, *extra,
                                       end_m=float(win.mileage_m[-1])))
        self.reset()
        return out

    # -- internals -----------------------------------------------------------------------
    def _start(self, block: AccelerationBlock) -> None:
        cfg = self.config
        layout = parse_channels(block.channels, cfg.unsided_axle_box_side)
        self._layout = layout
        self._info = _StreamInfo(
            fs_hz=float(block.sample_rate_hz), wheelsets=layout.wheelsets,
            has_lateral=tuple(bool(g) for g in layout.lateral), origin_ns=int(block.stamp_ns),
            frame_id=block.frame_id, vehicle_id=block.vehicle_id,
            vehicle_type=block.vehicle_type)
        self._offsets = block.wheelset_offsets_m.copy()
        offsets = [float(self._offsets[ws - 1]) for ws in layout.wheelsets]
        kw = dict(grid_origin_m=cfg.grid_origin_m, max_mileage_jump_m=cfg.max_mileage_jump_m,
                  min_speed_mps=cfg.min_speed_mps)
        fs = self._info.fs_hz
        if cfg.wants('fea1') or cfg.wants('indices'):
            self._corr = TrackWindower(fs, offsets, 2, cfg.corrugation_window_length_m,
                                       cfg.corrugation_hop_m, **kw)
        if cfg.wants('fea2') or cfg.wants('indices'):
            self._supp = TrackWindower(fs, offsets, 2, cfg.window_length_m, cfg.hop_m, **kw)
        self._tail = [_Tail(offsets, active=self._corr is not None),
                      _Tail(offsets, active=self._supp is not None)]
        self._wheels = [None] * len(layout.wheels)

    def _track_signals(self, block: AccelerationBlock) -> np.ndarray:
        lay = self._layout
        assert lay is not None
        n = block.samples
        x = np.zeros((2 * len(lay.wheelsets), n))
        for pos, (v, lat) in enumerate(zip(lay.vertical, lay.lateral)):
            x[2 * pos] = block.data[v[0]] if len(v) == 1 else block.data[list(v)].mean(axis=0)
            if lat:
                x[2 * pos + 1] = (block.data[lat[0]] if len(lat) == 1
                                  else block.data[list(lat)].mean(axis=0))
        return x

    def _tail_done(self, kind: int, win: TrackWindow) -> None:
        self._tail[kind].emitted(win.wheelset, win.index)

    def _guard(self, func, *args, **kwargs) -> list[TrackFeatureVector]:
        try:
            return func(*args, **kwargs)
        except (ValueError, FloatingPointError, np.linalg.LinAlgError) as exc:
            self.windows_failed += 1
            self.last_window_error = f'{func.__name__}: {exc}'
            return []

    def _push_wheels(self, block: AccelerationBlock, t0: float) -> list[WheelRevolutions]:
        lay, info, cfg = self._layout, self._info, self.config
        assert lay is not None and info is not None and self._offsets is not None
        out: list[WheelRevolutions] = []
        if block.speed_mps < cfg.min_speed_mps:
            self._wheels = [None] * len(lay.wheels)  # a record must be at running speed
            return out
        n = block.samples
        for i, wheel in enumerate(lay.wheels):
            pos, _side, vrow, lrow = wheel
            rec = self._wheels[i]
            if rec is None:
                record_s = cfg.revolution_record_m / block.speed_mps
                rec = RevolutionRecorder(info.fs_hz, record_s, cfg.wheel_radius_m,
                                         channel_names=['vertical', 'lateral'][:1 + (lrow >= 0)])
                self._wheels[i] = rec
            rows = [vrow] if lrow < 0 else [vrow, lrow]
            mil = (block.mileage_m - float(self._offsets[lay.wheelsets[pos] - 1])
                   + block.speed_mps * np.arange(n) / info.fs_hz)
            try:
                results = rec.push(block.data[rows].astype(np.float64), mil, block.speed_mps, t0)
            except (ValueError, FloatingPointError) as exc:
                self.windows_failed += 1
                self.last_window_error = f'wheel revolutions: {exc}'
                self._wheels[i] = None
                continue
            out.extend(_wheel_record(cfg, info, wheel, est, feats) for est, feats in results)
        return out


class _Tail:
    """The most recent samples per wheelset, to cut the last partial window at flush."""

    def __init__(self, offsets: Sequence[float], active: bool) -> None:
        self.offsets = np.asarray(offsets, dtype=np.float64)
        self.active = active
        self.clear()

    def clear(self) -> None:
        self._parts: list[list[tuple[np.ndarray, np.ndarray, np.ndarray, float]]] = [
            [] for _ in self.offsets]
        self._next_k: list[int | None] = [None] * self.offsets.size

    def emitted(self, wheelset: int, k: int) -> None:
        self._next_k[wheelset] = k + 1

    def append(self, x: np.ndarray, mileage_m: float, speed_mps: float, t0: float,
               fs_hz: float) -> None:
        if not self.active:
            return
        n = x.shape[1]
        ref = mileage_m + speed_mps * np.arange(n) / fs_hz
        t = t0 + np.arange(n) / fs_hz
        for w, off in enumerate(self.offsets):
            parts = self._parts[w]
            parts.append((x[2 * w:2 * w + 2], ref - off, t, speed_mps))
            # keep about two blocks beyond the longest window that can be pending
            while len(parts) > 2 and parts[1][1][0] < parts[-1][1][-1] - self._keep_m:
                parts.pop(0)

    _keep_m = 200.0  # m of track kept (>= window length + hop of any grid)

    def partial_windows(self, length: float, hop: float, origin: float,
                        min_fraction: float) -> list[TrackWindow]:
        out = []
        for w, parts in enumerate(self._parts):
            if not parts:
                continue
            x = np.concatenate([p[0] for p in parts], axis=1)
            mil = np.concatenate([p[1] for p in parts])
            t = np.concatenate([p[2] for p in parts])
            v = np.concatenate([np.full(p[1].size, p[3]) for p in parts])
            k = self._next_k[w]
            if k is None:
                k = int(math.ceil((mil[0] - origin) / hop - 1e-9))
            start = origin + k * hop
            if start < mil[0] - 1e-9:
                continue  # the tail does not reach back to the window start
            sel = mil >= start
            if not sel.any() or (mil[-1] - start) < min_fraction * length:
                continue
            out.append(TrackWindow(wheelset=w, index=k, mileage_start_m=start,
                                   mileage_end_m=start + length, data=x[:, sel],
                                   mileage_m=mil[sel], time_s=t[sel],
                                   speed_mps=float(v[sel].mean()), contiguous=True))
        return out


# --------------------------------------------------------------------------------------------
# batch path

def extract_record(record: AccelerationBlock, config: FeatureConfig | None = None,
                   reference: 'TrackReference | None' = None) -> list[Output]:
    """Features of a whole record at once (batch form of :class:`FeatureExtractor`).

    Windows are cut with :func:`rail_features.windows.track_windows` (an implementation
    independent of the streaming windower) and revolution records are consecutive slices of
    the record; the result equals streaming the record block by block, up to the order of the
    records (sort by ``(feature_set, wheelset, mileage_start_m)`` to compare).
    """
    from rail_features.wheel_flat import wheel_flat_features
    from rail_features.windows import track_windows

    cfg = FeatureConfig() if config is None else config
    ex = FeatureExtractor(cfg, reference)
    ex.validate(record)
    ex._start(record)
    info, lay = ex._info, ex._layout
    assert info is not None and lay is not None and ex._offsets is not None
    x = ex._track_signals(record)
    offsets = [float(ex._offsets[ws - 1]) for ws in lay.wheelsets]
    out: list[Output] = []
    kw = dict(speed_mps=record.speed_mps, grid_origin_m=cfg.grid_origin_m,
              min_speed_mps=cfg.min_speed_mps)
    if ex._corr is not None:
        for win in track_windows(x, info.fs_hz, record.mileage_m, offsets, 2,
                                 cfg.corrugation_window_length_m, cfg.corrugation_hop_m, **kw):
            out.extend(ex._guard(corrugation_window_features, cfg, info, win))
    if ex._supp is not None:
        for win in track_windows(x, info.fs_hz, record.mileage_m, offsets, 2,
                                 cfg.window_length_m, cfg.hop_m, **kw):
            out.extend(ex._guard(support_window_features, cfg, info, win, reference))
    if cfg.wants('wheel') and record.speed_mps >= cfg.min_speed_mps:
        n = record.samples
        r = int(round(cfg.revolution_record_m / record.speed_mps * info.fs_hz))
        for wheel in lay.wheels:
            pos, _side, vrow, lrow = wheel
            rows = [vrow] if lrow < 0 else [vrow, lrow]
            mil = (record.mileage_m - float(ex._offsets[lay.wheelsets[pos] - 1])
                   + record.speed_mps * np.arange(n) / info.fs_hz)
            for i0 in range(0, n - r + 1, r):
                sl = slice(i0, i0 + r)
                est, feats = wheel_flat_features(
                    record.data[rows, sl].astype(np.float64), info.fs_hz, record.speed_mps,
                    cfg.wheel_radius_m, mileage_m=mil[sl], time_offset_s=i0 / info.fs_hz,
                    channel_names=['vertical', 'lateral'][:len(rows)])
                out.append(_wheel_record(cfg, info, wheel, est, feats))
    return out
