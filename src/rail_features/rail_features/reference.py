"""The normal-condition reference of seed 000 §4.2, indexed by track mileage (no rclpy).

EIV, EIL, VDI and LDI (Eq. 15-19) compare a window with the same piece of track in normal
condition. :class:`TrackReference` holds such a reference per wheelset, as vertical and lateral
accelerations against track mileage (:class:`rail_features.windows.MileageReference`), and
answers the feature extractor's two questions: does it cover a span, and what are the
reference's band power and T1..T12 over it (computed once per span and configuration, then
cached).

Sources:

* :meth:`TrackReference.from_arrays`: supplied arrays (e.g. a simulated healthy twin in track
  coordinates);
* :meth:`TrackReference.from_blocks`: the AccelerationBlock records of a reference run;
* :func:`reference_from_bag`: a rosbag2 bag (MCAP or sqlite3) of ``AxleBoxAcceleration``
  recorded on the same line, read with rosbags and
  :func:`rail_msgs_py.typestore.rail_typestore` (no ROS installation needed);
* :func:`reference_from_simulation`: the healthy twin of a rail_sim scenario (same vehicle,
  speed, irregularity and measurement-noise level, no defects), for tests and the demo.

A reference built from one sensor per axle box (``wheelset_<i>/<left|right>/...`` channels) also
holds the half difference of the left and right vertical accelerations per wheelset
(:meth:`TrackReference.side_difference`), the normal condition of stage 2's side channels.

Wheelsets are matched by position in the stream's channel layout (wheelset 1 of the reference
is the reference of wheelset 1 of the stream), so the reference run must use the same vehicle
layout. Blocks of a reference run that are inconsistent (NaN, channel change, sequence gap)
are skipped and counted, as in the extractor; a gap is bridged, which is harmless for a
reference indexed by mileage as long as the blocks keep their own mileage.
"""
from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Iterable, Sequence

import numpy as np

from rail_features.support_indices import DirectionFeatures, SupportConfig, direction_features
from rail_features.validation import check_rate
from rail_features.windows import MileageReference
from rail_msgs_py.codecs import AccelerationBlock

__all__ = ['TrackReference', 'reference_from_bag', 'reference_from_simulation']


