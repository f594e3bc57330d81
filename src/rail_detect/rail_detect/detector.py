"""The streaming stage-1 detector: feature records in, debounced defect reports out (no rclpy).

Inputs are the ``features`` node's records (:class:`~rail_msgs_py.codecs.TrackFeatureVector`,
:class:`~rail_msgs_py.codecs.WheelRevolutions`); outputs are
:class:`~rail_msgs_py.codecs.Defect` reports. One physical defect is one report: every report
has a ``defect_id``; when a defect grows or its level changes, a report with the same id is
published again (an update), never a second id.

* ``fea1`` windows -> classifier 1 -> P(corrugated) = 1 - P(level 0), fused over the wheelsets
  and merged into spans by :class:`~rail_detect.localisation.SpanTracker`; a span's level is the
  arg-max of the level probabilities (1..3) averaged over its windows, and its evidence carries
  ``depth_estimate_mm``, the median depth estimate of its corrugated windows (with a gain).
* ``fea2`` windows -> classifier 2 -> normal / fastener looseness / CA mortar disengagement,
  fused and merged the same way (one tracker per feature set).
* support ``indices`` windows -> the dipped-joint rule (:func:`rail_detect.rules.judge_dip`):
  a cell is a dip candidate when more than half of the wheelsets exceed the healthy
  peak-to-peak threshold (a wheel flat raises one wheelset only); the angle is the median of
  their estimates. A candidate inside a corrugated stretch is dropped, and so is one in a cell
  classifier 2 calls a support defect unless its wheelsets agree (corrugation and CA voids raise
  the peak-to-peak too, but a void's varies from wheelset to wheelset); a candidate waits until
  the corrugation window over it is decided.
* wheel revolutions -> :class:`~rail_detect.rules.WheelFlatRule` per wheel (wheelset, side).
  Once a wheelset is judged flat, its fea2 windows count as normal for classifier 2: a flat
  hits the rail once per revolution and raises the vertical energy index (EIV) of that
  wheelset's windows everywhere (the demo's flat wheelset 2: 96 % of its healthy-track windows
  called CA mortar disengagement, the other wheelsets 0 to 22 %), so the track's support
  condition is judged from the other wheelsets.
* A wheelset that votes one support-defect class in most of the last cells where the other
  wheelsets vote normal reads its own vehicle, not the track (a flat wheel's bogie partner):
  its votes for that class count as normal (:mod:`rail_detect.vehicle_background`).
"""
from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field
from typing import Any, Mapping

import numpy as np

from rail_detect.localisation import DefectSpan, SpanTracker, WindowResult, _cell_key
from rail_detect.rules import WheelFlatRule, dip_level, judge_dip
from rail_detect.stage1_model import Stage1Models
from rail_detect.vehicle_background import VehicleBackground
from rail_msgs_py.codecs import Defect, TrackFeatureVector, WheelRevolutions

__all__ = ['DetectorConfig', 'StreamingDetector', 'DEFECT_CLASSES', 'ClassStatus']

DEFECT_CLASSES = ('rail_corrugation', 'fastener_looseness', 'ca_mortar_disengagement',
                  'dipped_joint', 'wheel_flat')
_CORR_CLASSES = ('none', 'rail_corrugation')


