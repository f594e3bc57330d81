"""`railmon demo` helpers: at --rate 0 the features queue holds the whole run; bad input is named."""
from __future__ import annotations

import argparse
from pathlib import Path

import pytest

from rail_bringup.cli import demo
from rail_sim.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[2]
SHARE = ROOT / 'src' / 'rail_bringup'


def test_run_blocks_counts_the_simulators_blocks_of_the_builtin_scenario():
    scen = load_scenario(SHARE / 'scenarios' / 'demo.yaml')
    # 2000 m at 300 km/h is 24 s: 240 blocks of 0.1 s, an upper bound (the simulator stops when
    # the wheelsets, which start inside the track, run out of it: 237 blocks)
    assert scen.length_m == 2000 and scen.speed_kmh == 300
    assert demo.run_blocks(scen, 0.1) == 240
    assert demo.run_blocks(scen, 0.25) == 96


def test_run_blocks_rejects_a_non_positive_chunk():
    scen = load_scenario(SHARE / 'scenarios' / 'demo.yaml')
    with pytest.raises(ValueError, match="'chunk_s' must be > 0"):
        demo.run_blocks(scen, 0.0)


def test_chunk_of_the_parameter_file(tmp_path):
    assert demo._simulator_chunk_s(SHARE / 'config' / 'monitor.yaml') == 0.1
    p = tmp_path / 'p.yaml'
    p.write_text('features: {ros__parameters: {queue_size: 5}}\n')
    assert demo._simulator_chunk_s(p) == 0.1  # the node's default
    p.write_text('simulator: {ros__parameters: {chunk_s: 0.05}}\n')
    assert demo._simulator_chunk_s(p) == 0.05


def _args(tmp_path, **kw):
    ns = dict(scenario=None, rate=0.0, record=tmp_path / 'bags' / 'd', params_file=None,
              reference_bag=None, timeout=10.0)
    ns.update(kw)
    return argparse.Namespace(**ns)


def test_negative_rate_is_refused_before_anything_runs(tmp_path, monkeypatch):
    monkeypatch.setattr(demo, 'missing_executables', lambda specs: [])
    msg = demo.cmd_demo(_args(tmp_path, rate=-1.0))
    assert isinstance(msg, str) and '--rate must be >= 0' in msg
    assert not (tmp_path / 'bags').exists()


def test_bad_chunk_in_the_parameter_file_is_named(tmp_path, monkeypatch):
    monkeypatch.setattr(demo, 'missing_executables', lambda specs: [])
    p = tmp_path / 'p.yaml'
    p.write_text('simulator: {ros__parameters: {chunk_s: 0}}\n')
    msg = demo.cmd_demo(_args(tmp_path, params_file=p))
    assert isinstance(msg, str) and str(p) in msg and 'chunk_s' in msg
    assert not (tmp_path / 'bags').exists()


def test_the_comparison_says_how_a_degree_treated_a_flat_wheelset():
    assert demo._flat_note({'degree_confidence': 0.5}) == ''
    assert demo._flat_note({'degree_flat_wheelsets_unreplaced': 1.0}) == ' [1 flat wheelset(s) read as they are]'
    assert demo._flat_note({'degree_flat_wheelsets_unreplaced': 1.0, 'degree_flat_model': 1.0}) == \
        ' [1 flat wheelset(s) read as they are; by the model trained with wheel flats]'
    assert demo._flat_note({'degree_flat_wheelsets_replaced': 1.0, 'degree_wheelset_2_read_from': 1.0}) == \
        ' [1 flat wheelset(s) read from a healthy one]'


class _FakeNode:
    """count_publishers from a script: {topic: [counts at successive calls]} (last one repeats)."""

    def __init__(self, script):
        self.script = {t: list(v) for t, v in script.items()}

    def count_publishers(self, topic):
        counts = self.script.get(topic, [0])
        return counts.pop(0) if len(counts) > 1 else counts[0]


def test_foreign_publishers_waits_for_a_graph_that_is_leaving_and_names_one_that_stays():
    spun = []
    leaving = _FakeNode({'/rail/defects': [1, 1, 0]})
    assert demo.foreign_publishers(leaving, spun.append, settle_s=0.0, linger_s=5.0) == {}
    assert spun[0] == 0.0 and len(spun) == 3  # settle, then two short waits until it left
    staying = _FakeNode({'/rail/axlebox/acceleration': [2], '/rail/defects': [1]})
    assert demo.foreign_publishers(staying, lambda s: None, settle_s=0.0, linger_s=0.0) == {
        '/rail/axlebox/acceleration': 2, '/rail/defects': 1}
    assert demo.foreign_publishers(_FakeNode({}), lambda s: None, settle_s=0.0) == {}


def test_publishers_beyond_the_runs_own_are_another_graphs():
    node = _FakeNode({'/rail/defects': [2], '/rail/features/track': [1], '/rail/axlebox/acceleration': [1]})
    assert demo.excess_publishers(node, demo.OWN_BEFORE_TRAIN) == {'/rail/defects': 1,
                                                                   '/rail/axlebox/acceleration': 1}
    assert demo.excess_publishers(node, {**demo.OWN_RUNNING, '/rail/defects': 2}) == {}


def test_a_graph_found_while_the_nodes_start_stops_the_wait():
    class _Graph:
        def exited(self):
            return {}

    node = _FakeNode({'/rail/defects': [1, 2]})  # the own detector, then a second one
    with pytest.raises(demo.ForeignGraph) as info:
        demo.wait_for_consumers(node, lambda s: None, _Graph(), timeout_s=5.0)
    assert info.value.found == {'/rail/defects': 1}


@pytest.mark.ros
def test_a_demo_refuses_to_start_beside_another_graph_in_its_ros_domain(tmp_path, monkeypatch):
    """Two graphs in one ROS domain hear each other's topics: the second demo names the
    publishers and the domain, and writes nothing."""
    import os
    import signal
    import subprocess
    import sys

    pytest.importorskip('rclpy')
    other = subprocess.Popen([sys.executable, '-c', (
        'import time, rclpy\n'
        'from rail_msgs.msg import DefectReport\n'
        'rclpy.init(); n = rclpy.create_node("other_graph")\n'
        'n.create_publisher(DefectReport, "/rail/defects", 10)\n'
        'print("ready", flush=True); time.sleep(60)\n')],
        stdout=subprocess.PIPE, text=True, env=os.environ.copy())
    try:
        assert other.stdout.readline().strip() == 'ready'
        monkeypatch.setattr(demo, 'missing_executables', lambda specs: [])
        msg = demo.cmd_demo(_args(tmp_path))
        assert isinstance(msg, str), msg
        assert '/rail/defects: 1 publisher(s)' in msg
        assert f"ROS_DOMAIN_ID {os.environ['ROS_DOMAIN_ID']}" in msg
        assert not (tmp_path / 'bags').exists()
    finally:  # SIGINT: rclpy shuts down and the DDS participant says it leaves the domain
        other.send_signal(signal.SIGINT)
        try:
            other.wait(timeout=10)
        except subprocess.TimeoutExpired:
            other.kill()
            other.wait()
