"""Attach stage-2 / stage-3 degrees to stage-1 reports in a live stream (no rclpy).

The detector node feeds every AxleBoxAcceleration block and every stage-1 report through a
:class:`DegreeAttacher`. For a corrugation, fastener-looseness or CA-void report it waits until
the buffered blocks cover the span the degree model reads for *all* wheelsets (the trailing
wheelset passes it about 20 m after the leading one), runs
:class:`~rail_detect.degree_estimator.DegreeEstimator` with the normal-condition reference of that
span, and returns the report updated (same ``defect_id``) with the degree, its unit, the stage
that produced it (``resnet``, or ``transfer`` when the vehicle type differs from the stage-2
model's) and the model version. The stage-1 type confidence stays in ``confidence``; the degree
model's class probability goes into the evidence as ``degree_confidence``, and the number of
start-shifted reads it averaged as ``degree_reads`` (``DegreeEstimator`` start-shift averaging).

The wheelsets the detector has judged flat (:meth:`DegreeAttacher.set_flat_wheelsets`, called by
the node) go to the estimator (``DegreeEstimator``, "A flat wheel on the running vehicle"), which
then reads with a model trained on runs with wheel flats where it has one (evidence
``degree_flat_model`` = 1), and the evidence says how the flat wheelsets were read:
``degree_flat_wheelsets_unreplaced`` (how many were read as they are), or, with the estimator's
stand-in, ``degree_flat_wheelsets_replaced`` and ``degree_wheelset_<n>_read_from`` (the
stand-in's number). A flat wheel is there all along, but the detector judges it only after some
revolutions. A degree read before is read again when the estimator would now choose another model
and the span is still in the buffer; otherwise its report is re-published with the flat
wheelsets counted as read as they are.

Where the defect starts
-----------------------
A fastener or CA report spans whole support windows (5 m by default, on a fixed mileage grid),
so the defect starts anywhere in the first window of its span, not at the span start. A degree
model trained for that (its span's ``start_jitter_m`` > 0) is given the middle of the first
window as the defect start, which puts the true start within half a window of it; a model
trained on exact starts gets the span start. Corrugation spans are located to centimetres and
are always taken as they are.
"""
from __future__ import annotations

from collections import deque
from dataclasses import dataclass, replace
from typing import Any

from rail_msgs_py.codecs import AccelerationBlock, Defect

DEGREE_TYPES = ('rail_corrugation', 'fastener_looseness', 'ca_mortar_disengagement')
#: Defect types whose stage-1 span is cut from the support windows (start known to a window).
WINDOWED_TYPES = ('fastener_looseness', 'ca_mortar_disengagement')


@dataclass
class _Pending:
    report: Defect
    span: tuple[float, float]
    defect_start_m: float


