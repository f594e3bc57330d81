"""The graph on a stream with one sensor per axle box (scenario ``axle_box_sides``): the
simulator publishes left / right channels, the features node averages the two boxes into the
wheelset's track signal, the detector reads the degrees from them, and the bag records the
sided channels. Every defect of the short demo is hit, with no false alarm, and the degree
models read the sided stream. (The degrees themselves may differ from the one-sensor run by a
class: the mean of two boxes carries less measurement noise than one sensor, and stage 1 places
the spans a little differently. On this run both read 4 of the 5 loose fasteners.)"""
from __future__ import annotations

import re

import pytest

pytestmark = [pytest.mark.ros, pytest.mark.slow]

def test_a_stream_with_a_sensor_per_axle_box_gives_the_same_reports(run_demo, short_demo):
    from rosbags.highlevel import AnyReader

    proc, bag = run_demo({**short_demo, 'name': 'demo_sides', 'axle_box_sides': True})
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
