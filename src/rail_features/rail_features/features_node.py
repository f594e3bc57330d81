"""ROS 2 node ``features``: axle-box accelerations in, named track and wheel features out.

A thin adapter over :class:`rail_features.pipeline.FeatureExtractor`.

Parameters
----------
window_length_m : float
    Support windows (fea2, VDI/LDI, RMS, peak-to-peak), m of track (default 5.0).
hop_m : float
    Distance between support window starts, m (0 = window_length_m).
corrugation_window_length_m, corrugation_hop_m : float
    Corrugation windows (fea1, DCI, wavelength), m (default 20.0; hop 0 = length).
feature_sets : string[]
    Enabled sets among fea1, fea2, indices, wheel (default all).
reference_bag : str
    rosbag2 bag (MCAP/sqlite3) of AxleBoxAcceleration recorded on the same line in normal
    condition; '' = none (no fea2, VDI/LDI NaN).
reference_topic : str
    Topic of the reference bag (default /rail/axlebox/acceleration).
wheel_radius_m : float
    Rolling radius for the nominal revolution-period check, m (0 = unknown).
revolution_record_m : float
    Track length per WheelRevolutionFeatures record, m (default 100).
unsided_axle_box_side : str
    Side reported for axle boxes whose channel names carry no side ('left').
eemd_trials : int, eemd_noise_std : float
    EEMD ensemble (0 and 0.0 = automatic selection, several times slower).
seed : int
    Base seed of the EEMD noise.
queue_size : int
    Blocks waiting for the worker; when full the oldest is dropped (counted, WARN).
flush_min_fraction : float
    At shutdown the last partial window is published when it covers at least this fraction.
use_sim_time : bool
    From the parameter file (monitor.yaml sets it for the whole graph).

Subscribes ``/rail/axlebox/acceleration`` (QoS DATA); publishes ``/rail/features/track``
(TrackFeatures), ``/rail/features/wheel_revolution`` (WheelRevolutionFeatures) and
``/diagnostics`` (processed, dropped and rejected counts, the reason of the last rejection,
the queue lag and the data lag; ``first_sequence``, the sequence number of the first block this
node received, so a source that starts at 0 shows how many blocks never arrived before it; and
``messages_lost``, the samples the middleware reports lost on the way, WARN when any; Fast DDS
does not count the samples a stalled reader's own KEEP_LAST history overwrote, so a slow
executor shows as a gap in ``sequence`` instead, rejected as ``sequence_gap``).

Threads: the subscription callback only decodes and enqueues; one worker thread runs the
extractor and publishes, so a slow window never blocks the executor (and diagnostics keep
flowing). An inconsistent message is logged (throttled) and skipped, never fatal. On Ctrl-C
or SIGTERM the worker finishes the queued blocks, the last partial windows are flushed (see
``flush_min_fraction``) and the node exits with status 0.
"""
from __future__ import annotations

import collections
import signal
import sys
import threading
import time
from typing import Any

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

from rail_msgs.msg import AxleBoxAcceleration, TrackFeatures, WheelRevolutionFeatures
from rail_msgs_py import diagnostics as diag
from rail_msgs_py import qos, topics
from rail_msgs_py.codecs import (TrackFeatureVector, acceleration_from_msg,
                                 track_features_to_msg, wheel_revolutions_to_msg)

from rail_features.pipeline import FEATURE_SETS, BlockRejected, FeatureConfig, FeatureExtractor


