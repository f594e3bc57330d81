"""``railmon demo``: run the monitoring graph on a scenario, print reports, record a bag.

Starts the recorder, the detector, the features node and the simulator as separate processes
(as ``monitor.launch.py`` would), prints each DefectReport as a table row while the train runs,
then compares the reports with the scenario's ground truth and prints the bag's path.

fea2 (fastener looseness, CA voids) needs a normal-condition reference of the same line: unless
``--reference-bag`` names one, the demo first simulates the scenario's healthy twin
(:func:`rail_features.reference.healthy_twin`: same track and irregularity, no defects, its own
noise draw) into ``<bag>_reference``, a bag the features node reads as ``reference_bag``.

At ``--rate 0`` (as fast as possible: an offline run, like playing a bag) the simulator can
outrun the features node; the demo then gives the features node a queue for every block of the
run, so nothing is dropped and the reports do not depend on the machine's load. At a real-time
rate the on-board queue of the parameter file stays (a node that falls behind drops blocks and
says so). Either way the demo ends with every warning the nodes reported on ``/diagnostics``.
"""
from __future__ import annotations

import argparse
import math
import os
import time
from datetime import datetime
from pathlib import Path
from typing import Any, Mapping, Sequence

import yaml

from rail_bringup.graph import Graph, NodeSpec, missing_executables, wait_until
from rail_msgs_py import topics
from rail_msgs_py.qos import DATA_DEPTH

NODE_PACKAGES = (('rail_sim', 'simulator'), ('rail_features', 'features'),
                 ('rail_detect', 'detector'))


def share_dir() -> Path:
    """rail_bringup's share directory (installed, or the source tree)."""
    try:
        from ament_index_python.packages import get_package_share_directory
        path = Path(get_package_share_directory('rail_bringup'))
        if (path / 'scenarios').is_dir():
            return path
    except (LookupError, ValueError, OSError):
        pass
    return Path(__file__).resolve().parents[2]


def add_parser(subparsers: Any) -> None:
    parser = subparsers.add_parser(
        'demo', help='Run simulator, features and detector on a scenario; print defect reports',
        description=__doc__.splitlines()[0])
    parser.add_argument('--scenario', type=Path, default=None,
                        help='scenario YAML (default: the built-in demo scenario)')
    parser.add_argument('--rate', type=float, default=0.0,
                        help='simulation rate: 1.0 = real time, 0 = as fast as possible '
                             '(default 0)')
    parser.add_argument('--record', type=Path, default=None,
                        help='bag directory to record (default bags/demo_<date-time>)')
    parser.add_argument('--params-file', type=Path, default=None,
                        help='parameter file (default: rail_bringup config/monitor.yaml)')
    parser.add_argument('--reference-bag', type=Path, default=None,
                        help='normal-condition bag of the same line for the features node '
                             '(default: simulate the healthy twin into <bag>_reference)')
    parser.add_argument('--timeout', type=float, default=1800.0,
                        help='give up after this many seconds (default 1800)')
    parser.set_defaults(func=cmd_demo)


def _flat_note(evidence: dict[str, float]) -> str:
    """How a degree read on a vehicle with a flat wheelset treated it ('' without one)."""
    replaced = int(evidence.get('degree_flat_wheelsets_replaced', 0))
    as_is = int(evidence.get('degree_flat_wheelsets_unreplaced', 0))
    parts = [f'{replaced} flat wheelset(s) read from a healthy one'] if replaced else []
    parts += [f'{as_is} flat wheelset(s) read as they are'] if as_is else []
    parts += ['by the model trained with wheel flats'] if evidence.get('degree_flat_model', 0.0) else []
    return f' [{"; ".join(parts)}]' if parts else ''


