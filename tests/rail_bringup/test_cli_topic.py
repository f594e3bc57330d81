"""``railmon topic list|info|echo|hz`` against a live publisher process, formats as ros2cli."""
from __future__ import annotations

import re
import signal
import subprocess
import time

import pytest
import yaml

pytest.importorskip('rail_msgs.msg')

from railmon_cli_helpers import (ACC_TOPIC, DEFECT_TOPIC, railmon, spawn,  # noqa: E402
                                 start_publisher, stop, RAILMON)

pytestmark = pytest.mark.ros

ACC_TYPE = 'rail_msgs/msg/AxleBoxAcceleration'
DEFECT_TYPE = 'rail_msgs/msg/DefectReport'


@pytest.fixture(scope='module')
def talker():
    proc = start_publisher('publish', '--rate', '20')
    yield proc
    stop(proc)


def test_list_shows_types_sorted(talker) -> None:
    result = railmon('topic', 'list', '-t', '--spin-time', '5')
    assert result.returncode == 0, result.stderr
    lines = result.stdout.splitlines()
    assert f'{ACC_TOPIC} [{ACC_TYPE}]' in lines
    assert f'{DEFECT_TOPIC} [{DEFECT_TYPE}]' in lines
    assert '/parameter_events [rcl_interfaces/msg/ParameterEvent]' in lines
    assert lines == sorted(lines)


def test_list_verbose_sections(talker) -> None:
    result = railmon('topic', 'list', '-v', '--spin-time', '4')
    assert result.returncode == 0, result.stderr
    out = result.stdout
    assert out.startswith('Published topics:\n')
    assert f' * {ACC_TOPIC} [{ACC_TYPE}] 1 publisher\n' in out
    assert '\nSubscribed topics:\n' in out and out.endswith('\n\n')


def test_info_counts_and_verbose_endpoint_block(talker) -> None:
    from rail_msgs_py.typestore import rail_typestore
    result = railmon('topic', 'info', ACC_TOPIC)
    assert result.returncode == 0, result.stderr
    assert result.stdout.splitlines() == [f'Type: {ACC_TYPE}', 'Publisher count: 1',
                                          'Subscription count: 0']
    result = railmon('topic', 'info', '-v', DEFECT_TOPIC)
    assert result.returncode == 0, result.stderr
    out = result.stdout
    assert out.startswith(f'Type: {DEFECT_TYPE}\n\nPublisher count: 1\n\n'
                          'Node name: railmon_test_talker\nNode namespace: /\n'
                          f'Topic type: {DEFECT_TYPE}\n')
    # the RIHS01 hash reported by the live endpoint equals rosbags' hash of the .msg files
    expected_hash = rail_typestore().hash_rihs01(DEFECT_TYPE)
    assert f'Topic type hash: {expected_hash}\n' in out
    assert re.search(r'Endpoint type: PUBLISHER\nGID: ([0-9a-f]{2}\.){15}[0-9a-f]{2}\n'
                     r'QoS profile:\n  Reliability: RELIABLE\n  History \(Depth\): .*\n'
                     r'  Durability: TRANSIENT_LOCAL\n  Lifespan: Infinite\n'
                     r'  Deadline: Infinite\n  Liveliness: AUTOMATIC\n'
                     r'  Liveliness lease duration: Infinite\n\nSubscription count: 0\n\n$', out)


def test_echo_once_prints_yaml_then_separator(talker) -> None:
    result = railmon('topic', 'echo', ACC_TOPIC, '--once')
    assert result.returncode == 0, result.stderr
    out = result.stdout
    assert out.endswith('\n---\n')
    assert out.count('---\n') == 1
    doc = yaml.safe_load(out[:-len('---\n')])
    assert doc['vehicle_id'] == 'CRH3-001'
    assert doc['channels'] == ['wheelset_1/vertical', 'wheelset_1/lateral']
    assert len(doc['data']) == 129 and doc['data'][-1] == '...'
    assert "- '...'" in out.splitlines()


def test_echo_no_arr_and_truncate_length(talker) -> None:
    result = railmon('topic', 'echo', ACC_TOPIC, '--once', '--no-arr', '-l', '5')
    lines = result.stdout.splitlines()
    assert "data: '<sequence type: float, length: 300>'" in lines
    assert 'vehicle_id: CRH3-...' in lines


def _echo_args(**kw):
    import argparse
    base = dict(full_length=False, truncate_length=128, no_arr=False, no_str=False,
                flow_style=False)
    base.update(kw)
    return argparse.Namespace(**base)


