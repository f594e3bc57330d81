"""ROS 2 node ``simulator``: streams a scenario's axle-box accelerations in simulated time.

Parameters
----------
scenario : str
    Path of the scenario YAML (required).
rate : float
    1.0 = real time, 2.0 = twice as fast, 0 = as fast as possible (default 1.0).
chunk_s : float
    Duration of one AxleBoxAcceleration block (s, default 0.1).
vehicle : str
    Overrides the scenario's vehicle ('' keeps it).
speed_kmh : float
    Overrides the scenario's speed (0 keeps it).
frame_id : str
    ``header.frame_id`` of the blocks (REP-105 vehicle body frame, default ``base_link``).
wait_for_subscribers : int
    Before streaming, wait (up to ``wait_timeout_s``) until this many subscribers are matched
    on the acceleration topic, so a graph started together loses no block (default 0).
wait_timeout_s : float
    Longest wait for the subscribers (s, default 10); at the end of the track, also the
    longest wait for every reliable subscriber to acknowledge the last blocks.

Publishes ``/rail/axlebox/acceleration``, ``/rail/sim/ground_truth`` (transient local, once),
``/clock`` (simulated time; the rest of the graph runs with ``use_sim_time``) and
``/diagnostics`` (real-time factor, lag behind the requested rate). Shuts down at the end of the
track, or cleanly on Ctrl-C.
"""
from __future__ import annotations

import sys
import time
from typing import Any

import rclpy
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rosgraph_msgs.msg import Clock

from rail_msgs.msg import AxleBoxAcceleration, GroundTruth
from rail_msgs_py import diagnostics as diag
from rail_msgs_py import qos, topics
from rail_msgs_py.codecs import acceleration_to_msg, ground_truth_to_msg