def _row(d: Any) -> str:
    from rail_msgs_py.mileage import format_mileage
    degree = '' if math.isnan(d.degree) else f'{d.degree:.3g} {d.degree_unit}'
    where = (f'wheelset {d.wheelset} {d.side}' if d.defect_type == 'wheel_flat' else
             f'{format_mileage(d.mileage_start_m)} .. {format_mileage(d.mileage_end_m)}')
    return (f'{d.defect_type:<24} {where:<28} {d.mileage_start_m:>11.1f} {d.mileage_end_m:>11.1f}'
            f'  {degree:<12} L{d.severity_level}  {d.confidence:5.2f}  {d.stage}')


HEADER = (f'{"defect":<24} {"mileage":<28} {"start_m":>11} {"end_m":>11}  {"degree":<12} '
          f'lvl  conf   stage')


def run_blocks(scenario: Any, chunk_s: float) -> int:
    """AxleBoxAcceleration blocks the simulator publishes for ``scenario`` in blocks of ``chunk_s`` s."""
    if not chunk_s > 0:
        raise ValueError(f"simulator parameter 'chunk_s' must be > 0 s; got {chunk_s!r}")
    duration_s = scenario.length_m / (scenario.speed_kmh / 3.6)
    return int(math.ceil(duration_s / chunk_s))


def _simulator_chunk_s(params: Path) -> float:
    """``simulator.chunk_s`` of a parameter file (the node's default 0.1 s when absent)."""
    doc = yaml.safe_load(params.read_text()) or {}
    return float((doc.get('simulator') or {}).get('ros__parameters', {}).get('chunk_s', 0.1))


def wait_for_consumers(node: Any, spin: Any, graph: Any, timeout_s: float) -> int | None:
    """Wait until the detector (its DefectReport publisher) and the features node (its
    TrackFeatures publisher and AxleBoxAcceleration subscription) are up; spins ``node`` meanwhile.

    Returns the number of AxleBoxAcceleration subscribers the simulator must wait for: those
    seen then (features, and the detector when it buffers blocks for degree models) and the
    recorder; None on timeout or when a node exited.
    Raises ForeignGraph when the graph's topics have more publishers than this run's nodes.
    """
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if graph.exited():
            return None
        extra = excess_publishers(node, OWN_BEFORE_TRAIN)
        if extra:
            raise ForeignGraph(extra)
        if (node.count_publishers(topics.DEFECTS) >= 1
                and node.count_publishers(topics.TRACK_FEATURES) >= 1
                and node.count_subscribers(topics.TRACK_FEATURES) >= 1
                and node.count_subscribers(topics.ACCELERATION) >= 2):
            spin(1.0)  # the detector's subscription may be discovered after its publisher
            # + 1: the recorder, which subscribes to a topic once it has a publisher (rosbag2's
            # rule), so only after the simulator starts; counting it makes the simulator wait
            # until every consumer has matched (features, detector and recorder; without it the
            # recorder could match before a slow features node, which then lost the first blocks)
            return node.count_subscribers(topics.ACCELERATION) + 1
        spin(0.2)
    return None


#: The railmon topics a second graph in the same ROS domain would publish on.
GRAPH_TOPICS = (topics.ACCELERATION, topics.TRACK_FEATURES,
                topics.WHEEL_REVOLUTION_FEATURES, topics.DEFECTS,
                topics.GROUND_TRUTH)


class ForeignGraph(RuntimeError):
    """Another graph publishes on this run's topics in its ROS domain (``found``: topic -> the
    publishers beyond this run's own)."""

    def __init__(self, found: Mapping[str, int]) -> None:
        super().__init__(', '.join(f'{t}: {n}' for t, n in found.items()))
        self.found = dict(found)


def excess_publishers(node: Any, own: Mapping[str, int] | None = None,
                      graph_topics: Sequence[str] = GRAPH_TOPICS) -> dict[str, int]:
    """Publishers on the graph's topics beyond ``own`` (topic -> this run's publishers there,
    default none): ``{topic: extra publishers}``."""
    own = own or {}
    return {t: n - own.get(t, 0) for t in graph_topics if (n := node.count_publishers(t)) > own.get(t, 0)}