def test_field_selection_prints_str_of_primitives_and_yaml_of_messages() -> None:
    from railmon_cli_helpers import acceleration_msg

    from rail_bringup.cli.topic import _field_getter, format_echo
    msg = acceleration_msg(4)
    msg.header.stamp.sec = 12
    assert format_echo(_field_getter('vehicle_id')(msg), _echo_args()) == 'CRH3-001\n---\n'
    assert format_echo(_field_getter('sequence')(msg), _echo_args()) == '4\n---\n'
    assert format_echo(_field_getter('header.stamp')(msg), _echo_args()) == \
        'sec: 12\nnanosec: 0\n---\n'
    # an array field prints Python's str() of the array.array, as ros2 topic echo --field does
    assert format_echo(_field_getter('wheelset_offsets_m')(msg), _echo_args()) == \
        "array('d', [2.5, 5.0])\n---\n"
    with pytest.raises(RuntimeError, match="^Invalid field 'nope': 'AxleBoxAcceleration' "
                                           "object has no attribute 'nope'$"):
        _field_getter('nope')(msg)
    with pytest.raises(RuntimeError, match="^Invalid field value '.'$"):
        _field_getter('.')


def test_echo_gets_latched_report_from_transient_local_publisher(talker) -> None:
    """The report was published once at start-up: only a TRANSIENT_LOCAL echo (adapted from
    the publisher's offer) can still receive it."""
    result = railmon('topic', 'echo', DEFECT_TOPIC, '--once', '--timeout', '10')
    assert result.returncode == 0, result.stderr
    assert 'defect_type: wheel_flat' in result.stdout.splitlines()
    assert result.stdout.endswith('---\n')


def test_echo_and_info_of_unknown_topic_are_one_line_errors(talker) -> None:
    result = railmon('topic', 'echo', '/no/such/topic', '--spin-time', '1')
    assert result.returncode == 1
    assert result.stderr.splitlines() == ['Could not determine the type for the passed topic']
    result = railmon('topic', 'info', '/no/such/topic', '--spin-time', '1')
    assert result.returncode == 1
    assert result.stderr.splitlines() == ["Unknown topic '/no/such/topic'"]


@pytest.mark.parametrize('sigint_inherited', ['default', 'ignored'])
def test_hz_prints_the_two_line_format_at_the_publish_rate(talker, sigint_inherited: str) -> None:
    # 'ignored': started as a background job of a script (`railmon topic hz ... &`), where SIGINT
    # comes in ignored; SIGINT must still stop it with status 2
    ignore = (lambda: signal.signal(signal.SIGINT, signal.SIG_IGN)) if sigint_inherited == 'ignored' else None
    proc = spawn([RAILMON, 'topic', 'hz', ACC_TOPIC, '--window', '50'], preexec_fn=ignore)
    lines: list[str] = []
    deadline = time.monotonic() + 20
    while time.monotonic() < deadline and \
            not (len(lines) >= 2 and sum(x.startswith('average rate') for x in lines[:-1]) >= 2):
        line = proc.stdout.readline()
        if not line:
            break
        lines.append(line.rstrip('\n'))
    proc.send_signal(signal.SIGINT)
    try:
        proc.wait(timeout=10)
    except subprocess.TimeoutExpired:
        proc.kill()
    rates = [i for i, x in enumerate(lines[:-1]) if x.startswith('average rate')]
    assert len(rates) >= 2, lines
    i = rates[-1]
    rate = re.fullmatch(r'average rate: (\d+\.\d{3})', lines[i])
    assert rate, lines[i]
    assert re.fullmatch(r'\tmin: \d+\.\d{3}s max: \d+\.\d{3}s std dev: \d+\.\d{5}s window: \d+',
                        lines[i + 1]), lines[i + 1]
    assert 14.0 < float(rate.group(1)) < 26.0        # published at 20 Hz
    assert proc.returncode == 2                       # SIGINT, as ros2cli


def test_qos_adaptation_follows_ros2_topic_echo_rules() -> None:
    from rclpy.qos import (DurabilityPolicy, QoSProfile, ReliabilityPolicy,
                           qos_profile_sensor_data)

    from rail_bringup.bag.ros_graph import adapt_qos_to_publishers

    def base() -> QoSProfile:
        return QoSProfile(depth=qos_profile_sensor_data.depth,
                          reliability=qos_profile_sensor_data.reliability)
    latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
    volatile_be = QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT,
                             durability=DurabilityPolicy.VOLATILE)
    notices: list[str] = []
    got = adapt_qos_to_publishers(base(), [latched, latched], log=notices.append)
    assert (got.reliability, got.durability) == (ReliabilityPolicy.RELIABLE,
                                                 DurabilityPolicy.TRANSIENT_LOCAL)
    assert notices == []
    got = adapt_qos_to_publishers(base(), [latched, volatile_be], log=notices.append)
    assert (got.reliability, got.durability) == (ReliabilityPolicy.BEST_EFFORT,
                                                 DurabilityPolicy.VOLATILE)
    assert notices == [
        'Some, but not all, publishers are offering QoSReliabilityPolicy.RELIABLE. Falling '
        'back to QoSReliabilityPolicy.BEST_EFFORT as it will connect to all publishers',
        'Some, but not all, publishers are offering QoSDurabilityPolicy.TRANSIENT_LOCAL. '
        'Falling back to QoSDurabilityPolicy.VOLATILE as it will connect to all publishers']
    assert adapt_qos_to_publishers(base(), []).reliability == ReliabilityPolicy.BEST_EFFORT
