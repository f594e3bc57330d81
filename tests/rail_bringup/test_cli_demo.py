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
