"""ROS 2 node ``detector``: stage-1 defect detection from the features node's records.

Parameters
----------
model_path : str
    Stage-1 model directory ('' = the shipped defaults: the package share directory's
    ``models``, or the source tree's ``src/rail_detect/models``).
n_wheelsets : int
    Wheelsets of the vehicle (default 4).
window_length_m, hop_m, corrugation_window_length_m, corrugation_hop_m : float
    The features node's window grid (0 hop = no overlap). They must equal the configuration the
    models were trained with, else the node refuses to start.
min_confidence : float
    Fused vote fraction (or probability) a defect cell needs (default 0.6: 3 of 4 wheelsets).
max_gap_cells, min_cells : int
    Span merging: normal windows tolerated inside a span (1), windows before a report (1).
wheel_wait_m : float
    Support windows wait for the wheel-flat rule to judge every wheelset past them, at most
    this far (m, default 250; 0 = no wait). See ``DetectorConfig.wheel_wait_m``.
vehicle_background_cells : int, vehicle_background_fraction : float
    A wheelset that votes one support-defect class in at least this fraction (default 0.6) of
    its last this many decided cells (default 20, 100 m; 0 = off) where the other wheelsets
    vote normal reads its vehicle (a flat wheel's bogie partner): those votes count as
    normal. See ``rail_detect.vehicle_background``; the ``vehicle`` diagnostics warn and
    name such wheelsets.
degree_model_path : str
    Directory of the stage-2 / stage-3 degree models ('' = the shipped ones; 'none' = no degree).
reference_bag : str
    Normal-condition reference bag of the line (as the features node's); the degree models
    need it. '' = no degree estimation.
degree_buffer_m : float
    Track of raw accelerations kept for the degree models (m, default 1500).
degree_stage2_vehicles : str
    Comma-separated vehicle types whose stage-2 (labelled) models are used; other vehicle
    types get their stage-3 (MFMM-adapted) model. '' = every shipped stage-2 model.
degree_start_shifts_m : str
    Comma-separated start shifts (m) whose readings a degree model trained for an uncertain start
    averages, e.g. '-0.5,-0.25,0,0.25,0.5'; '0' or '' = one read (the default,
    ``rail_detect.degree_estimator.DEFAULT_START_SHIFTS_M``).
degree_flat_stand_in : bool
    Read a wheelset the wheel-flat rule judged flat from the nearest healthy wheelset (same
    bogie first) in the degree inputs (default false: with the shipped models that read fewer
    degrees right; ``rail_detect.degree_estimator``, "A flat wheel on the running vehicle").
    Either way a degree read on a vehicle with a flat wheelset says so in the report's evidence.
    Not applied to a model trained with wheel flats.
degree_flat_models : bool
    On a vehicle with a wheelset judged flat, read the degree with a model trained on runs with
    wheel flats where the model directory has one (default true; the shipped ``*_wheel_flat.pt``
    fastener models). A vehicle without a flat wheelset never uses them. The report's evidence
    carries ``degree_flat_model`` = 1 when one was used.
degree_transfer_choices : bool
    Honour a stage-3 model's recorded adapt-or-not choice (default true): where ``railmon train
    stage3`` found, by deep embedded validation without target labels, that the source stage-2
    model reads the target vehicle better than its adaptation, that vehicle is read by the source
    model, and the report's evidence carries ``degree_transfer_declined`` = 1.
input_queue_depth : int
    History depth of the input subscriptions (default 200, ``rail_msgs_py.qos.DATA_DEPTH``):
    records that arrive while the node is busy wait there, and beyond it the oldest are lost.
    Holes this leaves in a wheelset's window grid are counted in the ``input`` diagnostics. An
    offline run (``railmon demo --rate 0``) sets it to the whole run.

Subscribes ``/rail/features/track`` (TrackFeatures), ``/rail/features/wheel_revolution``
(WheelRevolutionFeatures) and, for the degree models, ``/rail/axlebox/acceleration``; publishes ``/rail/defects`` (DefectReport, reliable + transient
local: a late subscriber gets the reports) and ``/diagnostics`` (REP-107: one status per defect
class, OK / WARN (level 1-2) / ERROR (level 3) with the latest mileage, plus the input status).
One physical defect is one report; an update re-publishes the same ``defect_id``. At shutdown
the open spans are decided and published.
"""
from __future__ import annotations

import math
import sys
from typing import Any

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node