class FeaturesNode(Node):
    """Decode, queue, extract, publish; report in /diagnostics."""

    def __init__(self) -> None:
        super().__init__('features')
        p = self.declare_parameter
        p('window_length_m', 5.0)
        p('hop_m', 0.0)
        p('corrugation_window_length_m', 20.0)
        p('corrugation_hop_m', 0.0)
        p('feature_sets', list(FEATURE_SETS))
        p('reference_bag', '')
        p('reference_topic', topics.ACCELERATION)
        p('wheel_radius_m', 0.0)
        p('revolution_record_m', 100.0)
        p('unsided_axle_box_side', '')
        p('eemd_trials', 4)
        p('eemd_noise_std', 0.2)
        p('seed', 0)
        p('queue_size', 50)
        p('flush_min_fraction', 0.9)
        g = lambda name: self.get_parameter(name).value  # noqa: E731
        trials, noise = int(g('eemd_trials')), float(g('eemd_noise_std'))
        self.config = FeatureConfig(
            window_length_m=float(g('window_length_m')), hop_m=float(g('hop_m')) or None,
            corrugation_window_length_m=float(g('corrugation_window_length_m')),
            corrugation_hop_m=float(g('corrugation_hop_m')) or None,
            feature_sets=tuple(g('feature_sets')),
            eemd_trials=trials or None, eemd_noise_std=noise or None, seed=int(g('seed')),
            wheel_radius_m=float(g('wheel_radius_m')) or None,
            revolution_record_m=float(g('revolution_record_m')),
            unsided_axle_box_side=str(g('unsided_axle_box_side')),
            flush_min_fraction=float(g('flush_min_fraction')))
        self.queue_size = int(g('queue_size'))
        if self.queue_size < 1:
            raise ValueError(f"parameter 'queue_size': must be >= 1, got {self.queue_size}")
        reference = None
        bag = str(g('reference_bag'))
        if bag:
            from rail_features.reference import reference_from_bag
            t0 = time.monotonic()
            reference = reference_from_bag(bag, str(g('reference_topic')) or None,
                                           self.config.unsided_axle_box_side)
            n = reference.precompute(self.config.window_length_m, self.config.hop_m,
                                     self.config.support, self.config.grid_origin_m)
            spans = ', '.join(f'{lo:.1f}-{hi:.1f} m' for lo, hi in
                              (reference.coverage_m(w) for w in range(reference.n_wheelsets)))
            self.get_logger().info(
                f'reference {bag}: {reference.n_wheelsets} wheelsets ({spans}), {n} windows '
                f'precomputed in {time.monotonic() - t0:.1f} s, '
                f'{reference.skipped_blocks} blocks skipped')
        self.extractor = FeatureExtractor(self.config, reference)

        self.track_pub = self.create_publisher(TrackFeatures, topics.TRACK_FEATURES,
                                               qos.DATA.to_rclpy())
        self.wheel_pub = self.create_publisher(WheelRevolutionFeatures,
                                               topics.WHEEL_REVOLUTION_FEATURES,
                                               qos.DATA.to_rclpy())
        self.updater = diag.Updater(self, hardware_id='rail_features')
        self.updater.add('pipeline', self._diagnose)

        self._lock = threading.Lock()
        self._cond = threading.Condition(self._lock)
        self._queue: collections.deque = collections.deque()
        self._stopping = False
        self.received = self.processed = self.dropped = self.rejected = 0
        self.first_sequence: int | None = None  # of the first block received (0 after a restart)
        self.messages_lost = 0  # reported by the middleware (RMW_EVENT_MESSAGE_LOST)
        self.published_track = self.published_wheel = 0
        self.last_rejection = ''
        self.queue_lag_s = 0.0
        self.data_lag_s = 0.0
        self._dropped_since_push = False
        self._last_log = 0.0
        self._worker = threading.Thread(target=self._work, name='features_worker', daemon=True)
        self._worker.start()
        from rclpy.event_handler import SubscriptionEventCallbacks
        self.sub = self.create_subscription(
            AxleBoxAcceleration, topics.ACCELERATION, self._on_block, qos.DATA.to_rclpy(),
            event_callbacks=SubscriptionEventCallbacks(message_lost=self._on_message_lost))
        self.get_logger().info(
            f'features: sets {list(self.config.feature_sets)}, support windows '
            f'{self.config.window_length_m:g} m, corrugation windows '
            f'{self.config.corrugation_window_length_m:g} m, reference '
            f"{'none' if reference is None else bag}")

    # -- subscription: decode and enqueue only ----------------------------------------------
    def _on_block(self, msg: Any) -> None:
        arrived = time.monotonic()
        try:
            block = acceleration_from_msg(msg)
        except ValueError as exc:
            self._reject(f'undecodable message: {exc}')
            return
        with self._cond:
            self.received += 1
            if self.first_sequence is None or block.sequence == 0:
                self.first_sequence = int(block.sequence)
            if len(self._queue) >= self.queue_size:
                self._queue.popleft()
                self.dropped += 1
                self._dropped_since_push = True
                self._throttled_warn(f'falling behind: dropped a block (queue of '
                                     f'{self.queue_size} full, {self.dropped} dropped so far)')
            self._queue.append((arrived, block))
            self._cond.notify()

    def _on_message_lost(self, info: Any) -> None:
        with self._lock:
            self.messages_lost = int(info.total_count)
        self._throttled_warn(f'the middleware lost {info.total_count_change} message(s) on '
                             f'{topics.ACCELERATION} ({info.total_count} so far)')

    def _throttled_warn(self, text: str) -> None:
        now = time.monotonic()
        if now - self._last_log >= 1.0:
            self._last_log = now
            self.get_logger().warning(text)

    def _reject(self, reason: str) -> None:
        with self._lock:
            self.rejected += 1
            self.last_rejection = reason
        self._throttled_warn(f'rejected block: {reason}')

    # -- worker ------------------------------------------------------------------------------
    def _work(self) -> None:
        while True:
            with self._cond:
                while not self._queue and not self._stopping:
                    self._cond.wait(0.2)
                if not self._queue and self._stopping:
                    return
                arrived, block = self._queue.popleft()
                resync = self._dropped_since_push
                self._dropped_since_push = False
            if resync:  # our own drop is not the sender's gap: restart the windows cleanly
                self.extractor.reset()
            try:
                outputs = self.extractor.push(block)
            except BlockRejected as exc:
                self._reject(f'{exc.reason}: {exc}')
                continue
            except Exception as exc:  # a bug must not kill the stream; it is reported
                self._reject(f'internal error {type(exc).__name__}: {exc}')
                continue
            self._publish(outputs)
            end_ns = block.stamp_ns + int(block.samples / block.sample_rate_hz * 1e9)
            with self._lock:
                self.processed += 1
                self.queue_lag_s = time.monotonic() - arrived
                self.data_lag_s = max(0.0, (self.get_clock().now().nanoseconds - end_ns) * 1e-9)

    def _publish(self, outputs: list) -> None:
        for out in outputs:
            if isinstance(out, TrackFeatureVector):
                self.track_pub.publish(track_features_to_msg(out, 'rclpy'))
                self.published_track += 1
            else:
                self.wheel_pub.publish(wheel_revolutions_to_msg(out, 'rclpy'))
                self.published_wheel += 1

    def stop(self, flush: bool = True) -> None:
        """Finish the queued blocks, then publish the last partial windows."""
        with self._cond:
            self._stopping = True
            self._cond.notify_all()
        self._worker.join(timeout=30.0)
        if flush and rclpy.ok():
            tail = self.extractor.flush()
            self._publish(tail)
            self.get_logger().info(f'shutdown: {self.processed} blocks processed, '
                                   f'{self.dropped} dropped, {self.rejected} rejected; '
                                   f'{len(tail)} partial-window records flushed')

    # -- diagnostics -----------------------------------------------------------------------
    def _diagnose(self, status: diag.Status) -> diag.Status:
        with self._lock:
            queued = len(self._queue)
            counts = (self.received, self.processed, self.dropped, self.rejected)
            first, lost = self.first_sequence, self.messages_lost
            last = self.last_rejection
            qlag, dlag = self.queue_lag_s, self.data_lag_s
        received, processed, dropped, rejected = counts
        if processed == 0 and received == 0:
            status.summary(diag.OK, 'waiting for data')
        else:
            status.summary(diag.OK, 'processing')
        if dropped:
            status.merge_summary(diag.WARN, f'{dropped} blocks dropped (falling behind)')
        if rejected:
            status.merge_summary(diag.WARN, f'{rejected} blocks rejected; last: {last}')
        if lost:
            status.merge_summary(diag.WARN, f'{lost} messages lost in transport')
        if self.extractor.windows_failed:
            status.merge_summary(diag.WARN, f'{self.extractor.windows_failed} windows failed; '
                                            f'last: {self.extractor.last_window_error}')
        status.add('blocks_received', received)
        status.add('blocks_processed', processed)
        status.add('blocks_dropped', dropped)
        status.add('blocks_rejected', rejected)
        status.add('last_rejection', last)
        status.add('first_sequence', '' if first is None else first)
        status.add('messages_lost', lost)
        status.add('queue_depth', queued)
        status.add('queue_lag_s', f'{qlag:.3f}')
        status.add('data_lag_s', f'{dlag:.3f}')
        status.add('track_features_published', self.published_track)
        status.add('wheel_revolutions_published', self.published_wheel)
        status.add('windows_failed', self.extractor.windows_failed)
        status.add('stream_restarts', self.extractor.stream_restarts)
        return status