class TrackReference:
    """Normal-condition vertical and lateral accelerations per wheelset, by track mileage.

    Parameters
    ----------
    mileage_reference : MileageReference
        Two channels per wheelset, ``[vertical, lateral]`` (m/s^2), or three with the axle
        boxes' side half-difference ``(left - right) / 2`` of the vertical third.
    fs_hz : float
        Sample rate of the reference, Hz (must equal the stream's for fea2).
    wheelsets : sequence of int, optional
        Wheelset numbers (1-based) of the positions, for messages (default 1..n).
    skipped_blocks : int
        Blocks of the source that were not used (for the caller's log).
    """

    def __init__(self, mileage_reference: MileageReference, fs_hz: float,
                 wheelsets: Sequence[int] | None = None, skipped_blocks: int = 0) -> None:
        self.mileage_reference = mileage_reference
        self.fs_hz = check_rate(fs_hz, 'fs_hz')
        n = mileage_reference.n_wheelsets
        self.wheelsets = tuple(range(1, n + 1)) if wheelsets is None else tuple(wheelsets)
        if len(self.wheelsets) != n:
            raise ValueError(f'wheelsets: {len(self.wheelsets)} numbers for {n} wheelsets')
        self.skipped_blocks = int(skipped_blocks)
        self._cache: dict[tuple, tuple[DirectionFeatures, DirectionFeatures]] = {}

    @property
    def n_wheelsets(self) -> int:
        """Number of wheelsets."""
        return self.mileage_reference.n_wheelsets

    def coverage_m(self, wheelset: int) -> tuple[float, float]:
        """First and last track mileage of the reference at position ``wheelset``, m."""
        return self.mileage_reference.coverage_m(wheelset)

    def covers(self, wheelset: int, start_m: float, end_m: float) -> bool:
        """True when position ``wheelset`` has reference samples over ``[start_m, end_m)``."""
        if not 0 <= wheelset < self.n_wheelsets:
            return False
        lo, hi = self.coverage_m(wheelset)
        return lo <= start_m and end_m <= hi

    def signals(self, wheelset: int, start_m: float, end_m: float) -> tuple[np.ndarray, np.ndarray]:
        """Reference vertical and lateral accelerations over ``[start_m, end_m)``, m/s^2."""
        seg = self.mileage_reference.segment(wheelset, start_m, end_m)
        return seg[0], seg[1]

    @property
    def has_side_difference(self) -> bool:
        """True when the reference holds the axle boxes' side half-difference (sided source)."""
        ref = self.mileage_reference
        return all(ref.n_channels(w) >= 3 for w in range(ref.n_wheelsets))

    def side_difference(self, wheelset: int, start_m: float, end_m: float) -> np.ndarray:
        """Reference ``(left - right) / 2`` of the axle boxes' vertical accelerations over
        ``[start_m, end_m)``, m/s^2.

        Raises
        ------
        ValueError
            The reference was built from one sensor per wheelset (no sides).
        """
        if not self.has_side_difference:
            raise ValueError('reference: built from one sensor per wheelset; the side difference needs a '
                             'reference run with one sensor per axle box (wheelset_<i>/<left|right>/vertical)')
        return self.mileage_reference.segment(wheelset, start_m, end_m)[2]

    def direction_features(self, wheelset: int, start_m: float, end_m: float,
                           config: SupportConfig) -> tuple[DirectionFeatures, DirectionFeatures]:
        """Band power and T1..T12 of the reference over the span (cached per span and config)."""
        key = (wheelset, round(float(start_m), 6), round(float(end_m), 6), config)
        hit = self._cache.get(key)
        if hit is None:
            v, lat = self.signals(wheelset, start_m, end_m)
            hit = (direction_features(v, self.fs_hz, config, 'reference_vertical'),
                   direction_features(lat, self.fs_hz, config, 'reference_lateral'))
            self._cache[key] = hit
        return hit

    def precompute(self, window_length_m: float, hop_m: float | None, config: SupportConfig,
                   grid_origin_m: float = 0.0) -> int:
        """Compute the reference features of every grid window it covers; returns the count.

        Doing this at start-up keeps the reference's cost out of the stream's processing time.
        Windows where the reference has no energy in the band are skipped.
        """
        hop = window_length_m if hop_m is None else hop_m
        done = 0
        for w in range(self.n_wheelsets):
            lo, hi = self.coverage_m(w)
            k = math.ceil((lo - grid_origin_m) / hop - 1e-9)
            while grid_origin_m + k * hop + window_length_m <= hi:
                start = grid_origin_m + k * hop
                try:
                    self.direction_features(w, start, start + window_length_m, config)
                    done += 1
                except ValueError:
                    pass
                k += 1
        return done

    # -- constructors ----------------------------------------------------------------------
    @classmethod
    def from_arrays(cls, track_mileage_m: Any, vertical: Sequence[np.ndarray],
                    lateral: Sequence[np.ndarray], fs_hz: float,
                    wheelsets: Sequence[int] | None = None,
                    side_difference: Sequence[np.ndarray] | None = None) -> 'TrackReference':
        """From arrays: per wheelset vertical and lateral (n_samples,) against mileage (m), and
        optionally the axle boxes' side half-difference (n_samples,) per wheelset.

        ``track_mileage_m`` is one non-decreasing array shared by all wheelsets or one per
        wheelset, as in :class:`~rail_features.windows.MileageReference`.
        """
        if len(vertical) != len(lateral):
            raise ValueError(f'vertical has {len(vertical)} wheelsets, lateral {len(lateral)}')
        if side_difference is not None and len(side_difference) != len(vertical):
            raise ValueError(f'side_difference has {len(side_difference)} wheelsets, vertical {len(vertical)}')
        sides = side_difference if side_difference is not None else [None] * len(vertical)
        data = [np.vstack([np.asarray(c, dtype=np.float64) for c in (v, lat, d) if c is not None])
                for v, lat, d in zip(vertical, lateral, sides)]
        return cls(MileageReference(track_mileage_m, data), fs_hz, wheelsets)

    @classmethod
    def from_blocks(cls, blocks: Iterable[AccelerationBlock],
                    unsided_axle_box_side: str = 'left') -> 'TrackReference':
        """From the AccelerationBlock records of a reference run (one vehicle, in order).

        Raises
        ------
        ValueError
            No usable block, or the run has no lateral channel for some wheelset.
        """
        from rail_features.pipeline import BlockRejected, FeatureExtractor

        checker = FeatureExtractor(feature_sets=('fea1',),
                                   unsided_axle_box_side=unsided_axle_box_side)
        mil: list[list[np.ndarray]] = []
        sig: list[list[np.ndarray]] = []
        skipped = 0
        fs = None
        last_seq, last_mil = -1, -math.inf
        for block in blocks:
            try:
                checker.validate(block)  # sequence checks are done here: gaps are bridged
            except BlockRejected:
                skipped += 1
                continue
            if block.sequence <= last_seq or block.mileage_m < last_mil:
                skipped += 1
                continue
            last_seq, last_mil = block.sequence, block.mileage_m
            if checker.layout is None:
                checker._start(block)
                lay = checker.layout
                if not all(lay.lateral):
                    raise ValueError('reference run: every wheelset needs a lateral channel')
                mil = [[] for _ in lay.wheelsets]
                sig = [[] for _ in lay.wheelsets]
                fs = float(block.sample_rate_hz)
            x = checker._track_signals(block)
            ref = block.mileage_m + block.speed_mps * np.arange(block.samples) / fs
            lay = checker.layout
            sided = all(len(v) == 2 for v in lay.vertical)
            for pos, ws in enumerate(lay.wheelsets):
                mil[pos].append(ref - float(block.wheelset_offsets_m[ws - 1]))
                rows = x[2 * pos:2 * pos + 2]
                if sided:   # vertical rows are (left, right): add their half difference
                    left, right = lay.vertical[pos]
                    half = 0.5 * (np.asarray(block.data[left], float) - np.asarray(block.data[right], float))
                    rows = np.vstack([rows, half])
                sig[pos].append(rows)
        if fs is None:
            raise ValueError(f'reference run: no usable block ({skipped} skipped)')
        mils = [np.maximum.accumulate(np.concatenate(m)) for m in mil]
        data = [np.concatenate(s, axis=1) for s in sig]
        return cls(MileageReference(mils, data), fs, checker.layout.wheelsets, skipped)


