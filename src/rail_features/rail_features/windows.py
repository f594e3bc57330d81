"""Windows along the track: fixed lengths in metres, per wheelset, on a mileage grid.

A track defect sits at a mileage, not at a time. Cutting windows in metres of track
makes every index computed on them independent of the running speed, and cutting
them on one fixed grid makes window ``k`` of every wheelset cover the same piece of
track, so the wheelsets of a vehicle (and later passes of other vehicles) can be
compared window by window.

Geometry
--------
The stream carries the mileage ``m_ref`` of a vehicle reference point (e.g. the
front of the car) at each block's first sample, and the speed. Wheelset ``w`` sits
``offset_w`` metres behind the reference point, so at every sample

    m_w = m_ref - offset_w.

Window ``k`` spans ``[origin + k hop, origin + k hop + length)`` in track mileage;
a wheelset's window holds the samples whose ``m_w`` falls in it. It is emitted when
a sample at or beyond its end has arrived, so only complete windows are produced
(the first one starts at or after the wheelset's first sample; the last, unfinished
one is never emitted). Mileage is assumed to increase in the direction of travel.

Streaming rules (:class:`TrackWindower`)
----------------------------------------
* Within a block, ``m_ref = mileage_m + speed_mps * i / fs`` (or a per-sample array).
* Across blocks the block's own mileage is trusted. If it differs from the previous
  block's extrapolation by more than ``max_mileage_jump_m`` (odometer reset, lost
  messages), the windows in progress are discarded and windowing restarts on the
  grid (counted in :attr:`TrackWindower.discarded_windows`). A smaller step backwards
  is absorbed by holding the mileage until the vehicle has passed it again, so the
  buffer stays ordered.
* A standing or crawling vehicle piles samples onto a few millimetres of track. A
  window holding more than ``window_length_m * fs / min_speed_mps`` samples is
  discarded (counted), which also bounds the memory while the vehicle stands.
* A window whose samples are not consecutive in time (``time_s`` of a block not
  continuing the previous one) has ``contiguous=False``. Without ``time_s`` lost
  samples show only as a mileage jump.

The batch function :func:`track_windows` cuts a whole record with an independent
implementation and gives the same windows as streaming the record in blocks of any
size (tested with per-sample mileages taken from one array; with a scalar mileage per
block, a sample lying within ~1e-12 m of a window edge may fall on either side).

Normal-condition reference (:class:`MileageReference`)
-------------------------------------------------------
A reference run (recorded on the same line, or a simulated healthy twin) indexed by
track mileage per wheelset; :meth:`MileageReference.for_window` returns the
reference samples of the same track span, resampled to the window's sample count
when the two speeds differ. Resampling maps the reference onto the window's
*mileage* grid (same wavelengths, different sample count); it does not rescale the
amplitude, which depends on speed too, so compare at similar speeds or use
speed-normalised indices.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Iterable, Literal, Sequence

import numpy as np
from scipy import signal

from rail_features.validation import check_positive, check_rate, check_signal

__all__ = [
    "TrackWindow",
    "wheelset_mileage",
    "TrackWindower",
    "track_windows",
    "MileageReference",
]

_GRID_EPS = 1e-9  # relative tolerance (in hops) when locating the first grid window


@dataclass(frozen=True)
class TrackWindow:
    """One wheelset's samples over one grid window of track.

    Attributes
    ----------
    wheelset : int
        Wheelset index (order of ``wheelset_offsets_m``).
    index : int
        Grid index ``k``: the window spans ``[origin + k hop, origin + k hop + length)``.
    mileage_start_m, mileage_end_m : float
        The grid bounds of the window, m of track.
    data : numpy.ndarray, shape (n_channels_of_wheelset, n_samples)
        The wheelset's channels, in the order given in ``wheelset_channels``.
    mileage_m : numpy.ndarray, shape (n_samples,)
        Track mileage of each sample of this wheelset, m.
    time_s : numpy.ndarray, shape (n_samples,)
        Time of each sample, s.
    speed_mps : float
        Mean speed over the window's samples, m/s.
    contiguous : bool
        True when the samples are consecutive in time (no gap between blocks).
    """

    wheelset: int
    index: int
    mileage_start_m: float
    mileage_end_m: float
    data: np.ndarray
    mileage_m: np.ndarray
    time_s: np.ndarray
    speed_mps: float
    contiguous: bool

    @property
    def n_samples(self) -> int:
        """Number of samples in the window."""
        return int(self.data.shape[-1])


def wheelset_mileage(reference_mileage_m: np.ndarray, wheelset_offsets_m: Sequence[float]) -> np.ndarray:
    """Track mileage of every sample for every wheelset: ``m_ref - offset_w``.

    Parameters
    ----------
    reference_mileage_m : array_like, shape (n_samples,)
        Mileage of the vehicle reference point at each sample, m.
    wheelset_offsets_m : sequence of float, shape (n_wheelsets,)
        Distance of each wheelset behind the reference point, m.

    Returns
    -------
    numpy.ndarray, shape (n_wheelsets, n_samples)
    """
    m = check_signal(reference_mileage_m, "reference_mileage_m")
    off = check_signal(wheelset_offsets_m, "wheelset_offsets_m")
    return m[None, :] - off[:, None]


def _channel_map(
    wheelset_channels: int | Sequence[Sequence[int]], n_wheelsets: int
) -> tuple[tuple[int, ...], ...]:
    if isinstance(wheelset_channels, (int, np.integer)):
        c = int(wheelset_channels)
        if c < 1:
            raise ValueError(f"wheelset_channels must be >= 1 channel per wheelset, got {c}")
        return tuple(tuple(range(w * c, (w + 1) * c)) for w in range(n_wheelsets))
    chans = tuple(tuple(int(i) for i in group) for group in wheelset_channels)
    if len(chans) != n_wheelsets:
        raise ValueError(
            f"wheelset_channels lists {len(chans)} wheelsets, wheelset_offsets_m {n_wheelsets}"
        )
    for w, group in enumerate(chans):
        if not group or min(group) < 0:
            raise ValueError(f"wheelset_channels[{w}] must list channel indices >= 0, got {group}")
    return chans


class _Grid:
    """Window bounds on the mileage grid; shared by the streaming and batch code."""

    def __init__(self, length_m: float, hop_m: float | None, origin_m: float) -> None:
        self.length = check_positive(length_m, "window_length_m", "m")
        self.hop = self.length if hop_m is None else check_positive(hop_m, "hop_m", "m")
        if not math.isfinite(origin_m):
            raise ValueError(f"grid_origin_m must be finite, got {origin_m!r}")
        self.origin = float(origin_m)

    def first_index(self, first_mileage: float) -> int:
        return int(math.ceil((first_mileage - self.origin) / self.hop - _GRID_EPS))

    def start(self, k: int) -> float:
        return self.origin + k * self.hop

    def end(self, k: int) -> float:
        return self.origin + k * self.hop + self.length


_EXTRA_ROWS = 4  # buffer rows after the channels: mileage, time, speed, segment id


class _Buffer:
    """Growable FIFO of columns (rows: channels, mileage, time, speed, segment).

    Appending is amortised O(block): the array doubles when full and live columns are
    moved to the front only when the dead prefix is at least as long as them.
    """

    def __init__(self, n_rows: int, capacity: int = 4096) -> None:
        self._a = np.empty((n_rows, capacity))
        self._lo = 0
        self._hi = 0

    @property
    def size(self) -> int:
        return self._hi - self._lo

    def view(self) -> np.ndarray:
        return self._a[:, self._lo : self._hi]

    def reserve(self, n: int) -> np.ndarray:
        """Make room for ``n`` columns at the end and return them for filling."""
        live = self.size
        cap = self._a.shape[1]
        if self._hi + n > cap:
            if live + n > cap or self._lo < live:
                new = np.empty((self._a.shape[0], max(2 * cap, 2 * (live + n))))
                new[:, :live] = self.view()
                self._a = new
            else:
                self._a[:, :live] = self.view()
            self._lo, self._hi = 0, live
        self._hi += n
        return self._a[:, self._hi - n : self._hi]

    def drop_front(self, n: int) -> None:
        self._lo = min(self._hi, self._lo + n)


def _max_window_samples(grid: _Grid, fs_hz: float, min_speed_mps: float) -> float:
    if not (math.isfinite(min_speed_mps) and min_speed_mps >= 0.0):
        raise ValueError(f"min_speed_mps must be finite and >= 0 m/s, got {min_speed_mps!r}")
    return math.inf if min_speed_mps == 0.0 else grid.length * fs_hz / min_speed_mps


def _make_window(w, k, grid, data, mil, t, seg, speed) -> TrackWindow:
    return TrackWindow(
        wheelset=w,
        index=k,
        mileage_start_m=grid.start(k),
        mileage_end_m=grid.end(k),
        data=data,
        mileage_m=mil,
        time_s=t,
        speed_mps=float(speed.mean()),
        contiguous=bool(seg[0] == seg[-1]),
    )


class TrackWindower:
    """Cut a stream of multi-wheelset blocks into windows along the track.

    Parameters
    ----------
    fs_hz : float
        Sample rate, Hz.
    wheelset_offsets_m : sequence of float, shape (n_wheelsets,)
        Distance of each wheelset behind the vehicle reference point, m.
    wheelset_channels : int or sequence of sequence of int
        Block channels of each wheelset: an int ``c`` means wheelset ``w`` owns
        channels ``w c ... w c + c - 1`` (e.g. ``2``: vertical, lateral).
    window_length_m : float
        Window length, m of track.
    hop_m : float, optional
        Distance between window starts, m (default ``window_length_m``: no overlap).
    grid_origin_m : float, default 0
        Mileage of window 0's start; windows start at ``grid_origin_m + k hop_m``.
    max_mileage_jump_m : float, default 1.0
        Largest mismatch between a block's mileage and the previous block's
        extrapolation that is absorbed; larger mismatches restart windowing.
    min_speed_mps : float, default 0.5
        Windows with more samples than ``window_length_m * fs_hz / min_speed_mps``
        (a mean speed below this) are discarded.

    Examples
    --------
    >>> tw = TrackWindower(10_000.0, [0.0, 2.5], 2, window_length_m=10.0)
    >>> block = np.zeros((4, 1000))
    >>> for i in range(100):
    ...     for win in tw.push(block, mileage_m=100.0 + 5.0 * i, speed_mps=50.0):
    ...         pass  # win.wheelset, win.mileage_start_m, win.data (2, n)
    """

    def __init__(
        self,
        fs_hz: float,
        wheelset_offsets_m: Sequence[float],
        wheelset_channels: int | Sequence[Sequence[int]],
        window_length_m: float,
        hop_m: float | None = None,
        *,
        grid_origin_m: float = 0.0,
        max_mileage_jump_m: float = 1.0,
        min_speed_mps: float = 0.5,
    ) -> None:
        self.fs_hz = check_rate(fs_hz, "fs_hz")
        self.offsets_m = check_signal(wheelset_offsets_m, "wheelset_offsets_m")
        self.channels = _channel_map(wheelset_channels, self.offsets_m.size)
        self.n_channels_min = 1 + max(max(g) for g in self.channels)
        self.grid = _Grid(window_length_m, hop_m, grid_origin_m)
        self.max_mileage_jump_m = check_positive(max_mileage_jump_m, "max_mileage_jump_m", "m")
        self.max_window_samples = _max_window_samples(self.grid, self.fs_hz, min_speed_mps)
        #: windows lost to restarts or to the low-speed cap
        self.discarded_windows = 0
        #: restarts caused by mileage jumps
        self.restarts = 0
        self._n_channels: int | None = None
        self._segment = 0
        self._last_ref: float | None = None
        self._last_speed = 0.0
        self._next_time: float = 0.0
        self.reset()

    @property
    def n_wheelsets(self) -> int:
        """Number of wheelsets."""
        return int(self.offsets_m.size)

    def reset(self) -> None:
        """Discard all buffered samples; the next block restarts windowing on the grid."""
        self._buf = [_Buffer(len(g) + _EXTRA_ROWS) for g in self.channels]
        self._k_next: list[int | None] = [None] * self.offsets_m.size
        self._last_ref = None

    def buffered_samples(self, wheelset: int) -> int:
        """Samples of ``wheelset`` held for windows not yet complete (diagnostics)."""
        return self._buf[wheelset].size

    def _in_progress(self, w: int) -> bool:
        k, buf = self._k_next[w], self._buf[w]
        return k is not None and buf.size > 0 and buf.view()[-_EXTRA_ROWS, -1] >= self.grid.start(k)

    def push(
        self,
        block: np.ndarray,
        mileage_m: float | np.ndarray,
        speed_mps: float | None = None,
        time_s: float | None = None,
    ) -> list[TrackWindow]:
        """Add one block and return the windows it completed.

        Parameters
        ----------
        block : array_like, shape (n_channels, n_samples)
            Samples of all channels.
        mileage_m : float or array_like of shape (n_samples,)
            Mileage of the reference point at the first sample (with ``speed_mps``),
            or at every sample (non-decreasing), m.
        speed_mps : float, optional
            Speed over the block, m/s, >= 0. Required with a scalar ``mileage_m``;
            with an array it defaults to the array's mean slope.
        time_s : float, optional
            Time of the first sample, s (default: continues the previous block).

        Returns
        -------
        list of TrackWindow
            Completed windows, ordered by ``(mileage_start_m, wheelset)``.

        Raises
        ------
        ValueError
            On a malformed block (NaN/inf, wrong channel count, decreasing mileage,
            negative speed); the windower's state is left unchanged.
        """
        x = check_signal(block, "block", min_length=1, ndim=2)
        n_ch, n = x.shape
        if self._n_channels is None:
            if n_ch < self.n_channels_min:
                raise ValueError(
                    f"block has {n_ch} channels; wheelset_channels needs at least {self.n_channels_min}"
                )
        elif n_ch != self._n_channels:
            raise ValueError(f"block has {n_ch} channels, earlier blocks had {self._n_channels}")
        ref, speed = self._reference_mileage(mileage_m, speed_mps, n)
        t0 = self._next_time if time_s is None else float(time_s)
        if not math.isfinite(t0):
            raise ValueError(f"time_s must be finite, got {time_s!r}")
        self._n_channels = n_ch
        t = t0 + np.arange(n) / self.fs_hz
        time_gap = abs(t0 - self._next_time) > 0.5 / self.fs_hz
        self._next_time = t0 + n / self.fs_hz

        if self._last_ref is not None:
            expected = self._last_ref + self._last_speed / self.fs_hz
            if abs(ref[0] - expected) > self.max_mileage_jump_m:
                self.discarded_windows += sum(self._in_progress(w) for w in range(self.n_wheelsets))
                self.restarts += 1
                self.reset()
            else:
                if time_gap:
                    self._segment += 1
                if ref[0] < self._last_ref:  # small step back: hold until passed again
                    ref = np.maximum(ref, self._last_ref)
        elif time_gap:
            self._segment += 1
        self._last_ref = float(ref[-1])
        self._last_speed = speed
        out: list[TrackWindow] = []
        for w, group in enumerate(self.channels):
            rows = self._buf[w].reserve(n)
            c = len(group)
            rows[:c] = x[list(group)]
            np.subtract(ref, self.offsets_m[w], out=rows[c])
            rows[c + 1] = t
            rows[c + 2] = speed
            rows[c + 3] = self._segment
            out.extend(self._emit(w))
        out.sort(key=lambda win: (win.mileage_start_m, win.wheelset))
        return out

    def _reference_mileage(self, mileage_m, speed_mps, n) -> tuple[np.ndarray, float]:
        if np.ndim(mileage_m) == 0:
            m0 = float(mileage_m)
            if not math.isfinite(m0):
                raise ValueError(f"mileage_m must be finite, got {mileage_m!r}")
            if speed_mps is None:
                raise ValueError("speed_mps is required with a scalar mileage_m")
            speed = float(speed_mps)
            if not (math.isfinite(speed) and speed >= 0.0):
                raise ValueError(f"speed_mps must be finite and >= 0 m/s (mileage grows along travel), got {speed_mps!r}")
            return m0 + speed * (np.arange(n) / self.fs_hz), speed
        ref = check_signal(mileage_m, "mileage_m")
        if ref.size != n:
            raise ValueError(f"mileage_m has {ref.size} samples, block has {n}; they must match")
        if np.any(np.diff(ref) < 0.0):
            raise ValueError("mileage_m must be non-decreasing (mileage grows along travel)")
        if speed_mps is None:
            if n > 1:
                speed = float((ref[-1] - ref[0]) * self.fs_hz / (n - 1))
            else:
                speed = self._last_speed
        else:
            speed = float(speed_mps)
            if not (math.isfinite(speed) and speed >= 0.0):
                raise ValueError(f"speed_mps must be finite and >= 0 m/s, got {speed_mps!r}")
        return ref, speed

    def _emit(self, w: int) -> list[TrackWindow]:
        g = self.grid
        buf = self._buf[w]
        if buf.size == 0:
            return []
        rows = buf.view()
        c = rows.shape[0] - _EXTRA_ROWS
        mil = rows[c]
        if self._k_next[w] is None:
            self._k_next[w] = g.first_index(float(mil[0]))
        out = []
        k = self._k_next[w]
        cap = self.max_window_samples
        while True:
            i0 = int(np.searchsorted(mil, g.start(k), side="left"))
            if mil[-1] < g.end(k):
                if mil.size - i0 > cap:  # still open but already too long: vehicle stands
                    self.discarded_windows += 1
                    k += 1
                    continue
                break
            i1 = int(np.searchsorted(mil, g.end(k), side="left"))
            if i1 - i0 > cap:
                self.discarded_windows += 1
            elif i1 > i0:
                win = rows[:, i0:i1].copy()
                out.append(_make_window(w, k, g, win[:c], win[c], win[c + 1], win[c + 3], win[c + 2]))
            k += 1
        self._k_next[w] = k
        buf.drop_front(int(np.searchsorted(mil, g.start(k), side="left")))
        return out


def track_windows(
    data: np.ndarray,
    fs_hz: float,
    mileage_m: float | np.ndarray,
    wheelset_offsets_m: Sequence[float],
    wheelset_channels: int | Sequence[Sequence[int]],
    window_length_m: float,
    hop_m: float | None = None,
    *,
    speed_mps: float | None = None,
    grid_origin_m: float = 0.0,
    time_s: float = 0.0,
    min_speed_mps: float = 0.5,
) -> list[TrackWindow]:
    """Cut a whole record into windows along the track (batch form of :class:`TrackWindower`).

    Parameters
    ----------
    data : array_like, shape (n_channels, n_samples)
    fs_hz : float
        Sample rate, Hz.
    mileage_m : float or array_like of shape (n_samples,)
        Reference-point mileage at the first sample (with ``speed_mps``) or at every
        sample (non-decreasing), m.
    wheelset_offsets_m, wheelset_channels, window_length_m, hop_m, grid_origin_m, min_speed_mps
        As in :class:`TrackWindower`.
    speed_mps : float, optional
        Constant speed, m/s (required with a scalar ``mileage_m``).
    time_s : float, default 0
        Time of the first sample, s.

    Returns
    -------
    list of TrackWindow
        All complete windows of all wheelsets, ordered by ``(mileage_start_m, wheelset)``;
        identical to streaming the record through :class:`TrackWindower` in blocks of
        any size (with per-sample mileages taken from the same array).
    """
    x = check_signal(data, "data", min_length=1, ndim=2)
    fs_hz = check_rate(fs_hz, "fs_hz")
    offsets = check_signal(wheelset_offsets_m, "wheelset_offsets_m")
    channels = _channel_map(wheelset_channels, offsets.size)
    if x.shape[0] < 1 + max(max(g) for g in channels):
        raise ValueError(f"data has {x.shape[0]} channels; wheelset_channels needs more")
    grid = _Grid(window_length_m, hop_m, grid_origin_m)
    cap = _max_window_samples(grid, fs_hz, min_speed_mps)
    n = x.shape[1]
    if np.ndim(mileage_m) == 0:
        if speed_mps is None:
            raise ValueError("speed_mps is required with a scalar mileage_m")
        speed = check_positive(speed_mps, "speed_mps", "m/s")
        ref = float(mileage_m) + speed * (np.arange(n) / fs_hz)
    else:
        ref = check_signal(mileage_m, "mileage_m")
        if ref.size != n or np.any(np.diff(ref) < 0.0):
            raise ValueError("mileage_m must hold one non-decreasing mileage per sample")
        speed = float(speed_mps) if speed_mps is not None else (
            float((ref[-1] - ref[0]) * fs_hz / (n - 1)) if n > 1 else 0.0
        )
    t = float(time_s) + np.arange(n) / fs_hz
    seg = np.zeros(n, dtype=np.int64)
    v = np.full(n, speed)
    out = []
    for w, group in enumerate(channels):
        mil = ref - offsets[w]
        k = grid.first_index(float(mil[0]))
        xw = x[list(group)]
        while grid.end(k) <= mil[-1]:
            # mileage is sorted: the samples in [start, end) are one slice
            i0 = int(np.searchsorted(mil, grid.start(k), side="left"))
            i1 = int(np.searchsorted(mil, grid.end(k), side="left"))
            if 0 < i1 - i0 <= cap:
                sel = slice(i0, i1)
                out.append(_make_window(w, k, grid, xw[:, sel].copy(), mil[sel].copy(), t[sel].copy(), seg[sel], v[sel]))
            k += 1
    out.sort(key=lambda win: (win.mileage_start_m, win.wheelset))
    return out


class MileageReference:
    """Normal-condition reference signals indexed by track mileage, per wheelset.

    Parameters
    ----------
    track_mileage_m : array_like or sequence of array_like
        Track mileage of each reference sample, m, non-decreasing: one array shared
        by all wheelsets (a simulated healthy twin in track coordinates) or one per
        wheelset.
    data : sequence of array_like
        Per wheelset, shape ``(n_channels_of_wheelset, n_samples_of_wheelset)``
        (a 1-D array is one channel).

    See Also
    --------
    from_recording : from a reference run's reference-point mileage and all channels.
    from_blocks : from the blocks of a reference run (e.g. a reference bag).
    """

    def __init__(self, track_mileage_m, data: Sequence[np.ndarray]) -> None:
        data = [np.atleast_2d(check_signal(d, f"data[{w}]", min_length=2, ndim=(1, 2))) for w, d in enumerate(data)]
        if not data:
            raise ValueError("data must hold at least one wheelset")
        if isinstance(track_mileage_m, (list, tuple)) and track_mileage_m and np.ndim(track_mileage_m[0]) == 1:
            mils = list(track_mileage_m)  # one array per wheelset
        else:
            arr = np.asarray(track_mileage_m, dtype=np.float64)
            mils = [arr] * len(data) if arr.ndim == 1 else list(arr)
        if len(mils) != len(data):
            raise ValueError(f"track_mileage_m has {len(mils)} wheelsets, data has {len(data)}")
        self._mil, self._data = [], []
        for w, (m, d) in enumerate(zip(mils, data)):
            m = check_signal(m, f"track_mileage_m[{w}]", min_length=2)
            if m.size != d.shape[1]:
                raise ValueError(f"track_mileage_m[{w}] has {m.size} samples, data[{w}] has {d.shape[1]}")
            if np.any(np.diff(m) < 0.0):
                raise ValueError(f"track_mileage_m[{w}] must be non-decreasing")
            self._mil.append(m)
            self._data.append(d)

    @classmethod
    def from_recording(
        cls,
        reference_mileage_m: np.ndarray,
        signals: np.ndarray,
        wheelset_offsets_m: Sequence[float],
        wheelset_channels: int | Sequence[Sequence[int]],
    ) -> "MileageReference":
        """Build from a reference run: reference-point mileage per sample and all channels.

        Parameters
        ----------
        reference_mileage_m : array_like, shape (n_samples,)
            Mileage of the vehicle reference point at every sample, m.
        signals : array_like, shape (n_channels, n_samples)
        wheelset_offsets_m, wheelset_channels
            As in :class:`TrackWindower`.
        """
        x = check_signal(signals, "signals", min_length=2, ndim=2)
        offsets = check_signal(wheelset_offsets_m, "wheelset_offsets_m")
        mil = wheelset_mileage(reference_mileage_m, offsets)
        if mil.shape[1] != x.shape[1]:
            raise ValueError(
                f"reference_mileage_m has {mil.shape[1]} samples, signals has {x.shape[1]}"
            )
        channels = _channel_map(wheelset_channels, offsets.size)
        return cls(list(mil), [x[list(g)] for g in channels])

    @classmethod
    def from_blocks(
        cls,
        blocks: Iterable[tuple[np.ndarray, float, float]],
        fs_hz: float,
        wheelset_offsets_m: Sequence[float],
        wheelset_channels: int | Sequence[Sequence[int]],
    ) -> "MileageReference":
        """Build from ``(block, mileage_m, speed_mps)`` triples of a reference run.

        Each block is ``(n_channels, n_samples)`` with the reference-point mileage at
        its first sample and its speed, as given to :meth:`TrackWindower.push`.
        """
        fs_hz = check_rate(fs_hz, "fs_hz")
        parts, mils = [], []
        for i, (block, m0, v) in enumerate(blocks):
            b = check_signal(block, f"block {i}", ndim=2)
            speed = check_positive(v, f"speed_mps of block {i}", "m/s")
            parts.append(b)
            mils.append(float(m0) + speed * (np.arange(b.shape[1]) / fs_hz))
        if not parts:
            raise ValueError("blocks is empty")
        ref = np.concatenate(mils)
        ref = np.maximum.accumulate(ref)  # overlapping blocks: keep the mileage ordered
        return cls.from_recording(ref, np.concatenate(parts, axis=1), wheelset_offsets_m, wheelset_channels)

    @property
    def n_wheelsets(self) -> int:
        """Number of wheelsets."""
        return len(self._data)

    def n_channels(self, wheelset: int) -> int:
        """Number of channels of ``wheelset``'s reference."""
        self._check_wheelset(wheelset)
        return int(self._data[wheelset].shape[0])

    def coverage_m(self, wheelset: int) -> tuple[float, float]:
        """First and last track mileage of the reference for ``wheelset``, m."""
        self._check_wheelset(wheelset)
        return float(self._mil[wheelset][0]), float(self._mil[wheelset][-1])

    def _check_wheelset(self, wheelset: int) -> None:
        if not 0 <= wheelset < len(self._data):
            raise ValueError(f"wheelset must be in [0, {len(self._data) - 1}], got {wheelset!r}")

    def segment(
        self,
        wheelset: int,
        start_m: float,
        end_m: float,
        *,
        n_samples: int | None = None,
        channels: Sequence[int] | None = None,
    ) -> np.ndarray:
        """Reference samples of ``wheelset`` with track mileage in ``[start_m, end_m)``.

        Parameters
        ----------
        wheelset : int
        start_m, end_m : float
            Track span, m; must lie within :meth:`coverage_m`.
        n_samples : int, optional
            Resample the segment to this many samples (Fourier method,
            :func:`scipy.signal.resample`: band-limited, exact for the wavelengths
            both sample counts can hold, treats the segment as periodic, so a short
            ringing can appear at its ends).
        channels : sequence of int, optional
            Positions within the wheelset's channels (default: all).

        Returns
        -------
        numpy.ndarray, shape (n_channels, n)
        """
        self._check_wheelset(wheelset)
        mil = self._mil[wheelset]
        if not (math.isfinite(start_m) and math.isfinite(end_m) and start_m < end_m):
            raise ValueError(f"need finite start_m < end_m, got [{start_m!r}, {end_m!r})")
        lo, hi = mil[0], mil[-1]
        # the last sample stands for the track up to the next one: [200, 210) is
        # covered by samples 200.00 ... 209.98 at 2 cm spacing
        if start_m < lo or end_m > hi + (mil[-1] - mil[-2]) * (1.0 + 1e-9):
            raise ValueError(
                f"span [{start_m:.3f}, {end_m:.3f}) m lies outside the reference of wheelset "
                f"{wheelset}, which covers [{lo:.3f}, {hi:.3f}] m"
            )
        i0 = int(np.searchsorted(mil, start_m, side="left"))
        i1 = int(np.searchsorted(mil, end_m, side="left"))
        d = self._data[wheelset]
        if channels is not None:
            d = d[list(channels)]
        seg = d[:, i0:i1]
        if seg.shape[1] < 2:
            raise ValueError(
                f"the reference holds {seg.shape[1]} sample(s) in [{start_m:.3f}, {end_m:.3f}) m; too coarse"
            )
        if n_samples is not None and n_samples != seg.shape[1]:
            if int(n_samples) != n_samples or n_samples < 2:
                raise ValueError(f"n_samples must be an integer >= 2, got {n_samples!r}")
            seg = signal.resample(seg, int(n_samples), axis=1)
        return np.array(seg)

    def for_window(
        self, window: TrackWindow, *, method: Literal["fourier", "interp"] = "fourier"
    ) -> np.ndarray:
        """The reference over the same track as ``window``, one sample per window sample.

        Parameters
        ----------
        window : TrackWindow
        method : {"fourier", "interp"}, default "fourier"
            ``"fourier"``: the reference samples in the window's grid span,
            Fourier-resampled to ``window.n_samples`` (band-limited: no aliasing when
            the reference was recorded slower, i.e. denser in mileage; assumes both
            are evenly spaced in mileage). ``"interp"``: linear interpolation at the
            window's own sample mileages (exact alignment also under changing speed,
            but no anti-aliasing).

        Returns
        -------
        numpy.ndarray, shape (n_channels_of_wheelset, window.n_samples)
        """
        w = window.wheelset
        self._check_wheelset(w)
        if self._data[w].shape[0] != window.data.shape[0]:
            raise ValueError(
                f"reference has {self._data[w].shape[0]} channels for wheelset {w}, the window {window.data.shape[0]}"
            )
        if method == "fourier":
            return self.segment(w, window.mileage_start_m, window.mileage_end_m, n_samples=window.n_samples)
        if method == "interp":
            mil = self._mil[w]
            if window.mileage_m[0] < mil[0] or window.mileage_m[-1] > mil[-1]:
                raise ValueError(
                    f"window [{window.mileage_start_m:.3f}, {window.mileage_end_m:.3f}) m lies outside "
                    f"the reference of wheelset {w} ([{mil[0]:.3f}, {mil[-1]:.3f}] m)"
                )
            return np.vstack([np.interp(window.mileage_m, mil, ch) for ch in self._data[w]])
        raise ValueError(f"method must be 'fourier' or 'interp', got {method!r}")