def foreign_publishers(node: Any, spin: Any, settle_s: float = 3.5, linger_s: float = 5.0,
                       graph_topics: Sequence[str] = GRAPH_TOPICS) -> dict[str, int]:
    """Publishers on the graph's topics before this run starts any node: another graph in the
    same ROS domain, whose messages would mix with this run's (two demos side by side read each
    other's accelerations and both print garbage).

    Spins ``node`` for ``settle_s`` (discovery: Fast DDS announces a participant every 3 s, and
    a first exchange is sometimes missed), then, while some remain, up to ``linger_s`` more (a
    graph that has just stopped leaves the DDS discovery a moment later). Returns ``{topic:
    publishers}`` of those still there (empty: the domain is free). The demo goes on checking
    while it runs (:func:`excess_publishers`), for a graph found later or started later.
    """
    spin(settle_s)
    deadline = time.monotonic() + linger_s
    while True:
        found = excess_publishers(node, None, graph_topics)
        if not found or time.monotonic() >= deadline:
            return found
        spin(0.25)


def foreign_graph_message(found: Mapping[str, int], when: str) -> str:
    """The demo's error for another graph in its ROS domain."""
    domain = os.environ.get('ROS_DOMAIN_ID', '0') or '0'
    return (f'railmon demo: another graph publishes on this run\'s topics in ROS_DOMAIN_ID {domain} {when} ('
            + ', '.join(f'{t}: {n} publisher(s)' for t, n in found.items())
            + '); its messages would mix with this run\'s. Stop it, or give this run a domain '
              'of its own (ROS_DOMAIN_ID=0..232, e.g. ROS_DOMAIN_ID=42 railmon demo ...)')


#: This run's own publishers once its detector and features node are up, and once it runs.
OWN_BEFORE_TRAIN = {topics.DEFECTS: 1, topics.TRACK_FEATURES: 1,
                    topics.WHEEL_REVOLUTION_FEATURES: 1}
OWN_RUNNING = {**OWN_BEFORE_TRAIN, topics.ACCELERATION: 1, topics.GROUND_TRUTH: 1}


def write_reference_bag(scenario: Any, path: Path, chunk_s: float = 0.1) -> int:
    """Simulate the healthy twin of ``scenario`` into an MCAP bag of AxleBoxAcceleration.

    Returns the number of blocks written.
    """
    from rosbags.rosbag2 import StoragePlugin, Writer

    from rail_features.reference import healthy_twin
    from rail_msgs_py.codecs import acceleration_to_msg
    from rail_msgs_py.typestore import rail_typestore
    from rail_sim.streaming import stream_scenario

    store = rail_typestore()
    msgtype = topics.TOPIC_TYPES[topics.ACCELERATION]
    n = 0
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        conn = writer.add_connection(topics.ACCELERATION, msgtype, typestore=store)
        for item in stream_scenario(healthy_twin(scenario), chunk_s):
            b = item.block
            writer.write(conn, b.stamp_ns,
                         store.serialize_cdr(acceleration_to_msg(b, 'rosbags'), msgtype))
            n += 1
    return n


def _int(values: Mapping[str, str], key: str) -> int | None:
    try:
        return int(values[key])
    except (KeyError, TypeError, ValueError):
        return None


