"""REP-107 diagnostics helper: merge rules, frequency check and a live /diagnostics message."""
from __future__ import annotations

import pytest

from rail_msgs_py import diagnostics as diag


def test_merge_summary_keeps_the_worse_level_and_joins_non_ok_messages():
    s = diag.Status().summary(diag.OK, 'fine')
    s.merge_summary(diag.WARN, 'lag 0.3 s')
    assert (s.level, s.message) == (diag.WARN, 'lag 0.3 s')
    s.merge_summary(diag.ERROR, '3 blocks dropped')
    assert (s.level, s.message) == (diag.ERROR, 'lag 0.3 s; 3 blocks dropped')
    s.merge_summary(diag.OK, 'ignored')
    assert (s.level, s.message) == (diag.ERROR, 'lag 0.3 s; 3 blocks dropped')


def test_summary_rejects_unknown_levels():
    with pytest.raises(ValueError, match='level'):
        diag.Status().summary(7, 'x')


def test_frequency_status_levels_follow_the_event_rate():
    now = [0.0]
    freq = diag.FrequencyStatus(min_hz=10, max_hz=10, tolerance=0.1, window_size=1,
                                clock=lambda: now[0])
    now[0] = 1.0
    assert freq(diag.Status()).message == 'No events recorded.'
    freq.tick(10)
    now[0] = 2.0
    status = freq(diag.Status())
    assert status.level == diag.OK, status
    assert ('Target frequency (Hz)', '10') in status.values
    freq.tick(2)
    now[0] = 3.0
    assert freq(diag.Status()).message == 'Frequency too low.'


@pytest.mark.ros
def test_updater_publishes_named_statuses_on_diagnostics():
    rclpy = pytest.importorskip('rclpy')
    from diagnostic_msgs.msg import DiagnosticArray

    rclpy.init()
    try:
        node = rclpy.create_node('diag_test_node')
        received: list = []
        node.create_subscription(DiagnosticArray, '/diagnostics', received.append, 10)
        updater = diag.Updater(node, period=0.1, hardware_id='axlebox-daq-1')
        updater.add('stream', lambda s: s.summary(diag.WARN, 'lag 0.5 s').add('lag_s', 0.5))
        for _ in range(40):
            rclpy.spin_once(node, timeout_sec=0.05)
            if any(st.message == 'lag 0.5 s' for m in received for st in m.status):
                break
        statuses = [st for m in received for st in m.status]
        assert statuses[0].name == 'diag_test_node: stream'
        assert statuses[0].message == 'Node starting up' and statuses[0].level == b'\x00'
        warn = next(st for st in statuses if st.message == 'lag 0.5 s')
        assert warn.level == b'\x01' and warn.hardware_id == 'axlebox-daq-1'
        assert [(kv.key, kv.value) for kv in warn.values] == [('lag_s', '0.5')]
        updater.destroy()
        node.destroy_node()
    finally:
        rclpy.try_shutdown()


class _FakeNode:
    """The parts of an rclpy node the Updater uses, with a clock the test sets (ns)."""

    def __init__(self) -> None:
        self.clock_ns = 0
        self.published: list = []
        self._params: dict = {}

    def has_parameter(self, name):
        return name in self._params

    def declare_parameter(self, name, value):
        self._params[name] = value

    def get_parameter(self, name):
        return type('P', (), {'value': self._params[name]})()

    def create_publisher(self, _cls, _topic, _qos):
        return type('Pub', (), {'publish': lambda _s, m: self.published.append(m)})()

    def create_timer(self, _period, _cb):
        return object()  # a timer on the node's clock; the test never lets it fire

    def get_name(self):
        return 'features'

    def get_clock(self):
        node = self

        class _Time:
            nanoseconds = node.clock_ns

            def to_msg(self):
                from builtin_interfaces.msg import Time
                return Time(sec=node.clock_ns // 10**9, nanosec=node.clock_ns % 10**9)

        return type('C', (), {'now': lambda _s: _Time()})()


def test_updater_keeps_publishing_in_wall_time_once_the_clock_stops():
    pytest.importorskip('diagnostic_msgs')
    node = _FakeNode()
    counts = {'blocks_processed': 0}
    up = diag.Updater(node, period=1.0)
    up.add('pipeline', lambda s: s.summary(diag.OK, 'processing').add('blocks_processed', counts['blocks_processed']))
    node.published.clear()
    wall = [100.0]
    # the clock moves (a simulated run): the timer's job, never the wall-time fallback
    for i in range(30):
        node.clock_ns = (i + 1) * 10**8
        wall[0] += 0.2
        assert not up.update_if_clock_stopped(wall=lambda: wall[0])
    assert node.published == []
    # the run ends: /clock stops, the node still finishes its queue
    counts['blocks_processed'] = 237
    sent = []
    for _ in range(20):  # 4 s of wall time, polled every 0.2 s
        wall[0] += 0.2
        sent.append(up.update_if_clock_stopped(wall=lambda: wall[0]))
    assert sum(sent) == 4  # once per period of standing still: after 1, 2, 3 and 4 s
    assert sent.index(True) == 4
    last = node.published[-1].status[0]
    assert [(kv.key, kv.value) for kv in last.values] == [('blocks_processed', '237')]
    assert last.name == 'features: pipeline'
    assert node.published[-1].header.stamp.sec == 3  # stamped with the frozen clock
    # the clock moves again: back to the timer
    node.clock_ns += 10**8
    wall[0] += 5.0
    assert not up.update_if_clock_stopped(wall=lambda: wall[0])