class SimulatorNode(Node):
    """Thin adapter over :func:`rail_sim.streaming.stream_scenario`."""

    def __init__(self) -> None:
        super().__init__('simulator')
        for name, default in (('scenario', ''), ('rate', 1.0), ('chunk_s', 0.1),
                              ('vehicle', ''), ('speed_kmh', 0.0), ('frame_id', 'base_link'),
                              ('wait_for_subscribers', 0), ('wait_timeout_s', 10.0)):
            # dynamic typing: `-p rate:=0` (an integer) is as good as `-p rate:=0.0`
            self.declare_parameter(name, default, ParameterDescriptor(dynamic_typing=True))
        from rail_sim.scenario import load_scenario
        path = str(self.get_parameter('scenario').value)
        if not path:
            raise ValueError("parameter 'scenario': required (a scenario YAML path)")
        self.rate = self._number('rate', minimum=0.0, what='>= 0 (0 = as fast as possible)')
        self.chunk_s = self._number('chunk_s', minimum=1e-3, what='>= 0.001 s')
        self.wait_for = int(self._number('wait_for_subscribers', minimum=0, what='>= 0'))
        self.wait_timeout_s = self._number('wait_timeout_s', minimum=0, what='>= 0 s')
        self.scenario = load_scenario(path).with_overrides(
            vehicle=str(self.get_parameter('vehicle').value) or None,
            speed_kmh=self._number('speed_kmh', minimum=0, what='>= 0 km/h (0 keeps the '
                                   "scenario's speed)") or None)
        self.frame_id = str(self.get_parameter('frame_id').value)
        self.pub = self.create_publisher(AxleBoxAcceleration, topics.ACCELERATION,
                                         qos.DATA.to_rclpy())
        self.truth_pub = self.create_publisher(GroundTruth, topics.GROUND_TRUTH,
                                               qos.GROUND_TRUTH.to_rclpy())
        self.clock_pub = self.create_publisher(Clock, topics.CLOCK, qos.CLOCK.to_rclpy())
        self.updater = diag.Updater(self, hardware_id=f'rail_sim {self.scenario.vehicle}')
        self.updater.add('stream', self._diagnose)
        self.blocks = 0
        self.sim_time_s = 0.0
        self.lag_s = 0.0
        self.wall_start = time.monotonic()
        self.origin_ns = time.time_ns()
        self.get_logger().info(
            f'scenario {self.scenario.name}: {self.scenario.vehicle} at '
            f'{self.scenario.speed_kmh:g} km/h over {self.scenario.length_m:g} m, '
            f'rate {self.rate:g}, blocks of {self.chunk_s:g} s')

    def _number(self, name: str, minimum: float, what: str) -> float:
        value = self.get_parameter(name).value
        if isinstance(value, bool) or not isinstance(value, (int, float)) or value < minimum:
            raise ValueError(f"parameter '{name}': must be a number {what}, got {value!r}")
        return float(value)

    def _diagnose(self, status: diag.Status) -> diag.Status:
        wall = time.monotonic() - self.wall_start
        rtf = self.sim_time_s / wall if wall > 0 else 0.0
        if self.blocks == 0:
            status.summary(diag.OK, 'starting')
        elif self.rate > 0 and self.lag_s > max(1.0, 5 * self.chunk_s):
            status.summary(diag.WARN, f'{self.lag_s:.2f} s behind the requested rate')
        else:
            status.summary(diag.OK, 'streaming')
        status.add('real_time_factor', f'{rtf:.3f}')
        status.add('requested_rate', self.rate)
        status.add('lag_s', f'{self.lag_s:.3f}')
        status.add('blocks_published', self.blocks)
        status.add('sim_time_s', f'{self.sim_time_s:.3f}')
        return status

    def _publish_clock(self, t_s: float) -> None:
        msg = Clock()
        ns = self.origin_ns + int(round(t_s * 1e9))
        msg.clock.sec, msg.clock.nanosec = divmod(ns, 1_000_000_000)
        self.clock_pub.publish(msg)

    def run(self, executor: Any) -> None:
        """Stream the whole scenario, servicing timers between blocks."""
        from rail_sim.streaming import ground_truth, stream_scenario
        wanted = self.wait_for
        deadline = time.monotonic() + self.wait_timeout_s
        while self.pub.get_subscription_count() < wanted and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
        if self.pub.get_subscription_count() < wanted:
            self.get_logger().warning(
                f'only {self.pub.get_subscription_count()} of {wanted} subscribers matched on '
                f'{topics.ACCELERATION}; streaming anyway')
        truth = ground_truth(self.scenario)
        self.truth_pub.publish(ground_truth_to_msg(
            truth.__class__(**{**truth.__dict__, 'stamp_ns': self.origin_ns}), 'rclpy'))
        self._publish_clock(0.0)
        self.wall_start = time.monotonic()
        for item in stream_scenario(self.scenario, self.chunk_s, self.origin_ns, self.frame_id):
            if self.rate > 0:
                due = self.wall_start + item.t_end_s / self.rate
                while True:
                    remaining = due - time.monotonic()
                    if remaining <= 0:
                        break
                    executor.spin_once(timeout_sec=min(remaining, 0.05))
                self.lag_s = max(0.0, time.monotonic() - due)
            else:
                executor.spin_once(timeout_sec=0.0)
            self.pub.publish(acceleration_to_msg(item.block, 'rclpy'))
            self.sim_time_s = item.t_end_s
            self._publish_clock(item.t_end_s)
            self.blocks += 1
        self.updater.update()
        self.get_logger().info(f'end of track: {self.blocks} blocks, '
                               f'{self.sim_time_s:.2f} s simulated in '
                               f'{time.monotonic() - self.wall_start:.2f} s')
        # a slow subscriber may not have every block yet (large messages go out in fragments):
        # leaving now would lose the rest, so wait for the reliable readers' acknowledgements
        from rclpy.duration import Duration
        if not self.pub.wait_for_all_acked(Duration(seconds=self.wait_timeout_s)):
            self.get_logger().warning(f'not every subscriber acknowledged the last blocks within '
                                      f'{self.wait_timeout_s:g} s; leaving anyway')
        end = time.monotonic() + 0.5
        while time.monotonic() < end:
            executor.spin_once(timeout_sec=0.05)


def main(args: list[str] | None = None) -> int:
    rclpy.init(args=args)
    node = None
    rc = 0
    try:
        from rclpy.executors import SingleThreadedExecutor
        node = SimulatorNode()
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        node.run(executor)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (ValueError, TypeError, FileNotFoundError) as exc:
        print(f'[simulator] error: {exc}', file=sys.stderr)
        rc = 1
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return rc


if __name__ == '__main__':
    sys.exit(main())
