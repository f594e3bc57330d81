"""Graph-level fixtures: run ``railmon demo`` on a scenario mapping in its own folder."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path
from typing import Any, Callable

import pytest
import yaml


@pytest.fixture(scope='module')
def short_demo() -> dict[str, Any]:
    """The short demo scenario (300 m): loose fasteners, a CA void and a flat wheel."""
    return {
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


@pytest.fixture(scope='module')
def run_demo(tmp_path_factory) -> Callable[[dict[str, Any]], tuple[subprocess.CompletedProcess, Path]]:
    """``run_demo(scenario)``: the demo's process result and its bag directory (skips when the
    nodes are not installed)."""
    from rail_bringup.graph import NodeSpec, missing_executables

    missing = missing_executables([NodeSpec('rail_sim', 'simulator', 'simulator'),
                                   NodeSpec('rail_features', 'features', 'features'),
                                   NodeSpec('rail_detect', 'detector', 'detector')])
    if missing:
        pytest.skip(f'nodes not installed: {missing}')

    def run(scenario: dict[str, Any]) -> tuple[subprocess.CompletedProcess, Path]:
        tmp = tmp_path_factory.mktemp(scenario['name'])
        path = tmp / f"{scenario['name']}.yaml"
        path.write_text(yaml.safe_dump(scenario))
        bag = tmp / 'bags' / 'demo'
        proc = subprocess.run([sys.executable, '-m', 'rail_bringup.cli.main', 'demo', '--scenario', str(path),
                               '--rate', '0', '--record', str(bag), '--timeout', '900'],
                              capture_output=True, text=True, timeout=1500)
        return proc, bag

    return run