@dataclass(frozen=True)
class DetectorConfig:
    """Detector settings.

    Attributes
    ----------
    n_wheelsets : int
        Wheelsets per vehicle (a cell is decided when all have passed it).
    support_hop_m, corrugation_hop_m : float
        Grid steps of the support and corrugation windows, m (the features' configuration).
    min_confidence : float
        Fused probability a defect cell needs.
    max_gap_cells : int
        Normal cells tolerated inside one span.
    min_cells : int
        Defect cells before a span is reported.
    horizon_m : float
        A cell is decided once the stream is this far beyond it even if a wheelset is missing.
    wheel_window_revolutions : int
    wheel_min_fraction : float
    dip_ringing_s : float
        After a dip candidate, support windows starting within this time of travel (s, times
        the speed) belong to the impact's ringing and count as normal for classifier 2.
        0.15 s (12.5 m at 300 km/h) was set after the demo showed a false CA two windows
        after its dipped joint; the axle-box response of an impact decays over ~0.1 s.
    dip_max_spread : float
        A dip candidate whose wheelsets' peak-to-peak values agree within this coefficient of
        variation is a dipped joint even where classifier 2 calls the cell a support defect
        (and the cell's support windows count as normal), unless the cell before it is a
        support defect (the far edge of a CA void can ring as uniformly as a dip). A
        rail-surface defect gives every wheelset the same impact; a CA void's response depends on the slab's state. Set from
        the training data: CV <= 0.032 on the simulated dips of the calibration (2 to 4
        wheelsets, 250-350 km/h), >= 0.07 (median 0.24) on the 58 CA-void cells of the
        520-run sweep where >= 3 wheelsets exceed the dip threshold.
    vehicle_background_cells : int
        Decided support cells of history behind a wheelset's background class (0 = off; 20 is
        100 m of 5 m windows). See :mod:`rail_detect.vehicle_background`.
    vehicle_background_fraction : float
        Share of those cells the class must hold where the other wheelsets vote normal.
    wheel_wait_m : float
        A fea2 window waits until the wheel-flat rule has judged every wheelset beyond the
        window's end (so that a flat wheelset never votes on the support condition), but at
        most until the stream is this far past it (m). The features node sends a wheel's
        revolutions in records of ``revolution_record_m`` (100 m) and the rule needs 12 of them,
        so 250 m covers a record and the rule; the cost is a support report up to ~3 s later at
        300 km/h. 0 disables the wait.
    fusion : {'vote', 'probability'}
        ``'vote'``: each window counts with the SVM's decision (``predict``), a cell's class is
        the wheelsets' majority and its confidence the vote fraction. ``'probability'``: the
        Platt probabilities are averaged. Platt scaling is fitted on cross-validated decision
        values of the training runs and flattens towards the prior for windows beyond them
        (e.g. a CA void stronger than those trained on), where the SVM decision still holds;
        hence the vote by default.
    """

    n_wheelsets: int = 4
    support_hop_m: float = 5.0
    corrugation_hop_m: float = 20.0
    min_confidence: float = 0.6
    max_gap_cells: int = 1
    min_cells: int = 1
    horizon_m: float = 60.0
    wheel_window_revolutions: int = 12
    wheel_min_fraction: float = 0.6
    fusion: str = 'vote'
    dip_ringing_s: float = 0.15
    dip_max_spread: float = 0.05
    wheel_wait_m: float = 250.0
    vehicle_background_cells: int = 20
    vehicle_background_fraction: float = 0.6

    def __post_init__(self) -> None:
        if self.fusion not in ('vote', 'probability'):
            raise ValueError(f"fusion: must be 'vote' or 'probability', got {self.fusion!r}")
        if self.n_wheelsets < 1:
            raise ValueError(f'n_wheelsets: must be >= 1, got {self.n_wheelsets}')
        for name in ('support_hop_m', 'corrugation_hop_m', 'horizon_m'):
            if not getattr(self, name) > 0:
                raise ValueError(f'{name}: must be > 0 m, got {getattr(self, name)}')
        if not 0 <= self.min_confidence <= 1:
            raise ValueError(f'min_confidence: must be in [0, 1], got {self.min_confidence}')
        if self.vehicle_background_cells < 0:
            raise ValueError('vehicle_background_cells: must be >= 0 (0 = off), got '
                             f'{self.vehicle_background_cells}')
        if not 0 < self.vehicle_background_fraction <= 1:
            raise ValueError('vehicle_background_fraction: must be in (0, 1], got '
                             f'{self.vehicle_background_fraction}')


@dataclass
class ClassStatus:
    """Latest state of one defect class (for /diagnostics)."""

    level: int = 0
    reports: int = 0
    mileage_m: float = math.nan
    message: str = 'no defect'


@dataclass
class _DipCell:
    start: float
    end: float
    speed: float
    results: dict[int, float] = field(default_factory=dict)  # wheelset -> p2p