def pipeline_drained(statuses: Mapping[str, Mapping[str, str]], simulator: str = 'simulator',
                     features: str = 'features', detector: str = 'detector',
                     allow_lost: bool = False) -> bool:
    """Whether the graph has taken in the whole run, judged from the nodes' latest /diagnostics.

    ``statuses``: status name (``"<node>: <task>"``) -> its key-value pairs. True when the
    features node has received every block the simulator published (its final
    ``blocks_published``), has no block queued and has processed, dropped or refused each one,
    and the detector has seen every feature message the features node published (refused
    windows count as seen; lost ones show in ``windows_missing``, undecodable ones in
    ``bad_messages``). A quiet spell alone is no
    such sign: on a loaded machine the features node can fall seconds behind between reports.
    ``allow_lost``: blocks that never reached the features node (lost in transport) do not
    count; the caller passes it once ``blocks_received`` has stood still for a while.
    """
    sim = statuses.get(f'{simulator}: stream', {})
    fe = statuses.get(f'{features}: pipeline', {})
    det = statuses.get(f'{detector}: input', {})
    published = _int(sim, 'blocks_published')
    received = _int(fe, 'blocks_received')
    done = [_int(fe, k) for k in ('blocks_processed', 'blocks_dropped', 'blocks_rejected')]
    queued = _int(fe, 'queue_depth')
    track_out = _int(fe, 'track_features_published')
    wheel_out = _int(fe, 'wheel_revolutions_published')
    seen = [_int(det, f'{k}_records') for k in ('fea1', 'fea2', 'indices')]
    wheel_seen = _int(det, 'wheel_records')
    missing = (_int(det, 'windows_missing') or 0) + (_int(det, 'bad_messages') or 0)
    if None in (published, received, queued, track_out, wheel_out, wheel_seen) or None in done + seen:
        return False
    return ((received >= published > 0 or allow_lost and received > 0) and queued == 0
            and sum(done) >= received
            and sum(seen) + missing >= track_out and wheel_seen >= wheel_out)


def transport_loss(statuses: Mapping[str, Mapping[str, str]], simulator: str = 'simulator',
                   features: str = 'features') -> str:
    """Say which of the simulator's blocks never reached the features node ('' when none).

    From the nodes' latest /diagnostics: the simulator's ``blocks_published``, the features
    node's ``blocks_received``, ``first_sequence`` (the simulator numbers its blocks from 0, so
    a later first block means the start of the run was lost) and ``messages_lost`` (what the
    middleware reported lost).
    """
    sent = _int(statuses.get(f'{simulator}: stream', {}), 'blocks_published')
    fe = statuses.get(f'{features}: pipeline', {})
    got = _int(fe, 'blocks_received')
    if sent is None or got is None or got >= sent:
        return ''
    text = f'the features node received {got} of the {sent} blocks the simulator published'
    first = _int(fe, 'first_sequence') or 0
    parts = []
    if first > 0:
        parts.append(f'the first {first} never arrived' if first > 1 else
                     'the first never arrived')
    if sent - got - first > 0:
        parts.append(f'{sent - got - first} later ones were lost on the way')
    lost = _int(fe, 'messages_lost') or 0
    parts.append(f'the middleware reported {lost} lost' if lost else
                 'the middleware reported none lost')
    return f"{text} ({'; '.join(parts)})"


