"""A small REP-107 diagnostic updater for rclpy nodes (diagnostic_updater is not on PyPI).

Mirrors the semantics of ``diagnostic_updater`` (Python, ros/diagnostics ``ros2-jazzy``):

- :class:`Updater` publishes ``diagnostic_msgs/DiagnosticArray`` on ``/diagnostics`` with QoS
  depth 1 every ``period`` seconds (parameter ``diagnostic_updater.period``); each task's status is
  named ``"<node name>: <task name>"``; adding a task publishes ``OK  Node starting up`` at once.
- A task is a callable taking and returning a :class:`Status`, which starts every update as
  ERROR ``No message was set``.
- :meth:`Status.merge_summary` keeps the worse level and joins non-OK messages with ``"; "``.
- :class:`FrequencyStatus` reports the event rate against a [min, max] band with a tolerance.

Levels are ints here (:data:`OK` ... :data:`STALE`); they become the ``bytes`` that rclpy's
``byte`` field wants when published.
"""
from __future__ import annotations

import time
from collections import deque
from dataclasses import dataclass, field
from typing import Any, Callable

OK, WARN, ERROR, STALE = 0, 1, 2, 3
LEVEL_NAMES = {OK: 'OK', WARN: 'WARN', ERROR: 'ERROR', STALE: 'STALE'}


@dataclass
class Status:
    """A mutable diagnostic status (the DiagnosticStatusWrapper of diagnostic_updater)."""

    name: str = ''
    level: int = ERROR
    message: str = 'No message was set'
    hardware_id: str = ''
    values: list[tuple[str, str]] = field(default_factory=list)

    def summary(self, level: int, message: str) -> 'Status':
        """Set level and message."""
        if level not in LEVEL_NAMES:
            raise ValueError(f'level: must be one of {sorted(LEVEL_NAMES)}, got {level}')
        self.level, self.message = level, message
        return self

    def merge_summary(self, level: int, message: str) -> 'Status':
        """Merge another summary: the worse level wins; non-OK messages are joined by '; '."""
        if (level > OK) == (self.level > OK):
            if self.message and message:
                self.message = f'{self.message}; {message}'
            else:
                self.message = self.message or message
        elif level > self.level:
            self.message = message
        self.level = max(self.level, level)
        return self

    def add(self, key: str, value: Any) -> 'Status':
        """Add a key/value pair (the value is stringified)."""
        self.values.append((str(key), str(value)))
        return self

    def to_msg(self) -> Any:
        """Return a ``diagnostic_msgs/DiagnosticStatus`` (rclpy)."""
        from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
        return DiagnosticStatus(level=bytes([self.level]), name=self.name,
                                message=self.message, hardware_id=self.hardware_id,
                                values=[KeyValue(key=k, value=v) for k, v in self.values])


Task = Callable[[Status], Status]


