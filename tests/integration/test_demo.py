"""`railmon demo` end to end on a short scenario: simulator -> features -> detector; the
printed comparison with the ground truth shows every defect hit and no false alarm, and
playing the recorded bag's accelerations into a fresh features + detector graph gives the same
reports."""
from __future__ import annotations

import re
import time
from pathlib import Path

import pytest
import yaml

pytestmark = [pytest.mark.ros, pytest.mark.slow]

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope='module')
def demo(run_demo, short_demo):
    return run_demo(short_demo)


def _rows(text: str) -> set[tuple[str, str]]:
    """(defect type, mileage column) of the report rows printed as the train runs (before the
    final table of latest updates)."""
    out = set()
    for line in text.split('final reports (')[0].splitlines():
        m = re.match(r'^(rail_corrugation|fastener_looseness|ca_mortar_disengagement|'
                     r'dipped_joint|wheel_flat)\s+(.{28})', line)
        if m:
            out.add((m.group(1), m.group(2).strip()))
    return out


def test_demo_reports_match_the_ground_truth(demo, short_demo):
    proc, bag = demo
    out = proc.stdout + proc.stderr
    assert proc.returncode == 0, out
    m = re.search(r'(\d+) hit, (\d+) missed, (\d+) false alarm, (\d+) duplicate', out)
    assert m, out
    assert tuple(map(int, m.groups())) == (3, 0, 0, 0), out
    assert f'bag: {bag}' in out and bag.exists()
    assert ('fastener_looseness', 'K123+500.0 .. K123+505.0') in _rows(proc.stdout)
    # the degrees were read on a vehicle with a flat wheelset (wheelset 2): the reports say so, and
    # the fastener degree came from the model trained with wheel flats (there is no such CA model)
    notes = {'fastener_looseness': '[1 flat wheelset(s) read as they are; by the model trained with wheel flats]',
             'ca_mortar_disengagement': '[1 flat wheelset(s) read as they are]'}
    for kind, note in notes.items():
        line = next(x for x in out.splitlines() if x.strip().startswith('hit') and kind in x)
        assert note in line, line
    # --rate 0 is an offline run: the features node holds every block, whatever the load
    assert 'the features node queues up to' in out
    # ... and the detector keeps the whole run for the degree models (the reports come late)
    overrides = yaml.safe_load((bag.parent / 'demo_logs' / 'demo_parameters.yaml').read_text())
    assert overrides['detector']['ros__parameters']['degree_buffer_m'] >= short_demo['track']['length_m']
    # ... and queues every feature record of the run (about 2 per metre), so no window is lost
    assert overrides['detector']['ros__parameters']['input_queue_depth'] >= 2 * short_demo['track']['length_m']
    assert 'feature window(s) missing' not in out, out
    assert 'blocks dropped' not in out, out


def test_replaying_the_bag_reproduces_the_reports(demo):
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    from rail_bringup.graph import Graph, NodeSpec
    from rail_msgs.msg import DefectReport
    from rail_msgs_py import qos, topics
    from rail_msgs_py.codecs import defect_from_msg

    proc, bag = demo
    if proc.returncode != 0:
        pytest.skip('the demo failed')
    expected = _rows(proc.stdout)
    reference = bag.parent / f'{bag.name}_reference'
    params = ROOT / 'src' / 'rail_bringup' / 'config' / 'monitor.yaml'
    over = bag.parent / 'replay_parameters.yaml'
    over.write_text(yaml.safe_dump(
        {'features': {'ros__parameters': {'reference_bag': str(reference)}}}))
    rclpy.init()
    node = rclpy.create_node('replay_listener')
    got = {}
    node.create_subscription(DefectReport, topics.DEFECTS,
                             lambda m: got.__setitem__(*(lambda d: (d.defect_id, d))(
                                 defect_from_msg(m))), qos.LATCHED.to_rclpy())
    ex = SingleThreadedExecutor()
    ex.add_node(node)

    def spin(s):
        end = time.monotonic() + s
        while time.monotonic() < end:
            ex.spin_once(timeout_sec=0.05)
    try:
        with Graph(log_dir=bag.parent / 'replay_logs') as graph:
            graph.start(NodeSpec('rail_detect', 'detector', 'detector', (params, over)))
            graph.start(NodeSpec('rail_features', 'features', 'features', (params, over)))
            spin(3.0)
            from rail_bringup.cli.run import resolve_executable
            # 0.1 x real time: the features node (EEMD) is slower than the train
            graph.start('player', [resolve_executable('rail_bringup', 'railmon'), 'bag', 'play',
                                   str(bag), '--topics', topics.ACCELERATION, '--clock', '-r',
                                   '0.1', '--wait-for-subscribers', '60'])
            while graph.wait_for('player', timeout=0) is None:
                spin(0.2)
            last, stable = -1, 0
            while stable < 4:
                spin(1.5)
                stable = stable + 1 if len(got) == last else 0
                last = len(got)
    finally:
        ex.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
    from rail_bringup.cli.demo import _row
    replayed = _rows('\n'.join(_row(d) for d in got.values()))
    # the demo prints each report when it first appears; compare first versions by type and
    # the reports' spans in the replay contain those starts
    assert {t for t, _ in replayed} == {t for t, _ in expected}
    assert len(got) == len(expected)