class DegreeAttacher:
    """Buffer the stream and attach degrees once a span is covered.

    Parameters
    ----------
    estimator : DegreeEstimator
    reference : TrackReference or None
        Normal-condition reference of the line (the features node's reference bag). Without one
        no degree can be estimated (the reports pass through unchanged).
    buffer_m : float
        Track (reference-point mileage) kept in the buffer, m. Stage-1 reports arrive after the
        features node and the wheelset fusion have seen the span, so the buffer must outlast
        that latency (1.5 km is about 6 MB at 300 km/h and 10 kHz).
    window_length_m : float
        Length of the stage-1 support windows, m (the detector's ``window_length_m``): see
        "Where the defect starts".
    """

    def __init__(self, estimator: Any, reference: Any | None, buffer_m: float = 1500.0,
                 window_length_m: float = 5.0) -> None:
        if not window_length_m > 0:
            raise ValueError(f"window_length_m must be > 0 m; got {window_length_m!r}")
        self.estimator = estimator
        self.reference = reference
        self.buffer_m = float(buffer_m)
        self.window_length_m = float(window_length_m)
        self.blocks: deque[AccelerationBlock] = deque()
        self.pending: dict[str, _Pending] = {}
        self.estimates: dict[str, Any] = {}
        #: Wheelset numbers (1-based) judged flat so far (:meth:`set_flat_wheelsets`).
        self.flat_wheelsets: set[int] = set()
        self._reports: dict[str, Defect] = {}   # the stage-1 report each estimate was attached to
        self._read: dict[str, _Pending] = {}     # where each estimate's span was read
        self.failures = 0
        self.last_error = ''

    def on_block(self, block: AccelerationBlock) -> list[Defect]:
        """Buffer a block; returns the reports whose degree became available."""
        if self.blocks and block.sequence != self.blocks[-1].sequence + 1:
            self.blocks.clear()  # a gap: blocks must be consecutive for the estimator
        self.blocks.append(block)
        while len(self.blocks) > 1 and \
                self.blocks[-1].mileage_m - self.blocks[1].mileage_m > self.buffer_m:
            self.blocks.popleft()
        return self._ready()

    def set_flat_wheelsets(self, flat_wheelsets: Any) -> list[Defect]:
        """Record the wheelsets (1-based) judged flat so far; returns the reports whose degree was
        read before a newly judged one, updated to count it as read as it is."""
        new = {int(w) for w in flat_wheelsets} - self.flat_wheelsets
        if not new:
            return []
        self.flat_wheelsets |= new
        for key, p in list(self.pending.items()):  # the model chosen for a waiting span may change
            try:
                self.pending[key] = self._where(p.report)
            except ValueError as exc:
                self.last_error = f'{key}: {exc}'
        out = []
        for key, est in list(self.estimates.items()):
            again = self._read_again(key, est)
            if again is None:
                as_is = tuple(sorted(set(est.unreplaced_flat_wheelsets) | new))
                self.estimates[key] = est = replace(est, unreplaced_flat_wheelsets=as_is)
            else:
                self.estimates[key] = est = again
            if key in self._reports:
                out.append(self._with_degree(self._reports[key], est))
        return out

    def _read_again(self, key: str, est: Any) -> Any | None:
        """The estimate of an earlier span with the flat wheelsets known now, when the estimator
        chooses another model for it and the span is still buffered; else None."""
        p = self._read.get(key)
        if p is None:
            return None
        flat = sorted(self.flat_wheelsets)
        try:
            model, _, _ = self.estimator.choose(p.report.defect_type, p.report.vehicle_type,
                                                self._axle_box_sides(), flat)
            if model.version == est.model_version:
                return None
            where = self._where(p.report)
            if not self._covered(where.span):
                return None
            again = self.estimator.estimate(p.report.defect_type, where.defect_start_m, list(self.blocks),
                                            self.reference, vehicle_type=p.report.vehicle_type or None,
                                            flat_wheelsets=flat)
        except ValueError as exc:
            self.last_error = f'{key}: {exc}'
            return None
        self._read[key] = where
        return again

    def _where(self, report: Defect) -> _Pending:
        """Defect start and span of the model chosen for a report with the flat wheelsets known now
        (ValueError when no model reads its defect type)."""
        start = self.defect_start_m(report)
        span = self.estimator.span_of(report.defect_type, start, report.vehicle_type, self._axle_box_sides(),
                                      sorted(self.flat_wheelsets))
        return _Pending(report, span, start)

    def on_report(self, report: Defect) -> Defect:
        """Register a stage-1 report; returns it with the degree already known, if any."""
        if report.defect_type not in DEGREE_TYPES or self.reference is None:
            return report
        known = self.estimates.get(report.defect_id)
        if known is not None:
            self._reports[report.defect_id] = report
            return self._with_degree(report, known)
        try:
            self.pending[report.defect_id] = self._where(report)
        except ValueError as exc:  # no model for this defect type
            self.last_error = str(exc)
            return report
        # the blocks may all be here already (a report that comes after the train has passed,
        # an offline run): then no later block would trigger the estimate
        for done in self._ready():
            if done.defect_id == report.defect_id:
                return done
        return report

    def _axle_box_sides(self) -> bool:
        """The buffered stream has one sensor per axle box (False before the first block)."""
        from .degree_estimator import has_axle_box_sides

        return bool(self.blocks) and has_axle_box_sides(self.blocks[-1].channels)

    def defect_start_m(self, report: Defect) -> float:
        """Defect start the degree model is given for a report, m (see "Where the defect starts")."""
        start = float(report.mileage_start_m)
        if report.defect_type in WINDOWED_TYPES and \
                self.estimator.start_jitter_of(report.defect_type, report.vehicle_type, self._axle_box_sides(),
                                               sorted(self.flat_wheelsets)) > 0:
            start += 0.5 * self.window_length_m
        return start

    def _covered(self, span: tuple[float, float]) -> bool:
        if not self.blocks:
            return False
        first, last = self.blocks[0], self.blocks[-1]
        offsets = last.wheelset_offsets_m
        end = last.mileage_m + last.speed_mps * last.samples / last.sample_rate_hz
        return first.mileage_m <= span[0] + offsets[0] and end >= span[1] + offsets[-1]

    def _ready(self) -> list[Defect]:
        out = []
        for key, p in list(self.pending.items()):
            if not self._covered(p.span):
                # a span that fell out of the buffer cannot be estimated any more
                if self.blocks and self.blocks[0].mileage_m > p.span[0] + \
                        self.blocks[0].wheelset_offsets_m[0]:
                    del self.pending[key]
                    self.failures += 1
                    self.last_error = f'{key}: span left the buffer before it was covered'
                continue
            del self.pending[key]
            try:
                est = self.estimator.estimate(p.report.defect_type, p.defect_start_m,
                                              list(self.blocks), self.reference,
                                              vehicle_type=p.report.vehicle_type or None,
                                              flat_wheelsets=sorted(self.flat_wheelsets))
            except ValueError as exc:
                self.failures += 1
                self.last_error = f'{key}: {exc}'
                continue
            self.estimates[key] = est
            self._reports[key] = p.report
            self._read[key] = p
            out.append(self._with_degree(p.report, est))
        return out

    @staticmethod
    def _with_degree(report: Defect, est: Any) -> Defect:
        unit = {'mm': 'mm', 'count': 'count', 'm': 'm'}.get(est.unit, '')
        evidence = {**report.evidence, 'degree_confidence': float(est.confidence),
                    'degree_reads': float(len(est.start_shifts_m))}
        subs, unreplaced = est.substituted_wheelsets, est.unreplaced_flat_wheelsets
        if subs:
            evidence['degree_flat_wheelsets_replaced'] = float(len(subs))
            evidence.update({f'degree_wheelset_{flat}_read_from': float(stand_in) for flat, stand_in in subs})
        if unreplaced:
            evidence['degree_flat_wheelsets_unreplaced'] = float(len(unreplaced))
        if getattr(est, 'flat_model', False):
            evidence['degree_flat_model'] = 1.0
        if getattr(est, 'transfer_declined_by', ''):
            evidence['degree_transfer_declined'] = 1.0  # the stage-3 model's recorded choice: its source reads
        return replace(report, degree=float(est.degree), degree_unit=unit, stage=est.stage,
                       model_version=est.model_version, evidence=evidence)
