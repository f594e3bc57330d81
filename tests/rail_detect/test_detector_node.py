"""The detector node turns a feature stream into the expected DefectReports (one per defect,
transient local), publishes per-class diagnostics, and refuses a missing or mismatched model."""
from __future__ import annotations

import time

import numpy as np
import pytest

from stage1_helpers import pass_over, synthetic_models

pytestmark = pytest.mark.ros


@pytest.fixture(scope='module')
def model_dir(tmp_path_factory):
    d = tmp_path_factory.mktemp('models') / 'stage1'
    synthetic_models().save(d)
    return d


@pytest.fixture()
def ros():
    rclpy = pytest.importorskip('rclpy')
    rclpy.init()
    yield rclpy
    rclpy.try_shutdown()


def _spin(executor, until, timeout=20.0):
    end = time.monotonic() + timeout
    while time.monotonic() < end and not until():
        executor.spin_once(timeout_sec=0.05)


def test_feature_stream_becomes_reports_and_diagnostics(ros, model_dir):
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter

    from rail_detect.detector_node import DetectorNode
    from rail_msgs.msg import DefectReport, TrackFeatures
    from rail_msgs_py import qos, topics
    from rail_msgs_py.codecs import defect_from_msg, track_features_to_msg

    # no wheel revolutions in this stream: support windows need not wait for the wheel rule
    det = DetectorNode(parameter_overrides=[Parameter('model_path', value=str(model_dir)),
                                            Parameter('wheel_wait_m', value=0.0)])
    src = ros.create_node('feature_source')
    pub = src.create_publisher(TrackFeatures, topics.TRACK_FEATURES, qos.DATA.to_rclpy())
    ex = SingleThreadedExecutor()
    ex.add_node(det)
    ex.add_node(src)
    _spin(ex, lambda: pub.get_subscription_count() > 0, 10.0)
    rng = np.random.default_rng(0)
    records = pass_over({3: 'ca_mortar_disengagement', 4: 'ca_mortar_disengagement',
                         10: 'fastener_looseness'}, 'fea2', 30, 5.0, rng)  # past the horizon
    for r in records:
        pub.publish(track_features_to_msg(r))
        ex.spin_once(timeout_sec=0.01)
    _spin(ex, lambda: det.detector.windows_seen['fea2'] >= len(records))
    # a late subscriber still gets the reports (reliable, transient local)
    sink = ros.create_node('report_sink')
    got, diags = [], []
    sink.create_subscription(DefectReport, topics.DEFECTS,
                             lambda m: got.append(defect_from_msg(m)), qos.LATCHED.to_rclpy())
    sink.create_subscription(DiagnosticArray, topics.DIAGNOSTICS, diags.append,
                             qos.DIAGNOSTICS.to_rclpy())
    ex.add_node(sink)
    _spin(ex, lambda: len({d.defect_id for d in got}) >= 2 and len(diags) > 1)
    latest = {d.defect_id: d for d in got}
    spans = sorted((d.defect_type, d.mileage_start_m, d.mileage_end_m) for d in latest.values())
    assert spans == [('ca_mortar_disengagement', 1015.0, 1025.0),
                     ('fastener_looseness', 1050.0, 1055.0)]
    names = {s.name: s for a in diags for s in a.status}
    ca = names['detector: ca_mortar_disengagement']
    assert ca.level == b'\x01'  # level 1 defect: WARN
    assert dict((kv.key, kv.value) for kv in ca.values)['reports'] == '1'
    assert names['detector: rail_corrugation'].level == b'\x00'
    for n in (det, src, sink):
        n.destroy_node()


def test_missing_model_is_an_error_at_start(ros, tmp_path):
    from rclpy.parameter import Parameter

    from rail_detect.detector_node import DetectorNode
    from rail_detect.model_store import ModelFileError
    with pytest.raises(ModelFileError, match='does not exist'):
        DetectorNode(parameter_overrides=[Parameter('model_path', value=str(tmp_path / 'none'))])


def test_window_grid_other_than_the_models_is_refused(ros, model_dir):
    from rclpy.parameter import Parameter

    from rail_detect.detector_node import DetectorNode
    from rail_detect.model_store import ModelFileError
    with pytest.raises(ModelFileError, match='window_length_m'):
        DetectorNode(parameter_overrides=[Parameter('model_path', value=str(model_dir)),
                                          Parameter('window_length_m', value=4.0)])


