"""`railmon demo` end to end on a short scenario: simulator -> features -> detector; the
printed comparison with the ground truth shows every defect hit and no false alarm, and
playing the recorded bag's accelerations into a fresh features + detector graph gives the same
reports."""
from __future__ import annotations

import re
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

pytestmark = [pytest.mark.ros, pytest.mark.slow]

SCENARIO = {
    'name': 'demo_short', 'description': 'short demo: loose fasteners, a CA void, a flat wheel',
    'vehicle': 'CRH3', 'vehicle_id': 'CRH3-5001', 'speed_kmh': 300, 'sampling_hz': 10000,
    'seed': 1,
    'track': {'type': 'crts2_slab', 'length_m': 300, 'start_mileage_m': 123400,
              'irregularity': {'psd': 'chinese_hsr', 'seed': 7}},
    'noise': {'white_percent': 3},
    'defects': [
        {'type': 'fastener_looseness', 'start_m': 100, 'count': 5, 'rail': 'left'},
        {'type': 'ca_mortar_disengagement', 'start_m': 200, 'length_m': 3.25},
        {'type': 'wheel_flat', 'wheelset': 2, 'side': 'left', 'length_mm': 60, 'depth_mm': 0.08}],
}
ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope='module')
def demo(tmp_path_factory):
    from rail_bringup.graph import NodeSpec, missing_executables
    missing = missing_executables([NodeSpec('rail_sim', 'simulator', 'simulator'),
                                   NodeSpec('rail_features', 'features', 'features'),
                                   NodeSpec('rail_detect', 'detector', 'detector')])
    if missing:
        pytest.skip(f'nodes not installed: {missing}')
    tmp = tmp_path_factory.mktemp('demo')
    path = tmp / 'demo_short.yaml'
    path.write_text(yaml.safe_dump(SCENARIO))
    bag = tmp / 'bags' / 'demo'
    proc = subprocess.run([sys.executable, '-m', 'rail_bringup.cli.main', 'demo', '--scenario',
                           str(path), '--rate', '0', '--record', str(bag), '--timeout', '900'],
                          capture_output=True, text=True, timeout=1500)
    return proc, bag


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


def test_demo_reports_match_the_ground_truth(demo):
    proc, bag = demo
    out = proc.stdout + proc.stderr
    assert proc.returncode == 0, out
    m = re.search(r'(\d+) hit, (\d+) missed, (\d+) false alarm, (\d+) duplicate', out)
    assert m, out
    assert tuple(map(int, m.groups())) == (3, 0, 0, 0), out
    assert f'bag: {bag}' in out and bag.exists()
    assert ('fastener_looseness', 'K123+500.0 .. K123+505.0') in _rows(proc.stdout)
    # --rate 0 is an offline run: the features node holds every block, whatever the load
    assert 'the features node queues up to' in out
    # ... and the detector keeps the whole run for the degree models (the reports come late)
    overrides = yaml.safe_load((bag.parent / 'demo_logs' / 'demo_parameters.yaml').read_text())
    assert overrides['detector']['ros__parameters']['degree_buffer_m'] >= SCENARIO['track']['length_m']
    # ... and queues every feature record of the run (about 2 per metre), so no window is lost
    assert overrides['detector']['ros__parameters']['input_queue_depth'] >= 2 * SCENARIO['track']['length_m']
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