from rail_msgs.msg import DefectReport, TrackFeatures, WheelRevolutionFeatures
from rail_msgs_py import diagnostics as diag
from rail_msgs_py import qos, topics
from rail_msgs_py.codecs import (defect_to_msg, track_features_from_msg,
                                 wheel_revolutions_from_msg)


def _level_to_diag(level: int) -> int:
    return diag.OK if level == 0 else diag.ERROR if level >= 3 else diag.WARN


class DetectorNode(Node):
    """Thin adapter over :class:`rail_detect.detector.StreamingDetector`."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__('detector', **kwargs)
        self.declare_parameter('model_path', '')
        self.declare_parameter('n_wheelsets', 4)
        self.declare_parameter('window_length_m', 5.0)
        self.declare_parameter('hop_m', 0.0)
        self.declare_parameter('corrugation_window_length_m', 20.0)
        self.declare_parameter('corrugation_hop_m', 0.0)
        self.declare_parameter('min_confidence', 0.6)
        self.declare_parameter('max_gap_cells', 1)
        self.declare_parameter('min_cells', 1)
        self.declare_parameter('wheel_wait_m', 250.0)
        self.declare_parameter('vehicle_background_cells', 20)
        self.declare_parameter('vehicle_background_fraction', 0.6)
        self.declare_parameter('degree_model_path', '')
        self.declare_parameter('reference_bag', '')
        self.declare_parameter('degree_buffer_m', 1500.0)
        self.declare_parameter('degree_stage2_vehicles', '')
        self.declare_parameter('degree_start_shifts_m', '')
        self.declare_parameter('degree_flat_stand_in', False)
        self.declare_parameter('degree_flat_models', True)
        self.declare_parameter('degree_transfer_choices', True)
        self.declare_parameter('input_queue_depth', qos.DATA_DEPTH)
        from rail_detect.detector import DetectorConfig, StreamingDetector
        from rail_detect.stage1_model import Stage1Models, default_model_dir

        path = self.get_parameter('model_path').value or str(default_model_dir())
        win = float(self.get_parameter('window_length_m').value)
        hop = float(self.get_parameter('hop_m').value) or win
        cwin = float(self.get_parameter('corrugation_window_length_m').value)
        chop = float(self.get_parameter('corrugation_hop_m').value) or cwin
        expected = self._expected_feature_config(win, hop, cwin, chop)
        self.models = Stage1Models.load(path, expected)  # ModelFileError: refused at start
        self.config = DetectorConfig(
            n_wheelsets=int(self.get_parameter('n_wheelsets').value), support_hop_m=hop,
            corrugation_hop_m=chop, min_confidence=float(self.get_parameter('min_confidence').value),
            max_gap_cells=int(self.get_parameter('max_gap_cells').value),
            min_cells=int(self.get_parameter('min_cells').value),
            wheel_wait_m=float(self.get_parameter('wheel_wait_m').value),
            vehicle_background_cells=int(self.get_parameter('vehicle_background_cells').value),
            vehicle_background_fraction=float(self.get_parameter('vehicle_background_fraction').value))
        self.detector = StreamingDetector(self.models, self.config)
        self.degrees = self._degree_attacher()
        if self.degrees is not None:  # the running vehicle's gain for stage 1's depth estimate
            self.detector.corrugation_gains = self.degrees.estimator.corrugation_gains()
        depth = int(self.get_parameter('input_queue_depth').value)
        if depth < 1:
            raise ValueError(f"parameter 'input_queue_depth': must be >= 1, got {depth}")
        self.input_queue_depth = depth
        from dataclasses import replace
        data_qos = replace(qos.DATA, depth=depth).to_rclpy()
        self.pub = self.create_publisher(DefectReport, topics.DEFECTS, qos.LATCHED.to_rclpy())
        self.create_subscription(TrackFeatures, topics.TRACK_FEATURES, self._on_track,
                                 data_qos)
        self.create_subscription(WheelRevolutionFeatures, topics.WHEEL_REVOLUTION_FEATURES,
                                 self._on_wheel, data_qos)
        if self.degrees is not None:
            from rail_msgs.msg import AxleBoxAcceleration
            self.create_subscription(AxleBoxAcceleration, topics.ACCELERATION, self._on_block,
                                     data_qos)
        self.published = 0
        self.bad_messages = 0
        self.updater = diag.Updater(self, hardware_id=f'rail_detect {self.models.version}')
        from rail_detect.detector import DEFECT_CLASSES
        for name in DEFECT_CLASSES:
            self.updater.add(name, self._class_task(name))
        self.updater.add('input', self._input_task)
        self.updater.add('vehicle', self._vehicle_task)
        self.updater.add('degree', self._degree_task)
        self.get_logger().info(f'models {self.models.version} from {self.models.path}; '
                               f'{self.config.n_wheelsets} wheelsets')

    def _degree_attacher(self) -> Any:
        path = str(self.get_parameter('degree_model_path').value)
        bag = str(self.get_parameter('reference_bag').value)
        if path == 'none':
            return None
        from rail_detect.degree_attacher import DegreeAttacher
        from rail_detect.degree_estimator import DegreeEstimator
        vehicles = [v.strip() for v in
                    str(self.get_parameter('degree_stage2_vehicles').value).split(',')
                    if v.strip()]
        shifts_text = str(self.get_parameter('degree_start_shifts_m').value).strip()
        try:
            shifts = [float(v) for v in shifts_text.split(',')] if shifts_text else None
        except ValueError:
            raise ValueError("degree_start_shifts_m must be '' or comma-separated shifts in m "
                             f"(e.g. '-0.5,0,0.5'); got {shifts_text!r}") from None
        stand_in = self.get_parameter('degree_flat_stand_in').value
        if not isinstance(stand_in, bool):
            raise ValueError(f"degree_flat_stand_in must be true or false; got {stand_in!r}")
        flat_models = self.get_parameter('degree_flat_models').value
        if not isinstance(flat_models, bool):
            raise ValueError(f"degree_flat_models must be true or false; got {flat_models!r}")
        choices = self.get_parameter('degree_transfer_choices').value
        if not isinstance(choices, bool):
            raise ValueError(f"degree_transfer_choices must be true or false; got {choices!r}")
        estimator = DegreeEstimator.from_directory(  # refused at start if bad
            path or None, stage2_vehicles=vehicles or None, start_shifts_m=shifts,
            flat_stand_in=stand_in, flat_models=flat_models, transfer_choices=choices)
        reference = None
        if bag:
            from rail_features.reference import reference_from_bag
            reference = reference_from_bag(bag)
        else:
            self.get_logger().warning('no reference_bag: defect degrees are not estimated')
        self.get_logger().info(f'{len(estimator.models)} degree models')
        return DegreeAttacher(estimator, reference,
                              float(self.get_parameter('degree_buffer_m').value),
                              window_length_m=float(self.get_parameter('window_length_m').value))

    @staticmethod
    def _expected_feature_config(win: float, hop: float, cwin: float, chop: float
                                 ) -> dict[str, Any]:
        from dataclasses import replace

        from rail_detect.training_data import feature_config_dict
        from rail_features.pipeline import FeatureConfig
        base = FeatureConfig()
        cfg = replace(base, window_length_m=win, hop_m=None if hop == win else hop,
                      corrugation_window_length_m=cwin,
                      corrugation_hop_m=None if chop == cwin else chop)
        return feature_config_dict(cfg)

    # -- callbacks -----------------------------------------------------------------------
    def _publish(self, defects: list[Any]) -> None:
        if self.degrees is not None:
            updates = self.degrees.set_flat_wheelsets(self.detector.flat_wheelsets)
            defects = [self.degrees.on_report(d) for d in defects] + updates
        self._send(defects)

    def _send(self, defects: list[Any]) -> None:
        for d in defects:
            self.pub.publish(defect_to_msg(d))
            self.published += 1
            self.get_logger().info(
                f'{d.defect_id}: {d.defect_type} L{d.severity_level} '
                f'{d.mileage_start_m:.1f}-{d.mileage_end_m:.1f} m conf {d.confidence:.2f}')

    def _on_block(self, msg: Any) -> None:
        from rail_msgs_py.codecs import acceleration_from_msg
        try:
            block = acceleration_from_msg(msg)
        except ValueError as exc:
            self.bad_messages += 1
            self.get_logger().warning(f'AxleBoxAcceleration message refused: {exc}')
            return
        self._send(self.degrees.on_block(block))

    def _on_track(self, msg: Any) -> None:
        try:
            vec = track_features_from_msg(msg)
        except ValueError as exc:
            self.bad_messages += 1
            self.get_logger().warning(f'TrackFeatures message refused: {exc}')
            return
        self._publish(self.detector.on_track_features(vec))

    def _on_wheel(self, msg: Any) -> None:
        try:
            rev = wheel_revolutions_from_msg(msg)
        except ValueError as exc:
            self.bad_messages += 1
            self.get_logger().warning(f'WheelRevolutionFeatures message refused: {exc}')
            return
        self._publish(self.detector.on_wheel_revolutions(rev))

    def finish(self) -> None:
        """Decide the open spans and publish them (end of the run)."""
        self._publish(self.detector.flush())

    # -- diagnostics ---------------------------------------------------------------------
    def _class_task(self, name: str):
        def task(status: diag.Status) -> diag.Status:
            st = self.detector.status[name]
            status.summary(_level_to_diag(st.level), st.message)
            status.add('reports', st.reports)
            status.add('max_level', st.level)
            status.add('defect_mileage_m', '' if math.isnan(st.mileage_m)
                       else f'{st.mileage_m:.1f}')
            status.add('latest_mileage_m', '' if math.isnan(self.detector.latest_mileage_m)
                       else f'{self.detector.latest_mileage_m:.1f}')
            return status
        return task

    def _degree_task(self, status: diag.Status) -> diag.Status:
        att = self.degrees
        if att is None:
            return status.summary(diag.OK, 'degree models disabled')
        if att.reference is None:
            status.summary(diag.WARN, 'no reference bag: degrees not estimated')
        elif att.failures:
            status.summary(diag.WARN, f'{att.failures} degree estimate(s) failed; last: '
                                      f'{att.last_error}')
        else:
            status.summary(diag.OK, 'estimating degrees')
        status.add('estimated', len(att.estimates))
        status.add('pending', len(att.pending))
        return status

    def _vehicle_task(self, status: diag.Status) -> diag.Status:
        """Wheelsets whose support windows read their own vehicle (``vehicle_background``): a
        vehicle-side fault such as a flat wheel's bogie partner, worth a look at the vehicle."""
        det = self.detector
        bg = det.vehicle_background
        if bg:
            status.summary(diag.WARN, '; '.join(
                f'wheelset {w} reads its vehicle: {c} where the other wheelsets read normal '
                '(its votes for it count as normal)' for w, c in bg.items()))
        else:
            status.summary(diag.OK, 'every wheelset reads the track')
        status.add('vehicle_background', ', '.join(f'wheelset {w}: {c}' for w, c in bg.items()))
        status.add('background_windows', det.background_windows)
        status.add('flat_wheelsets', ', '.join(str(w) for w in sorted(det.flat_wheelsets)))
        return status

    def _input_task(self, status: diag.Status) -> diag.Status:
        det = self.detector
        if det.windows_rejected or self.bad_messages:
            status.summary(diag.WARN, f'{det.windows_rejected + self.bad_messages} input(s) '
                                      f'refused; last: {det.last_error}')
        elif det.windows_missing:
            status.summary(diag.WARN, f'{det.windows_missing} feature window(s) missing (lost '
                                      'upstream or beyond input_queue_depth '
                                      f'{self.input_queue_depth}); last: {det.last_error}')
        elif not any(det.windows_seen.values()):
            status.summary(diag.OK, 'waiting for features')
        else:
            status.summary(diag.OK, 'detecting')
        for k, v in det.windows_seen.items():
            status.add(f'{k}_records', v)
        status.add('windows_missing', det.windows_missing)
        status.add('windows_rejected', det.windows_rejected)
        status.add('bad_messages', self.bad_messages)
        status.add('reports_published', self.published)
        status.add('latest_mileage_m', '' if math.isnan(det.latest_mileage_m)
                   else f'{det.latest_mileage_m:.1f}')
        return status


def main(args: list[str] | None = None) -> int:
    rclpy.init(args=args)
    node = None
    rc = 0
    try:
        node = DetectorNode()
        # once /clock stops (end of a run or a replay) the diagnostics go on in wall time, so
        # the counts of the last inputs taken in are published
        from rclpy.executors import SingleThreadedExecutor
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        while rclpy.ok():
            executor.spin_once(timeout_sec=0.2)
            node.updater.update_if_clock_stopped()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (ValueError, FileNotFoundError) as exc:  # ModelFileError is a ValueError
        print(f'[detector] error: {exc}', file=sys.stderr)
        rc = 1
    finally:
        if node is not None:
            try:
                if rclpy.ok():
                    node.finish()
            except Exception as exc:  # noqa: BLE001 - shutdown must not hide the exit
                print(f'[detector] could not publish the final reports: {exc}', file=sys.stderr)
            node.destroy_node()
        rclpy.try_shutdown()
    return rc


if __name__ == '__main__':
    sys.exit(main())
