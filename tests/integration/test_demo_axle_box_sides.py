"""The graph on a stream with one sensor per axle box (scenario ``axle_box_sides``): the
simulator publishes left / right channels, the features node averages the two boxes into the
wheelset's track signal, the detector reads the degrees from them, and the bag records the
sided channels. Every defect of the short demo is hit, with no false alarm, and the degree
models read the sided stream. (The degrees themselves may differ from the one-sensor run by a
class: the mean of two boxes carries less measurement noise than one sensor, and stage 1 places
the spans a little differently. On this run both read 4 of the 5 loose fasteners.)"""
from __future__ import annotations

import re
import subprocess
import sys

import pytest
import yaml

pytestmark = [pytest.mark.ros, pytest.mark.slow]

SCENARIO = {   # test_demo.py's short demo, with one sensor per axle box
    'name': 'demo_sides', 'vehicle': 'CRH3', 'vehicle_id': 'CRH3-5001', 'speed_kmh': 300, 'sampling_hz': 10000,
    'seed': 1, 'axle_box_sides': True,
    'track': {'type': 'crts2_slab', 'length_m': 300, 'start_mileage_m': 123400,
              'irregularity': {'psd': 'chinese_hsr', 'seed': 7}},
    'noise': {'white_percent': 3},
    'defects': [
        {'type': 'fastener_looseness', 'start_m': 100, 'count': 5, 'rail': 'left'},
        {'type': 'ca_mortar_disengagement', 'start_m': 200, 'length_m': 3.25},
        {'type': 'wheel_flat', 'wheelset': 2, 'side': 'left', 'length_mm': 60, 'depth_mm': 0.08}],
}


def test_a_stream_with_a_sensor_per_axle_box_gives_the_same_reports(tmp_path):
    from rosbags.highlevel import AnyReader

    from rail_bringup.graph import NodeSpec, missing_executables

    missing = missing_executables([NodeSpec('rail_sim', 'simulator', 'simulator'),
                                   NodeSpec('rail_features', 'features', 'features'),
                                   NodeSpec('rail_detect', 'detector', 'detector')])
    if missing:
        pytest.skip(f'nodes not installed: {missing}')
    path = tmp_path / 'demo_sides.yaml'
    path.write_text(yaml.safe_dump(SCENARIO))
    bag = tmp_path / 'bags' / 'demo'
    proc = subprocess.run([sys.executable, '-m', 'rail_bringup.cli.main', 'demo', '--scenario', str(path),
                           '--rate', '0', '--record', str(bag), '--timeout', '900'],
                          capture_output=True, text=True, timeout=1500)
    out = proc.stdout + proc.stderr
    assert proc.returncode == 0, out
    m = re.search(r'(\d+) hit, (\d+) missed, (\d+) false alarm, (\d+) duplicate', out)
    assert m and tuple(map(int, m.groups())) == (3, 0, 0, 0), out
    assert re.search(r'hit +fastener_looseness .* degree \d+ count \(resnet; true 5\)', out), out
    assert re.search(r'hit +ca_mortar_disengagement .* degree [\d.]+ m \(resnet; true 3.25\)', out), out
    with AnyReader([bag]) as reader:
        conn, _, raw = next(m for m in reader.messages() if m[0].topic == '/rail/axlebox/acceleration')
        first = reader.deserialize(raw, conn.msgtype)
    assert len(first.channels) == 16 and list(first.channels[:4]) == ['wheelset_1/left/vertical', 'wheelset_1/left/lateral',
                                        'wheelset_1/right/vertical', 'wheelset_1/right/lateral']