def cmd_demo(args: argparse.Namespace) -> int | str:
    share = share_dir()
    nodes_missing = missing_executables(
        [NodeSpec(p, e, e) for p, e in NODE_PACKAGES])
    if nodes_missing:
        return ('railmon demo: node packages missing (not installed or without their node): '
                + ', '.join(nodes_missing))
    scenario = args.scenario or share / 'scenarios' / 'demo.yaml'
    if not scenario.is_file():
        return f'railmon demo: scenario file not found: {scenario}'
    params = args.params_file or share / 'config' / 'monitor.yaml'
    if not params.is_file():
        return f'railmon demo: parameter file not found: {params}'
    from rail_sim.scenario import ScenarioError, load_scenario
    try:
        scen = load_scenario(scenario)
    except ScenarioError as exc:
        return f'railmon demo: {exc}'
    queue_size = None
    # At --rate 0 the accelerations reach the detector directly while the stage-1 reports wait
    # for the features node, which on a loaded machine can fall the whole run behind: the
    # detector then keeps the whole run for the degree models instead of its on-board 1500 m.
    degree_buffer_m = None
    input_queue_depth = None
    if args.rate == 0:
        degree_buffer_m = scen.length_m + 100.0
        # ... and the feature records can come faster than it takes them (about 2 per metre of
        # track: 3 feature sets on 4 wheelsets' 5 m and 20 m grids), so it queues the whole run
        input_queue_depth = max(DATA_DEPTH, int(math.ceil(4.0 * scen.length_m)) + 100)
        try:
            queue_size = max(50, run_blocks(scen, _simulator_chunk_s(params)) + 10)
        except (ValueError, TypeError, AttributeError, yaml.YAMLError) as exc:
            return f'railmon demo: parameter file {params}: {exc}'
    elif args.rate < 0:
        return f'railmon demo: --rate must be >= 0 (0 = as fast as possible); got {args.rate:g}'
    bag = args.record or Path('bags') / f'demo_{datetime.now():%Y_%m_%d-%H_%M_%S}'
    if bag.exists():
        return f"railmon demo: output folder '{bag}' already exists"
    reference = args.reference_bag
    twin = bag.parent / f'{bag.name}_reference'  # where the healthy twin goes without --reference-bag
    if reference is None and twin.exists():
        return f"railmon demo: reference folder '{twin}' already exists"
    if reference is not None and not reference.exists():
        return f'railmon demo: reference bag not found: {reference}'

    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    rclpy.init()
    node = rclpy.create_node('railmon_demo')
    executor = SingleThreadedExecutor()
    executor.add_node(node)

    def spin(seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            executor.spin_once(timeout_sec=min(0.05, max(0.0, end - time.monotonic())))

    foreign = foreign_publishers(node, spin)
    if foreign:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
        return foreign_graph_message(foreign, 'before this run started')

    bag.parent.mkdir(parents=True, exist_ok=True)
    if reference is None:
        reference = twin
        print(f'railmon demo: simulating the healthy twin into {reference} (the features '
              'reference) ...')
        t0 = time.monotonic()
        n = write_reference_bag(scen, reference)
        print(f'railmon demo: reference of {n} blocks in {time.monotonic() - t0:.0f} s')

    from diagnostic_msgs.msg import DiagnosticArray

    from rail_detect.scoring import score_reports
    from rail_msgs.msg import DefectReport, GroundTruth
    from rail_msgs_py import qos
    from rail_msgs_py.codecs import defect_from_msg, ground_truth_from_msg
    from rail_msgs_py.mileage import format_mileage

    print(f'railmon demo: scenario {scen.name} ({scenario}), {scen.vehicle} at '
          f'{scen.speed_kmh:g} km/h over {scen.length_m:g} m from '
          f'{format_mileage(scen.start_mileage_m)}')
    if queue_size is not None:
        print(f'railmon demo: --rate 0: the features node queues up to {queue_size} blocks (the '
              f'whole run), the detector up to {input_queue_depth} feature records, and it keeps '
              f'{degree_buffer_m:g} m of accelerations for the degree models, so none is dropped')
    reports: dict[str, Any] = {}
    truth: list[Any] = []

    report_messages = [0]

    def on_report(msg: Any) -> None:
        report_messages[0] += 1
        d = defect_from_msg(msg)
        key = d.defect_id or f'{len(reports)}'
        old = reports.get(key)
        # a row per new defect, and again when a degree model attaches its degree
        if old is None or (math.isnan(old.degree) and not math.isnan(d.degree)):
            print(_row(d))
        reports[key] = d

    node.create_subscription(DefectReport, topics.DEFECTS, on_report, qos.LATCHED.to_rclpy())
    warnings: dict[str, tuple[int, str]] = {}  # status name -> latest non-OK (level, message)
    statuses: dict[str, dict[str, str]] = {}  # status name -> its latest key-value pairs

    def on_diagnostics(msg: Any) -> None:
        for st in msg.status:
            level = st.level[0] if isinstance(st.level, (bytes, bytearray)) else int(st.level)
            if level != 0:
                warnings[st.name] = (level, st.message)
            statuses[st.name] = {kv.key: kv.value for kv in st.values}

    node.create_subscription(DiagnosticArray, topics.DIAGNOSTICS, on_diagnostics,
                             qos.DIAGNOSTICS.to_rclpy())
    node.create_subscription(GroundTruth, topics.GROUND_TRUTH,
                             lambda m: truth.append(ground_truth_from_msg(m)),
                             qos.GROUND_TRUTH.to_rclpy())
    log_dir = bag.parent / f'{bag.name}_logs'
    rc = 0
    foreign_msg = ''
    with Graph(log_dir=log_dir) as graph:
        from rail_bringup.cli.run import resolve_executable
        graph.start('recorder', [resolve_executable('rail_bringup', 'railmon'), 'bag', 'record',
                                 '-a', '-o', str(bag)])
        # Node-specific values of the parameter file win over `-p` overrides (which apply to
        # every node), so the demo's own values go into a second, later parameter file.
        log_dir.mkdir(parents=True, exist_ok=True)
        overrides = log_dir / 'demo_parameters.yaml'
        features = {'reference_bag': str(Path(reference).resolve())}
        if queue_size is not None:
            features['queue_size'] = queue_size
        detector = {'reference_bag': str(Path(reference).resolve())}
        if degree_buffer_m is not None:
            detector['degree_buffer_m'] = degree_buffer_m
        if input_queue_depth is not None:
            detector['input_queue_depth'] = input_queue_depth
        overrides.write_text(yaml.safe_dump({
            'features': {'ros__parameters': features},
            'detector': {'ros__parameters': detector}}))
        common = (params, overrides)
        graph.start(NodeSpec('rail_detect', 'detector', 'detector', common))
        graph.start(NodeSpec('rail_features', 'features', 'features', common))
        # The detector loads its models and the features node its reference first (seconds, more
        # on a loaded machine): the train starts when both are up, so neither misses a block.
        try:
            accel_listeners = wait_for_consumers(node, spin, graph, args.timeout)
        except ForeignGraph as exc:
            accel_listeners, foreign_msg = None, foreign_graph_message(exc.found, 'as its nodes started')
        if foreign_msg:
            rc = 1
        elif accel_listeners is None:
            rc = 1
            print(f'railmon demo: the features and detector nodes did not come up in '
                  f'{args.timeout:g} s (or exited: {graph.exited()}); logs in {log_dir}')
        else:
            sim_params = log_dir / 'demo_simulator.yaml'
            sim_params.write_text(yaml.safe_dump({'simulator': {'ros__parameters': {
                'scenario': str(scenario.resolve()), 'rate': float(args.rate),
                # the first block goes out when every consumer seen here has discovered it
                'wait_for_subscribers': accel_listeners, 'wait_timeout_s': 120.0}}}))
            print(HEADER)
            graph.start(NodeSpec('rail_sim', 'simulator', 'simulator', (params, sim_params)))
            deadline = time.monotonic() + args.timeout
            while graph.wait_for('simulator', timeout=0) is None:
                spin(0.2)
                dead = {n: c for n, c in graph.exited().items() if n != 'simulator'}
                if dead:
                    rc = 1
                    print(f'railmon demo: node(s) exited early: {dead}; logs in {log_dir}')
                    break
                if time.monotonic() > deadline:
                    rc = 1
                    print(f'railmon demo: timed out after {args.timeout:g} s')
                    break
                extra = excess_publishers(node, OWN_RUNNING)
                if extra:
                    rc, foreign_msg = 1, foreign_graph_message(extra, 'while this run ran')
                    break
            sim_rc = graph.exited().get('simulator')
            if sim_rc not in (None, 0):
                rc = 1
                print(f'railmon demo: simulator failed with exit code {sim_rc}; '
                      f'see {log_dir / "simulator.log"}')
        # let the features node and the detector take in the rest of the run (on a loaded
        # machine they can be many seconds behind the simulator), then the last reports settle
        if rc == 0:
            last: list[Any] = [None]
            received = [None, time.monotonic()]  # features' blocks_received, since when

            def settled() -> bool:
                spin(1.0)
                if {n for n in graph.exited() if n != 'simulator'}:
                    return True
                got = statuses.get('features: pipeline', {}).get('blocks_received')
                if got != received[0]:
                    received[:] = [got, time.monotonic()]
                # blocks the features node has not received for 10 s are lost on the way
                lost_ok = time.monotonic() - received[1] > 10.0
                now = (report_messages[0], repr(sorted(statuses.items())))
                done = pipeline_drained(statuses, allow_lost=lost_ok) and now == last[0]
                last[0] = now
                return done

            t0 = time.monotonic()
            if not wait_until(settled, timeout=args.timeout, interval=0.0):
                rc = 1
                print(f'railmon demo: the features and detector nodes had not taken in the whole '
                      f'run after {args.timeout:g} s; the reports below are partial')
            loss = transport_loss(statuses)
            if loss:
                print(f'railmon demo: {loss}')
            dead = {n: c for n, c in graph.exited().items() if n != 'simulator'}
            if dead:
                rc = 1
                print(f'railmon demo: node(s) exited early: {dead}; logs in {log_dir}')
            elif time.monotonic() - t0 > 10.0:
                print(f'railmon demo: the graph took {time.monotonic() - t0:.0f} s more to take in '
                      'the run (a loaded machine)')
    executor.shutdown()
    node.destroy_node()
    rclpy.try_shutdown()
    if foreign_msg:  # the reports would mix both graphs' data
        return f'{foreign_msg}; the bag so far: {bag}'

    print()
    for name, (level, message) in sorted(warnings.items()):
        word = {1: 'WARN', 2: 'ERROR', 3: 'STALE'}.get(level, str(level))
        print(f'diagnostics {word}: {name}: {message}')
    if not reports:
        print('no defect reports')
    else:  # the latest version of each report: spans grow and levels change by updates
        print(f'final reports ({len(reports)}, the latest update of each):')
        print(HEADER)
        for d in sorted(reports.values(), key=lambda r: (r.mileage_start_m, r.defect_type)):
            print(_row(d))
        print()
    if truth:
        score = score_reports(list(reports.values()), truth[-1])
        print('comparison with the ground truth:')
        for o in score.outcomes:
            t, r = o.truth, o.report
            what = (t or r).defect_type
            where = (f'wheelset {t.wheelset} {t.side}' if t and what == 'wheel_flat' else
                     f'{format_mileage(t.mileage_start_m)}' if t else
                     f'{format_mileage(r.mileage_start_m)}')
            err = '' if o.mileage_error_m is None else f'  mileage error {o.mileage_error_m:.1f} m'
            if o.kind == 'hit' and t is not None and r is not None and not math.isnan(r.degree):
                true = {'mm': 'depth_mm', 'count': 'count', 'm': 'length_m',
                        'rad': 'angle_rad'}.get(r.degree_unit)
                if true in t.params:
                    err += (f'  degree {r.degree:.3g} {r.degree_unit} ({r.stage}; true '
                            f'{t.params[true]:.3g})')
            depth = r.evidence.get('depth_estimate_mm') if r is not None else None
            if o.kind == 'hit' and depth is not None:
                err += f', stage-1 depth estimate {depth:.3f} mm'
            if o.kind == 'hit' and r is not None:
                err += _flat_note(r.evidence)
            print(f'  {o.kind:<12} {what:<24} {where}{err}')
        print(f'  {score.hits} hit, {score.misses} missed, {score.false_alarms} false alarm, '
              f'{score.duplicates} duplicate')
    else:
        print('no ground truth received')
    print(f'bag: {bag}')
    print(f'reference bag: {reference}')
    return rc