class Updater:
    """Periodic ``/diagnostics`` publisher for one node.

    Parameters
    ----------
    node : rclpy.node.Node
        The node that owns the diagnostics; its name prefixes every status name.
    period : float
        Default update period (s); overridden by the ROS parameter
        ``diagnostic_updater.period`` when declared on the node.
    hardware_id : str
        Written into every status.
    """

    def __init__(self, node: Any, period: float = 1.0, hardware_id: str = '') -> None:
        from diagnostic_msgs.msg import DiagnosticArray

        from rail_msgs_py import qos, topics
        self._node = node
        self._array_cls = DiagnosticArray
        self.hardware_id = hardware_id
        if not node.has_parameter('diagnostic_updater.period'):
            node.declare_parameter('diagnostic_updater.period', float(period))
        self.period = float(node.get_parameter('diagnostic_updater.period').value)
        if not self.period > 0:
            raise ValueError(f'diagnostic_updater.period: must be > 0 s, got {self.period}')
        self._pub = node.create_publisher(DiagnosticArray, topics.DIAGNOSTICS,
                                          qos.DIAGNOSTICS.to_rclpy())
        self._tasks: list[tuple[str, Task]] = []
        self._timer = node.create_timer(self.period, self.update)
        self._wall_at_publish = -float('inf')
        self._clock_seen: tuple[int, float] | None = None  # (clock ns, wall s when first seen)

    def add(self, name: str, task: Task) -> None:
        """Add a task; publishes ``OK  Node starting up`` for it at once."""
        self._tasks.append((name, task))
        self._publish([Status(name=self._full_name(name), level=OK,
                              message='Node starting up', hardware_id=self.hardware_id)])

    def update(self) -> list[Status]:
        """Run every task now and publish their statuses; returns them."""
        statuses = []
        for name, task in self._tasks:
            status = Status(name=self._full_name(name), hardware_id=self.hardware_id)
            try:
                status = task(status) or status
            except Exception as exc:  # a failing check must not kill the node
                status.summary(ERROR, f'diagnostic task raised {type(exc).__name__}: {exc}')
            statuses.append(status)
        if statuses:
            self._publish(statuses)
        return statuses

    force_update = update

    def update_if_clock_stopped(self, wall: Callable[[], float] = time.monotonic) -> bool:
        """Publish now if the node's clock has stood still for a period of wall time.

        The timer runs on the node's clock. With ``use_sim_time`` that is ``/clock``, which stops
        at the end of a replay or a simulated run, and the timer with it, so the node's last
        counts would never reach ``/diagnostics``. A node's own loop calls this every so often;
        while its clock stands still it publishes once per ``period`` of wall time (stamped with
        the frozen clock), and never while the clock moves. Returns whether it published.
        """
        now_wall = wall()
        clock_ns = self._node.get_clock().now().nanoseconds
        if self._clock_seen is None or self._clock_seen[0] != clock_ns:
            self._clock_seen = (clock_ns, now_wall)
            return False
        if now_wall - self._clock_seen[1] < self.period or now_wall - self._wall_at_publish < self.period:
            return False
        self.update()
        self._wall_at_publish = now_wall
        return True

    def broadcast(self, level: int, message: str) -> None:
        """Publish one status per task, all with the given level and message."""
        self._publish([Status(name=self._full_name(n), level=level, message=message,
                              hardware_id=self.hardware_id) for n, _ in self._tasks])

    def destroy(self) -> None:
        """Stop the timer and the publisher."""
        self._node.destroy_timer(self._timer)
        self._node.destroy_publisher(self._pub)

    def _full_name(self, task_name: str) -> str:
        return f'{self._node.get_name()}: {task_name}'

    def _publish(self, statuses: list[Status]) -> None:
        msg = self._array_cls()
        msg.header.stamp = self._node.get_clock().now().to_msg()
        msg.status = [s.to_msg() for s in statuses]
        self._pub.publish(msg)


class FrequencyStatus:
    """Event-rate check over a sliding window (diagnostic_updater's FrequencyStatus).

    Parameters
    ----------
    min_hz, max_hz : float
        Acceptable band; the check is OK within ``[min_hz (1 - tolerance), max_hz (1 +
        tolerance)]``.
    tolerance : float
        Relative tolerance.
    window_size : int
        Number of update periods the rate is averaged over.
    clock : callable
        Returns the current time in seconds (``time.monotonic`` by default; pass the node's
        clock to follow ``use_sim_time``).
    """

    def __init__(self, min_hz: float, max_hz: float, tolerance: float = 0.1,
                 window_size: int = 5, clock: Callable[[], float] = time.monotonic) -> None:
        if not 0 <= min_hz <= max_hz:
            raise ValueError(f'min_hz/max_hz: need 0 <= min_hz <= max_hz, got {min_hz}, {max_hz}')
        self.min_hz, self.max_hz, self.tolerance = min_hz, max_hz, tolerance
        self._clock = clock
        self._count = 0
        self._history: deque[tuple[float, int]] = deque(maxlen=window_size)
        self._history.append((clock(), 0))

    def tick(self, n: int = 1) -> None:
        """Record ``n`` events."""
        self._count += n

    def __call__(self, status: Status) -> Status:
        now = self._clock()
        t0, c0 = self._history[0]
        events, window = self._count - c0, now - t0
        freq = events / window if window > 0 else 0.0
        self._history.append((now, self._count))
        if events == 0:
            status.summary(ERROR, 'No events recorded.')
        elif freq < self.min_hz * (1 - self.tolerance):
            status.summary(WARN, 'Frequency too low.')
        elif freq > self.max_hz * (1 + self.tolerance):
            status.summary(WARN, 'Frequency too high.')
        else:
            status.summary(OK, 'Desired frequency met')
        status.add('Events in window', events)
        status.add('Events since startup', self._count)
        status.add('Duration of window (s)', f'{window:.6f}')
        status.add('Actual frequency (Hz)', f'{freq:.6f}')
        if self.min_hz == self.max_hz:
            status.add('Target frequency (Hz)', self.min_hz)
        status.add('Minimum acceptable frequency (Hz)', self.min_hz * (1 - self.tolerance))
        status.add('Maximum acceptable frequency (Hz)', self.max_hz * (1 + self.tolerance))
        return status