def test_degree_start_shifts_come_from_the_parameter_and_bad_ones_are_refused(ros, model_dir):
    from rclpy.parameter import Parameter

    from rail_detect.degree_estimator import DEFAULT_START_SHIFTS_M
    from rail_detect.detector_node import DetectorNode

    det = DetectorNode(parameter_overrides=[Parameter('model_path', value=str(model_dir))])
    assert det.degrees.estimator.start_shifts_m == DEFAULT_START_SHIFTS_M
    det.destroy_node()
    det = DetectorNode(parameter_overrides=[Parameter('model_path', value=str(model_dir)),
                                            Parameter('degree_start_shifts_m', value='-0.25, 0, 0.25')])
    assert set(det.degrees.estimator.start_shifts_m.values()) == {(-0.25, 0.0, 0.25)}
    det.destroy_node()
    with pytest.raises(ValueError, match="degree_start_shifts_m must be .* got '0.5 m'"):
        DetectorNode(parameter_overrides=[Parameter('model_path', value=str(model_dir)),
                                          Parameter('degree_start_shifts_m', value='0.5 m')])


def test_the_flat_wheelset_stand_in_is_off_unless_the_parameter_turns_it_on(ros, model_dir):
    from rclpy.parameter import Parameter

    from rail_detect.detector_node import DetectorNode

    det = DetectorNode(parameter_overrides=[Parameter('model_path', value=str(model_dir))])
    assert det.degrees.estimator.flat_stand_in is False
    assert det.degrees.estimator.flat_models is True   # flat-trained models on a vehicle judged flat
    det.destroy_node()
    det = DetectorNode(parameter_overrides=[Parameter('model_path', value=str(model_dir)),
                                            Parameter('degree_flat_stand_in', value=True),
                                            Parameter('degree_flat_models', value=False)])
    assert det.degrees.estimator.flat_stand_in is True and det.degrees.estimator.flat_models is False
    det.destroy_node()
    from rclpy.exceptions import InvalidParameterTypeException

    with pytest.raises(InvalidParameterTypeException, match="degree_flat_models"):   # rclpy checks the type
        DetectorNode(parameter_overrides=[Parameter('model_path', value=str(model_dir)),
                                          Parameter('degree_flat_models', value='yes')])



def test_the_stage3_files_recorded_choices_are_honoured_unless_the_parameter_turns_them_off(ros, model_dir):
    from rclpy.exceptions import InvalidParameterTypeException
    from rclpy.parameter import Parameter

    from rail_detect.detector_node import DetectorNode

    det = DetectorNode(parameter_overrides=[Parameter('model_path', value=str(model_dir))])
    assert det.degrees.estimator.transfer_choices is True
    det.destroy_node()
    det = DetectorNode(parameter_overrides=[Parameter('model_path', value=str(model_dir)),
                                            Parameter('degree_transfer_choices', value=False)])
    assert det.degrees.estimator.transfer_choices is False
    det.destroy_node()
    with pytest.raises(InvalidParameterTypeException, match="degree_transfer_choices"):
        DetectorNode(parameter_overrides=[Parameter('model_path', value=str(model_dir)),
                                          Parameter('degree_transfer_choices', value='no')])


def test_a_wheelset_reading_its_vehicle_is_a_vehicle_warning(ros, model_dir):
    """Wheelset 4 votes CA in every cell, the others normal (a flat wheel's bogie partner): the
    node's `vehicle` diagnostics warn and name it; with the background off they stay OK."""
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter

    from rail_detect.detector_node import DetectorNode
    from rail_msgs.msg import TrackFeatures
    from rail_msgs_py import qos, topics
    from rail_msgs_py.codecs import track_features_to_msg

    from stage1_helpers import fea2

    rng = np.random.default_rng(3)
    records = pass_over({}, 'fea2', 40, 5.0, rng)
    for r in records:
        if r.wheelset == 4:
            r.values[:] = fea2('ca_mortar_disengagement', rng)
    for cells, level, words in ((20, b'\x01', 'wheelset 4 reads its vehicle: ca_mortar_disengagement'),
                                (0, b'\x00', 'every wheelset reads the track')):
        det = DetectorNode(parameter_overrides=[Parameter('model_path', value=str(model_dir)),
                                                Parameter('wheel_wait_m', value=0.0),
                                                Parameter('vehicle_background_cells', value=cells)])
        src = ros.create_node('feature_source')
        pub = src.create_publisher(TrackFeatures, topics.TRACK_FEATURES, qos.DATA.to_rclpy())
        diags = []
        src.create_subscription(DiagnosticArray, topics.DIAGNOSTICS, diags.append, qos.DIAGNOSTICS.to_rclpy())
        ex = SingleThreadedExecutor()
        ex.add_node(det)
        ex.add_node(src)
        _spin(ex, lambda: pub.get_subscription_count() > 0, 10.0)
        for r in records:
            pub.publish(track_features_to_msg(r))
            ex.spin_once(timeout_sec=0.01)
        _spin(ex, lambda: det.detector.windows_seen['fea2'] >= len(records))
        n = len(diags)
        _spin(ex, lambda: len(diags) > n + 1)
        vehicle = [s for a in diags[n:] for s in a.status if s.name == 'detector: vehicle'][-1]
        assert vehicle.level == level and words in vehicle.message, vehicle.message
        for node in (det, src):
            node.destroy_node()