def _sigterm_as_interrupt(_signum: int, _frame: Any) -> None:
    raise KeyboardInterrupt


def main(args: list[str] | None = None) -> int:
    # rclpy's own handlers would shut the context down before we can flush and publish
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    signal.signal(signal.SIGTERM, _sigterm_as_interrupt)
    signal.signal(signal.SIGINT, signal.default_int_handler)  # also when inherited as ignored
    node = None
    rc = 0
    try:
        from rclpy.executors import SingleThreadedExecutor
        node = FeaturesNode()
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        # a bounded wait: with use_sim_time and no /clock no timer wakes the executor, and
        # Python delivers Ctrl-C / SIGTERM only between waits; once /clock stops (end of a run
        # or a replay) the diagnostics go on in wall time, so the last counts are published
        while True:
            executor.spin_once(timeout_sec=0.2)
            node.updater.update_if_clock_stopped()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (ValueError, FileNotFoundError) as exc:
        print(f'[features] error: {exc}', file=sys.stderr)
        rc = 1
    finally:
        if node is not None:
            try:
                node.stop(flush=True)
            except KeyboardInterrupt:
                node.stop(flush=False)
            node.destroy_node()
        rclpy.try_shutdown()
    return rc


if __name__ == '__main__':
    sys.exit(main())