class StreamingDetector:
    """Stage-1 detector for one vehicle's feature stream (see the module docstring).

    Parameters
    ----------
    models : Stage1Models
    config : DetectorConfig, optional
    corrugation_gains : mapping of vehicle type to CorrugationGain, optional
        Gains of vehicle types other than the stage-1 model's: the depth estimate of a window is
        computed with the gain of the vehicle type in its message (the model's own gain when
        that type has none here).
    """

    def __init__(self, models: Stage1Models, config: DetectorConfig | None = None,
                 corrugation_gains: Mapping[str, Any] | None = None) -> None:
        self.models = models
        self.config = config or DetectorConfig()
        self.corrugation_gains: dict[str, Any] = dict(corrugation_gains or {})
        c = self.config
        common = dict(n_wheelsets=c.n_wheelsets, max_gap_cells=c.max_gap_cells,
                      min_cells=c.min_cells, min_confidence=c.min_confidence)
        self._corr = SpanTracker('none', c.corrugation_hop_m,
                                 horizon_cells=max(1, int(c.horizon_m // c.corrugation_hop_m)),
                                 **common)
        self._supp = SpanTracker('normal', c.support_hop_m,
                                 horizon_cells=max(1, int(c.horizon_m // c.support_hop_m)),
                                 **common)
        self._dips = SpanTracker('normal', c.support_hop_m, n_wheelsets=1, max_gap_cells=0,
                                 min_cells=1, min_confidence=0.0, horizon_cells=1)
        self._wheel = WheelFlatRule(models.wheel_flat, c.wheel_window_revolutions,
                                    c.wheel_min_fraction)
        self._c1_classes = [int(k) for k in models.classifier1.classes_]
        self._c2_classes = tuple(str(k) for k in models.classifier2.classes_)
        # (start, end, probs over levels 1..3, depth estimate mm or NaN) per fea1 window
        self._level_probs: deque = deque(maxlen=4096)
        self._corr_cells: dict[int, list[float]] = {}   # corrugation cell -> P(corrugated)
        self._corr_decided: dict[int, bool] = {}        # cell -> corrugated?
        self._supp_cells: dict[int, str] = {}           # support cell -> fused label
        self._dip_cells: dict[int, _DipCell] = {}
        self._dip_pending: list[tuple[int, _DipCell, float, int]] = []
        self._dip_info: dict[int, tuple[float, int, dict]] = {}
        self._supp_pending: list[WindowResult] = []
        self._dip_keys: set[int] = set()  # support cells holding a dip candidate
        self._dip_uniform: set[int] = set()  # ... whose wheelsets agree (a rail-surface impact)
        self._speed_mps = 0.0
        self._ids: dict[tuple[str, int], str] = {}
        self._wheel_reported: dict[tuple[int, str], tuple[str, int]] = {}
        self._flat_wheelsets: set[int] = set()
        self._wheel_judged_m: dict[int, float] = {}          # wheelset -> judged up to (m)
        self._background = VehicleBackground(c.n_wheelsets, c.vehicle_background_cells,
                                             c.vehicle_background_fraction)
        #: Support windows whose vote counted as normal because it was their wheelset's
        #: vehicle background (see :attr:`vehicle_background`).
        self.background_windows = 0
        self._count = 0
        self.latest_mileage_m = math.nan
        # the track-feature stream's own front: the horizons of track cells run on it, since
        # wheel records (another topic) can arrive far ahead of it when the inputs back up
        self.track_mileage_m = math.nan
        self.latest_stamp_ns = 0
        self.vehicle_id = ''
        self.vehicle_type = ''
        self.status = {k: ClassStatus() for k in DEFECT_CLASSES}
        self.windows_seen = {'fea1': 0, 'fea2': 0, 'indices': 0, 'wheel': 0}
        self.windows_rejected = 0
        self.windows_missing = 0  # holes in a wheelset's window grid (records lost upstream)
        self._last_window: dict[tuple[str, int], float] = {}
        self.last_error = ''

    # -- inputs --------------------------------------------------------------------------
    def _check_grid(self, fs: str, vec: TrackFeatureVector) -> None:
        """Count the windows missing before this one on its wheelset's grid: each feature set
        arrives window after window per wheelset, so a hole is records lost on the way (a full
        subscription queue, a features node that dropped blocks)."""
        hop = self.config.corrugation_hop_m if fs == 'fea1' else self.config.support_hop_m
        key = (fs, int(vec.wheelset))
        last = self._last_window.get(key)
        start = float(vec.mileage_start_m)
        if last is not None and start > last + 1.5 * hop:
            n = int(round((start - last) / hop)) - 1
            self.windows_missing += n
            self.last_error = (f'{n} {fs} window(s) of wheelset {vec.wheelset} missing before '
                               f'{start:.1f} m')
        if last is None or start > last:
            self._last_window[key] = start

    def on_track_features(self, vec: TrackFeatureVector) -> list[Defect]:
        """Consume one window record; returns the reports (new or updated) it causes."""
        self._note(vec.stamp_ns, vec.mileage_end_m, vec.vehicle_id, vec.vehicle_type)
        if math.isnan(self.track_mileage_m) or vec.mileage_end_m > self.track_mileage_m:
            self.track_mileage_m = float(vec.mileage_end_m)
        if math.isfinite(vec.speed_mps) and vec.speed_mps > 0:
            self._speed_mps = float(vec.speed_mps)
        fs = vec.feature_set
        if fs not in ('fea1', 'fea2', 'indices'):
            return []
        self.windows_seen[fs] += 1
        self._check_grid(fs, vec)
        if fs == 'indices':
            return self._on_indices(vec)
        clf, names = ((self.models.classifier1, 'fea1') if fs == 'fea1'
                      else (self.models.classifier2, 'fea2'))
        est = clf[-1] if hasattr(clf, 'steps') else clf
        expected = list(getattr(est, 'feature_names_in_', []))
        if fs == 'fea1' and expected and self.models.corrugation_gain is not None:
            expected = expected[:-1]  # the depth estimate is computed here, not streamed
        if expected and list(vec.names) != expected:
            self.windows_rejected += 1
            self.last_error = (f'{names} window with features {list(vec.names)[:3]}...: the '
                               f'model expects {expected[:3]}... ({len(expected)})')
            return []
        x = np.asarray(vec.values, dtype=float)[None, :]
        if not np.all(np.isfinite(x)):
            self.windows_rejected += 1
            self.last_error = f'{names} window at {vec.mileage_start_m:.1f} m has NaN/inf'
            return []
        if fs == 'fea1':
            try:
                x = self.models.fea1_input(x, vec.wheelset, self.corrugation_gains.get(self.vehicle_type))
            except ValueError as exc:
                self.windows_rejected += 1
                self.last_error = f'fea1 window at {vec.mileage_start_m:.1f} m: {exc}'
                return []
        if self.config.fusion == 'vote':
            pred = clf.predict(x)[0]
            p = (np.asarray(clf.classes_) == pred).astype(float)
        else:
            p = clf.predict_proba(x)[0]
        if fs == 'fea1':
            p0 = float(p[self._c1_classes.index(0)]) if 0 in self._c1_classes else 0.0
            levels = np.array([float(p[self._c1_classes.index(k)]) if k in self._c1_classes
                               else 0.0 for k in (1, 2, 3)])
            depth = (float(x[0, -1]) if self.models.corrugation_gain is not None and p0 < 0.5
                     else math.nan)
            self._level_probs.append((vec.mileage_start_m, vec.mileage_end_m, levels, depth))
            key = _cell_key(vec.mileage_start_m, self.config.corrugation_hop_m)
            cell = self._corr_cells.setdefault(key, [])
            cell.append(1.0 - p0)
            if len(cell) >= self.config.n_wheelsets:
                self._decide_corr_cell(key)
            res = WindowResult(vec.wheelset, vec.mileage_start_m, vec.mileage_end_m,
                               _CORR_CLASSES, np.array([p0, 1.0 - p0]))
            out = self._span_events(self._corr.add(res), 'rail_corrugation')
        else:
            res = WindowResult(vec.wheelset, vec.mileage_start_m, vec.mileage_end_m,
                               self._c2_classes, p)
            key = _cell_key(vec.mileage_start_m, self.config.support_hop_m)
            label = self._c2_classes[int(np.argmax(p))]
            self._supp_cells.setdefault(key, []).append(label)
            self._background.record(key, vec.wheelset, label)
            self._supp_pending.append(res)
            out = []
        self._expire_corr_cells()
        return out + self._release_support() + self._release_dips()

    @property
    def vehicle_background(self) -> dict[int, str]:
        """Wheelsets (1-based) whose latest support window found a vehicle background class, and
        that class (their votes for it count as normal)."""
        return {w: c for w, c in sorted(self._background.latest.items()) if c is not None}

    @property
    def flat_wheelsets(self) -> frozenset[int]:
        """Wheelset numbers (1-based) judged flat so far."""
        return frozenset(self._flat_wheelsets)

    def on_wheel_revolutions(self, rev: WheelRevolutions) -> list[Defect]:
        """Consume one wheel's revolution record; a report when the wheel is judged flat."""
        self.windows_seen['wheel'] += 1
        mil = np.asarray(rev.mileage_m, dtype=float)
        if mil.size == 0:
            return []
        self._note(rev.stamp_ns, float(mil[-1]), rev.vehicle_id, rev.vehicle_type)
        speed = (float(np.median(np.diff(mil))) / rev.revolution_period_s
                 if mil.size >= 2 and rev.revolution_period_s > 0 else math.nan)
        if not math.isfinite(speed) or speed <= 0:
            return []
        dec = self._wheel.update(rev.wheelset, rev.side, speed, mil, rev.crest_factor, rev.wfi)
        w = int(rev.wheelset)
        self._wheel_judged_m[w] = max(self._wheel_judged_m.get(w, -math.inf),
                                      self._wheel.judged_to_m(rev.wheelset, rev.side))
        if dec is None:
            return self._release_support()
        key = (dec.wheelset, dec.side)
        state = (f'L{dec.level}', dec.level)
        if self._wheel_reported.get(key) == state:
            return self._release_support()  # the same finding: no repeated report
        self._wheel_reported[key] = state
        self._flat_wheelsets.add(int(dec.wheelset))
        did = self._id('wheel_flat', hash(key))
        d = Defect('wheel_flat', dec.level, dec.mileage_start_m, dec.mileage_end_m,
                   float(np.clip(dec.fraction_exceeding, 0, 1)), 'rule', defect_id=did,
                   wheelset=dec.wheelset, side=dec.side if dec.side in ('left', 'right') else '',
                   model_version=self.models.version,
                   evidence={'crest_factor_median': dec.crest_factor_median,
                             'wfi_median_mps2': dec.wfi_median_mps2,
                             'wfi_over_threshold': dec.severity_ratio,
                             'fraction_exceeding': dec.fraction_exceeding},
                   **self._common())
        return [self._record(d)] + self._release_support()

    def flush(self) -> list[Defect]:
        """End of the stream: decide every pending cell and report the open spans."""
        out = self._span_events(self._corr.flush(), 'rail_corrugation')
        for key in list(self._corr_cells):
            self._decide_corr_cell(key)
        out += self._release_support(final=True)
        out += self._span_events(self._supp.flush(), None)
        for key in sorted(self._dip_cells):
            self._judge_dip_cell(key, self._dip_cells.pop(key))
        out += self._release_dips(final=True)
        out += self._span_events(self._dips.flush(), 'dipped_joint')
        return out

    # -- internals -----------------------------------------------------------------------
    def _note(self, stamp_ns: int, mileage_m: float, vehicle_id: str, vehicle_type: str) -> None:
        self.latest_stamp_ns = max(self.latest_stamp_ns, int(stamp_ns))
        if math.isnan(self.latest_mileage_m) or mileage_m > self.latest_mileage_m:
            self.latest_mileage_m = float(mileage_m)
        self.vehicle_id = vehicle_id or self.vehicle_id
        self.vehicle_type = vehicle_type or self.vehicle_type

    def _common(self) -> dict[str, Any]:
        return {'stamp_ns': self.latest_stamp_ns, 'vehicle_id': self.vehicle_id,
                'vehicle_type': self.vehicle_type}

    def _id(self, kind: str, span_id: int) -> str:
        key = (kind, span_id)
        if key not in self._ids:
            self._count += 1
            self._ids[key] = f'{kind}-{self._count:04d}'
        return self._ids[key]

    def _record(self, d: Defect) -> Defect:
        st = self.status[d.defect_type]
        st.level = max(st.level, d.severity_level)
        st.reports = len({v for (k, _), v in self._ids.items() if k == d.defect_type})
        st.mileage_m = 0.5 * (d.mileage_start_m + d.mileage_end_m)
        st.message = f'{st.reports} defect(s), latest level {d.severity_level}'
        return d

    def _span_events(self, events: list[tuple[str, DefectSpan]], kind: str | None
                     ) -> list[Defect]:
        out = []
        for event, span in events:
            if event == 'close':
                continue  # the open/update reports already carry the span
            label = kind or span.label
            did = self._id(label, span.span_id)
            conf = float(np.clip(span.confidence, 0.0, 1.0))
            degree, unit, level, evidence = math.nan, '', 1, {'cells': float(span.n_cells)}
            stage = 'svm'
            if label == 'rail_corrugation':
                level, probs, depth = self._corr_level(span)
                evidence.update({f'p_level_{k}': float(v) for k, v in zip((1, 2, 3), probs)})
                if math.isfinite(depth):
                    evidence['depth_estimate_mm'] = depth
            elif label == 'dipped_joint':
                stage = 'rule'
                angle, lvl, evid = self._dip_info.get(span.span_id, (math.nan, 1, {}))
                degree, unit, level = angle, 'rad', lvl
                evidence.update(evid)
            d = Defect(label, level, span.mileage_start_m, span.mileage_end_m, conf, stage,
                       degree=degree, degree_unit=unit, defect_id=did,
                       model_version=self.models.version, evidence=evidence,
                       side='', **self._common())
            out.append(self._record(d))
        return out

    def _corr_level(self, span: DefectSpan) -> tuple[int, np.ndarray, float]:
        """Level, level probabilities and the median depth estimate (mm; NaN without a gain)
        of the fea1 windows over a span."""
        over = [(p, d) for s, e, p, d in self._level_probs
                if s < span.mileage_end_m - 1e-9 and e > span.mileage_start_m + 1e-9]
        mean = np.mean([p for p, _ in over], axis=0) if over else np.array([1.0, 0.0, 0.0])
        depths = [d for _, d in over if math.isfinite(d)]
        depth = float(np.median(depths)) if depths else math.nan
        return int(np.argmax(mean)) + 1, mean / max(mean.sum(), 1e-12), depth

    # corrugation cells decide whether a dip candidate is a corrugation response
    def _decide_corr_cell(self, key: int) -> None:
        cell = self._corr_cells.pop(key, None)
        if cell is not None:
            self._corr_decided[key] = float(np.mean(cell)) >= self.config.min_confidence

    def _expire_corr_cells(self) -> None:
        hop = self.config.corrugation_hop_m
        limit = _cell_key(self.track_mileage_m - self.config.horizon_m, hop)
        for key in [k for k in self._corr_cells if k < limit]:
            self._decide_corr_cell(key)

    # dips

    def _on_indices(self, vec: TrackFeatureVector) -> list[Defect]:
        if self.models.dip is None or 'ptp_vertical_mps2' not in vec.names:
            return []
        p2p = float(vec.values[vec.names.index('ptp_vertical_mps2')])
        if not math.isfinite(p2p):
            return []
        hop = self.config.support_hop_m
        key = _cell_key(vec.mileage_start_m, hop)
        cell = self._dip_cells.setdefault(key, _DipCell(vec.mileage_start_m, vec.mileage_end_m,
                                                        vec.speed_mps))
        cell.results[vec.wheelset] = p2p
        if len(cell.results) >= self.config.n_wheelsets:
            self._judge_dip_cell(key, self._dip_cells.pop(key))
        limit = _cell_key(self.track_mileage_m - self.config.horizon_m, hop)
        for k in [k for k in self._dip_cells if k < limit]:
            self._judge_dip_cell(k, self._dip_cells.pop(k))
        return self._release_dips()

    def _judge_dip_cell(self, key: int, cell: _DipCell) -> None:
        cal = self.models.dip
        assert cal is not None
        angles = []
        for p2p in cell.results.values():
            dec = judge_dip(cal, cell.speed, 0.5 * (cell.start + cell.end), p2p)
            if dec is not None:
                angles.append(dec.angle_rad)
        needed = self.config.n_wheelsets // 2 + 1
        if len(angles) >= needed:
            self._dip_pending.append((key, cell, float(np.median(angles)), len(angles)))
            self._dip_keys.add(key)
            p2p = np.asarray(list(cell.results.values()), dtype=float)
            before = self._supp_cells.get(key - 1, [])
            after_support_defect = bool(before) and sum(
                c != 'normal' for c in before) > len(before) / 2
            if p2p.std() <= self.config.dip_max_spread * p2p.mean() and not after_support_defect:
                self._dip_uniform.add(key)

    def _corr_cells_over(self, start: float, end: float) -> range:
        hop = self.config.corrugation_hop_m
        return range(int(math.floor(start / hop + 1e-9)), int(math.floor((end - 1e-6) / hop)) + 1)

    def _past_horizon(self, end_m: float) -> bool:
        """True when the stream is ``horizon_m`` beyond ``end_m`` (no corrugation verdict
        will come any more, e.g. fea1 is not produced)."""
        return end_m < self.track_mileage_m - self.config.horizon_m

    def _release_support(self, final: bool = False) -> list[Defect]:
        """Pass fea2 windows to the span tracker once the corrugation over them is decided.

        Classifier 2 never saw corrugated rail, dipped joints or flat wheels (its training runs
        are support defects and healthy twins): inside a corrugated stretch, in a cell whose dip
        candidate all wheelsets agree on (``dip_max_spread``) and in the windows after a dip
        candidate within ``dip_ringing_s`` (the impact's ringing), for a wheelset judged
        flat, and for a vote that is its wheelset's vehicle background, its windows count as
        normal.
        """
        out: list[Defect] = []
        keep = []
        normal = np.array([float(c == 'normal') for c in self._c2_classes])
        # mileage up to which the wheel-flat rule has judged every wheelset (cells stay whole)
        judged = min(self._wheel_judged_m.get(w, -math.inf)
                     for w in range(1, self.config.n_wheelsets + 1))
        for res in self._supp_pending:
            cells = self._corr_cells_over(res.mileage_start_m, res.mileage_end_m)
            if not final and not self._past_horizon(res.mileage_end_m) and \
                    not all(c in self._corr_decided for c in cells):
                keep.append(res)
                continue
            key = _cell_key(res.mileage_start_m, self.config.support_hop_m)
            if not final and key in self._dip_cells and not self._past_horizon(
                    res.mileage_end_m):
                keep.append(res)  # the dip rule has not judged this cell yet
                continue
            if (not final and judged < res.mileage_end_m
                    and res.mileage_end_m > self.track_mileage_m - self.config.wheel_wait_m):
                keep.append(res)  # the wheel-flat rule has not judged every wheelset here yet
                continue
            ringing = key in self._dip_uniform or key not in self._dip_keys and any(
                key - j in self._dip_keys for j in range(1, 1 + max(1, int(math.ceil(
                    self.config.dip_ringing_s * self._speed_mps / self.config.support_hop_m)))))
            flat = res.wheelset in self._flat_wheelsets
            # a vote for its wheelset's vehicle background says nothing about the track either
            vehicle = not flat and self._c2_classes[int(np.argmax(res.probabilities))] == \
                self._background.background(res.wheelset, key, self._flat_wheelsets)
            self.background_windows += vehicle
            if any(self._corr_decided.get(c, False) for c in cells) or ringing or flat or vehicle:
                res = WindowResult(res.wheelset, res.mileage_start_m, res.mileage_end_m,
                                   res.classes, normal)
            out += self._span_events(self._supp.add(res), None)
        self._supp_pending = keep
        return out

    def _release_dips(self, final: bool = False) -> list[Defect]:
        out: list[Defect] = []
        keep = []
        for key, cell, angle, n in self._dip_pending:
            # the corrugation cells over this support cell (it may straddle two)
            cells = self._corr_cells_over(cell.start, cell.end)
            if not final and not self._past_horizon(cell.end) and \
                    not all(c in self._corr_decided for c in cells):
                keep.append((key, cell, angle, n))
                continue
            corrugated = any(self._corr_decided.get(c, False) for c in cells)
            supp = self._supp_cells.get(key, [])
            support_defect = bool(supp) and sum(s != 'normal' for s in supp) > len(supp) / 2
            if corrugated or (support_defect and key not in self._dip_uniform):
                continue
            conf = n / max(len(cell.results), 1)
            res = WindowResult(0, cell.start, cell.end, ('normal', 'dipped_joint'),
                               np.array([1.0 - conf, conf]))
            events = self._dips.add(res)
            for sid in {s.span_id for _, s in events}:
                prev = self._dip_info.get(sid)
                a = angle if prev is None else max(prev[0], angle)
                self._dip_info[sid] = (a, dip_level(a), {'angle_rad': a, 'wheelsets_over': n,
                                                         'fraction_over': conf})
            out += self._span_events(events, 'dipped_joint')
        self._dip_pending = keep
        return out