def reference_from_bag(path: str | Path, topic: str | None = None,
                       unsided_axle_box_side: str = 'left') -> TrackReference:
    """Reference from a rosbag2 bag of ``rail_msgs/msg/AxleBoxAcceleration`` (rosbags, no ROS).

    Parameters
    ----------
    path : str or Path
        Bag directory (MCAP or sqlite3 storage).
    topic : str, optional
        Topic to read (default ``/rail/axlebox/acceleration``).

    Raises
    ------
    FileNotFoundError
        No bag at ``path``.
    ValueError
        The topic is not in the bag or holds no usable block.
    """
    from rosbags.rosbag2 import Reader

    from rail_msgs_py import topics
    from rail_msgs_py.codecs import acceleration_from_msg
    from rail_msgs_py.typestore import rail_typestore

    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f'reference_bag: no bag at {path}')
    topic = topic or topics.ACCELERATION
    store = rail_typestore()
    with Reader(path) as reader:
        conns = [c for c in reader.connections if c.topic == topic]
        if not conns:
            raise ValueError(f"reference_bag {path}: no topic '{topic}'; topics: "
                             f"{sorted({c.topic for c in reader.connections})}")

        def blocks():
            for conn, _t, raw in reader.messages(connections=conns):
                yield acceleration_from_msg(store.deserialize_cdr(raw, conn.msgtype))

        return TrackReference.from_blocks(blocks(), unsided_axle_box_side)


def healthy_twin(scenario: Any) -> Any:
    """The scenario without defects (same vehicle, speed, track, irregularity, noise level).

    The measurement noise gets another seed (``seed + 1``): a real reference run is a
    different run, with its own noise.
    """
    from dataclasses import replace
    return replace(scenario, name=f'{scenario.name}_healthy_twin', defects=(),
                   defect_specs=(), seed=scenario.seed + 1)


def reference_from_simulation(scenario: Any, chunk_s: float = 0.1) -> TrackReference:
    """Reference from simulating the healthy twin of a rail_sim scenario (tests, demo).

    Parameters
    ----------
    scenario : rail_sim.scenario.Scenario or str or Path
        The scenario (or its YAML path) whose healthy twin is simulated.
    """
    from rail_sim.scenario import Scenario, load_scenario
    from rail_sim.streaming import stream_scenario

    sc = scenario if isinstance(scenario, Scenario) else load_scenario(scenario)
    twin = healthy_twin(sc)
    return TrackReference.from_blocks(item.block for item in stream_scenario(twin, chunk_s))
