"""`railmon demo` on the built-in scenario of loose fasteners met by a vehicle with a flat wheel:
the detector judges the wheelset flat, and the fastener degree comes from the model trained with
wheel flats and reads the count (the shipped models alone read 15 for 8 here, README_degree)."""
from __future__ import annotations

import re
from pathlib import Path

import pytest
import yaml

pytestmark = [pytest.mark.ros, pytest.mark.slow]

SCENARIO = (Path(__file__).resolve().parents[2] / 'src' / 'rail_bringup' / 'scenarios'
            / 'fastener_looseness_wheel_flat.yaml')


def test_loose_fasteners_on_a_vehicle_with_a_flat_wheel_read_their_count(run_demo):
    scenario = yaml.safe_load(SCENARIO.read_text())
    proc, _ = run_demo(scenario)
    out = proc.stdout + proc.stderr
    assert proc.returncode == 0, out
    m = re.search(r'(\d+) hit, (\d+) missed, (\d+) false alarm, (\d+) duplicate', out)
    assert m and tuple(map(int, m.groups())) == (2, 0, 0, 0), out
    line = next(x for x in out.splitlines() if x.strip().startswith('hit') and 'fastener_looseness' in x)
    assert 'by the model trained with wheel flats' in line, line
    count = float(re.search(r'degree (\d+) count', line).group(1))
    truth = next(d['count'] for d in scenario['defects'] if d['type'] == 'fastener_looseness')
    assert abs(count - truth) <= 1, line


def test_a_deep_flat_on_crh2_raises_no_support_false_alarm(run_demo):
    """On CRH2 a 0.3 mm flat on wheelset 3 makes its bogie partner, wheelset 4, vote CA mortar
    disengagement in most support windows; with two marginal votes of the other bogie that was
    a false CA report at K123+545. The partner's persistent vote now counts as its vehicle's
    background (`vehicle_background_cells`), and the loose fasteners are still found."""
    scenario = yaml.safe_load(SCENARIO.read_text())
    scenario.update(name='flat_crh2_deep', vehicle='CRH2')
    next(d for d in scenario['defects'] if d['type'] == 'wheel_flat')['depth_mm'] = 0.3
    proc, _ = run_demo(scenario)
    out = proc.stdout + proc.stderr
    assert proc.returncode == 0, out
    m = re.search(r'(\d+) hit, (\d+) missed, (\d+) false alarm, (\d+) duplicate', out)
    assert m and tuple(map(int, m.groups())) == (2, 0, 0, 0), out
