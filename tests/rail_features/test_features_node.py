"""The features node end to end: blocks published from this process come back as named
TrackFeatures and WheelRevolutionFeatures; a NaN block shows as rejected in /diagnostics while
the node keeps running; Ctrl-C flushes and exits 0."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

pytestmark = pytest.mark.ros

FS = 5000.0
SPEED = 50.0
OFFSETS = (0.0, 2.5)
CHANNELS = ('wheelset_1/vertical', 'wheelset_1/lateral', 'wheelset_2/vertical',
            'wheelset_2/lateral')
N_BLOCKS = 16
SIZE = 500
NAN_SEQUENCE = 8


def _block(seq: int, rng: np.random.Generator, nan: bool = False, healthy: bool = False):
    from rail_msgs_py.codecs import AccelerationBlock
    t = (seq * SIZE + np.arange(SIZE)) / FS
    data = 0.5 * rng.standard_normal((4, SIZE))
    if not healthy:
        data[0] += 2.0 * np.sin(2 * np.pi * SPEED / 0.13 * t)
        data[2] += 2.0 * np.sin(2 * np.pi * SPEED / 0.13 * t)
    if nan:
        data[1, 5] = np.nan
    return AccelerationBlock(data=data.astype(np.float32), channels=CHANNELS, sample_rate_hz=FS,
                             mileage_m=2000.0 + SPEED * seq * SIZE / FS, speed_mps=SPEED,
                             wheelset_offsets_m=OFFSETS, sequence=seq + 10,
                             stamp_ns=1_700_000_000 * 10**9 + (seq + 10) * SIZE * 200_000,
                             vehicle_id='TEST-1', vehicle_type='CRH3')


def _run_node(extra_args: list[str]) -> dict:
    rclpy = pytest.importorskip('rclpy')
    from diagnostic_msgs.msg import DiagnosticArray

    from rail_msgs.msg import AxleBoxAcceleration, TrackFeatures, WheelRevolutionFeatures
    from rail_msgs_py import qos, topics
    from rail_msgs_py.codecs import (acceleration_to_msg, track_features_from_msg,
                                     wheel_revolutions_from_msg)

    proc = subprocess.Popen(
        [sys.executable, '-m', 'rail_bringup.cli.main', 'run', 'rail_features', 'features',
         '--ros-args', '-p', 'revolution_record_m:=20.0', '-p', 'wheel_radius_m:=0.46',
         '-p', 'diagnostic_updater.period:=0.2', *extra_args],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, start_new_session=True)
    rclpy.init()
    node = rclpy.create_node('features_test_driver')
    track, wheel, diags = [], [], []
    node.create_subscription(TrackFeatures, topics.TRACK_FEATURES,
                             lambda m: track.append(track_features_from_msg(m)),
                             qos.DATA.to_rclpy())
    node.create_subscription(WheelRevolutionFeatures, topics.WHEEL_REVOLUTION_FEATURES,
                             lambda m: wheel.append(wheel_revolutions_from_msg(m)),
                             qos.DATA.to_rclpy())
    node.create_subscription(DiagnosticArray, topics.DIAGNOSTICS, diags.append,
                             qos.DIAGNOSTICS.to_rclpy())
    pub = node.create_publisher(AxleBoxAcceleration, topics.ACCELERATION, qos.DATA.to_rclpy())
    deadline = time.monotonic() + 120
    while (pub.get_subscription_count() == 0 or node.count_publishers(topics.TRACK_FEATURES) == 0) \
            and time.monotonic() < deadline and proc.poll() is None:
        rclpy.spin_once(node, timeout_sec=0.1)
    rng = np.random.default_rng(0)
    for seq in range(N_BLOCKS):
        pub.publish(acceleration_to_msg(_block(seq, rng, nan=seq == NAN_SEQUENCE), 'rclpy'))
        rclpy.spin_once(node, timeout_sec=0.02)
    # wait until the last windows (wheelset 2 ends at 2077.5 m) have come back
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and proc.poll() is None:
        rclpy.spin_once(node, timeout_sec=0.1)
        if any(v.mileage_start_m >= 2070.0 and v.wheelset == 2 for v in track) and any(
                _value(a, 'blocks_processed') == str(N_BLOCKS - 1) for a in diags[-3:]):
            break
    alive_after_data = proc.poll() is None
    os.killpg(proc.pid, signal.SIGINT)  # Ctrl-C reaches the whole process group
    try:
        rc = proc.wait(timeout=60)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
        rc = None
    for _ in range(20):
        rclpy.spin_once(node, timeout_sec=0.05)
    log = proc.stdout.read().decode() if proc.stdout else ''
    node.destroy_node()
    rclpy.try_shutdown()
    return {'rc': rc, 'log': log, 'track': track, 'wheel': wheel, 'diags': diags,
            'alive': alive_after_data}


@pytest.fixture(scope='module')
def session():
    return _run_node([])


@pytest.fixture(scope='module')
def session_with_reference(tmp_path_factory):
    pytest.importorskip('rclpy')
    from rosbags.rosbag2 import StoragePlugin, Writer

    from rail_msgs_py import topics
    from rail_msgs_py.codecs import acceleration_to_msg
    from rail_msgs_py.typestore import rail_typestore
    bag = tmp_path_factory.mktemp('ref') / 'healthy_run'
    store = rail_typestore()
    msgtype = 'rail_msgs/msg/AxleBoxAcceleration'
    rng = np.random.default_rng(42)  # another run over the same track, without the tone
    with Writer(bag, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        conn = writer.add_connection(topics.ACCELERATION, msgtype, typestore=store)
        for seq in range(-2, N_BLOCKS + 2):  # covers the track of every wheelset
            b = _block(seq, rng, healthy=True)
            writer.write(conn, b.stamp_ns, store.serialize_cdr(acceleration_to_msg(b, 'rosbags'),
                                                                msgtype))
    return _run_node(['-p', f'reference_bag:={bag}', '-p', 'feature_sets:=[fea2,indices]'])


def _value(array, key: str) -> str | None:
    for status in array.status:
        if status.name == 'features: pipeline':
            for kv in status.values:
                if kv.key == key:
                    return kv.value
    return None


def _status(array):
    for status in array.status:
        if status.name == 'features: pipeline':
            return status
    return None


def test_track_features_come_back_named(session):
    from rail_features.corrugation import FEA1_NAMES
    track = session['track']
    assert session['alive'], session['log'][-3000:]
    fea1 = [v for v in track if v.feature_set == 'fea1']
    assert fea1 and all(v.names == FEA1_NAMES for v in fea1)
    assert {v.wheelset for v in fea1} == {1, 2}
    for v in fea1:
        assert v.as_dict()['wavelength_m'] == pytest.approx(0.13, rel=0.01)
        # full windows, and at shutdown the last one if it covers >= 90 % of its 20 m
        assert v.vehicle_id == 'TEST-1' and 18.0 <= v.mileage_end_m - v.mileage_start_m <= 20.0
        assert v.mileage_start_m % 20.0 == 0.0
    indices = [v for v in track if v.feature_set == 'indices' and 'rms_vertical_mps2' in v.names]
    assert len(indices) >= 2 * 10
    assert not [v for v in track if v.feature_set == 'fea2']  # no reference given


def test_windows_continue_after_the_rejected_block(session):
    track = session['track']
    hole = (2000.0 + SPEED * NAN_SEQUENCE * SIZE / FS,
            2000.0 + SPEED * (NAN_SEQUENCE + 1) * SIZE / FS)
    spans = [(v.mileage_start_m, v.mileage_end_m) for v in track
             if v.wheelset == 1 and 'rms_vertical_mps2' in v.names]
    assert any(s >= hole[1] for s, _ in spans)           # the node kept going
    assert not [s for s, e in spans if s < hole[1] and e > hole[0]]  # nothing over the hole


def test_nan_block_is_reported_as_rejected_in_diagnostics(session):
    diags = [a for a in session['diags'] if _status(a) is not None]
    assert diags
    last = diags[-1]
    assert _value(last, 'blocks_rejected') == '1'
    assert 'non_finite' in _value(last, 'last_rejection')
    assert _value(last, 'blocks_processed') == str(N_BLOCKS - 1)
    assert _value(last, 'blocks_dropped') == '0'
    assert float(_value(last, 'queue_lag_s')) >= 0.0
    assert _status(last).level == bytes([1])  # WARN: a block was rejected
    assert 'rejected' in _status(last).message


def test_diagnostics_say_where_the_stream_began_and_that_nothing_was_lost(session):
    # the blocks of this stream are numbered from 10 (a node that joins a running stream);
    # every one arrived, so the middleware reports none lost and the status is WARN only
    # for the NaN block
    last = [a for a in session['diags'] if _status(a) is not None][-1]
    assert _value(last, 'first_sequence') == '10'
    assert _value(last, 'messages_lost') == '0'
    assert _value(last, 'blocks_received') == str(N_BLOCKS)
    assert 'lost' not in _status(last).message


def test_wheel_revolutions_are_published_per_wheel(session):
    wheel = session['wheel']
    assert {(w.wheelset, w.side) for w in wheel} == {(1, ''), (2, '')}  # unsided channels: side unknown
    for w in wheel:
        assert w.rms.size == w.mileage_m.size > 3 and w.revolution_period_s > 0


def test_ctrl_c_flushes_and_exits_cleanly(session):
    assert session['rc'] == 0, session['log'][-3000:]
    assert 'shutdown:' in session['log'] and '1 rejected' in session['log']


def test_with_a_reference_bag_fea2_is_published_where_the_reference_covers(session_with_reference):
    from rail_features.support_indices import FEA2_NAMES
    ses = session_with_reference
    assert ses['rc'] == 0, ses['log'][-3000:]
    assert 'reference' in ses['log'] and 'precomputed' in ses['log']
    fea2 = [v for v in ses['track'] if v.feature_set == 'fea2']
    assert len(fea2) >= 2 * 10 and all(v.names == FEA2_NAMES for v in fea2)
    assert not [v for v in ses['track'] if v.feature_set == 'fea1']  # not enabled
    for v in ses['track']:
        if v.feature_set == 'indices' and 'VDI' in v.names:
            d = v.as_dict()
            # the measured vertical carries a tone the reference lacks; lateral is alike
            assert d['VDI'] > 10 * d['LDI'] > 0


def test_ctrl_c_works_with_sim_time_and_no_clock():
    pytest.importorskip('rclpy')
    proc = subprocess.Popen(
        [sys.executable, '-m', 'rail_bringup.cli.main', 'run', 'rail_features', 'features',
         '--ros-args', '-p', 'use_sim_time:=true'],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, start_new_session=True)
    deadline = time.monotonic() + 60
    seen = b''
    while b'features: sets' not in seen and time.monotonic() < deadline and proc.poll() is None:
        seen += proc.stdout.read1(4096)
    time.sleep(1.0)  # the line is logged at the end of the constructor; let it return
    os.killpg(proc.pid, signal.SIGINT)
    try:
        rc = proc.wait(timeout=20)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
        rc = None
    log = (seen + proc.stdout.read()).decode()
    assert rc == 0, log[-2000:]
    assert 'shutdown: 0 blocks processed' in log


def test_bad_parameter_is_one_clear_error():
    proc = subprocess.run(
        [sys.executable, '-m', 'rail_bringup.cli.main', 'run', 'rail_features', 'features',
         '--ros-args', '-p', 'feature_sets:=[fea1,fea9]'],
        capture_output=True, text=True, timeout=120)
    assert proc.returncode != 0
    assert 'feature_sets' in proc.stderr + proc.stdout and 'fea9' in proc.stderr + proc.stdout


def test_falling_behind_drops_blocks_and_says_so():
    rclpy = pytest.importorskip('rclpy')
    from diagnostic_msgs.msg import DiagnosticArray

    from rail_msgs.msg import AxleBoxAcceleration
    from rail_msgs_py import qos, topics
    from rail_msgs_py.codecs import AccelerationBlock, acceleration_to_msg

    proc = subprocess.Popen(
        [sys.executable, '-m', 'rail_bringup.cli.main', 'run', 'rail_features', 'features',
         '--ros-args', '-p', 'queue_size:=2', '-p', 'diagnostic_updater.period:=0.2'],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, start_new_session=True)
    rclpy.init()
    node = rclpy.create_node('features_flood_driver')
    diags = []
    node.create_subscription(DiagnosticArray, topics.DIAGNOSTICS, diags.append,
                             qos.DIAGNOSTICS.to_rclpy())
    pub = node.create_publisher(AxleBoxAcceleration, topics.ACCELERATION, qos.DATA.to_rclpy())
    try:
        deadline = time.monotonic() + 120
        while pub.get_subscription_count() == 0 and time.monotonic() < deadline:
            rclpy.spin_once(node, timeout_sec=0.1)
        rng = np.random.default_rng(1)
        n = 5000  # 1 s blocks: each takes the worker far longer than publishing it
        for seq in range(30):
            pub.publish(acceleration_to_msg(AccelerationBlock(
                data=rng.standard_normal((4, n)).astype(np.float32), channels=CHANNELS,
                sample_rate_hz=FS, mileage_m=5000.0 + SPEED * seq, speed_mps=SPEED,
                wheelset_offsets_m=OFFSETS, sequence=seq, stamp_ns=seq * 10**9), 'rclpy'))
        deadline = time.monotonic() + 120
        last = None
        while time.monotonic() < deadline:
            rclpy.spin_once(node, timeout_sec=0.1)
            done = [a for a in diags if _value(a, 'blocks_received') == '30'
                    and int(_value(a, 'blocks_processed')) + int(_value(a, 'blocks_dropped'))
                    == 30]
            if done:
                last = done[-1]
                break
    finally:
        os.killpg(proc.pid, signal.SIGINT)
        try:
            proc.wait(timeout=60)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
        node.destroy_node()
        rclpy.try_shutdown()
    assert last is not None, 'the node never reported all 30 blocks received'
    dropped, processed = int(_value(last, 'blocks_dropped')), int(_value(last, 'blocks_processed'))
    assert dropped > 0 and dropped + processed == 30
    assert _value(last, 'blocks_rejected') == '0'  # its own drops are not the sender's gaps
    assert _status(last).level == bytes([1]) and 'dropped' in _status(last).message
