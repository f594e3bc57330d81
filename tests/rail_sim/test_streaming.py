"""Streaming a scenario: exact block sizes, the same samples as a whole run, ground truth."""
from __future__ import annotations

import numpy as np
import pytest

from rail_sim.scenario import parse_scenario
from rail_sim.simulate import simulate
from rail_sim.streaming import ground_truth, simulation_config, stream_scenario

SCENARIO = {
    'name': 'stream', 'vehicle': 'CRH3', 'speed_kmh': 300, 'sampling_hz': 2500, 'seed': 2,
    'track': {'type': 'crts2_slab', 'length_m': 50, 'start_mileage_m': 1000,
              'irregularity': {'psd': 'chinese_hsr', 'seed': 1}},
    'noise': {'white_percent': 2},
    'defects': [{'type': 'ca_mortar_disengagement', 'start_m': 40, 'length_m': 1.3},
                {'type': 'dipped_joint', 'start_m': 35, 'length_m': 1.0, 'angle_rad': 0.01,
                 'rail': 'right'}]}


@pytest.fixture(scope='module')
def scenario():
    return parse_scenario(SCENARIO)


def test_stream_equals_the_whole_run_in_blocks_of_exactly_chunk_samples(scenario):
    blocks = [b.block for b in stream_scenario(scenario, chunk_s=0.1)]
    whole = simulate(simulation_config(scenario))
    sizes = [b.samples for b in blocks]
    assert all(n == 250 for n in sizes[:-1]) and 0 < sizes[-1] <= 250
    data = np.concatenate([b.data for b in blocks], axis=1)
    np.testing.assert_array_equal(data[0::2], whole.acc_vertical.astype(np.float32))
    np.testing.assert_array_equal(data[1::2], whole.acc_lateral.astype(np.float32))
    starts = np.cumsum([0] + sizes[:-1])
    np.testing.assert_allclose([b.mileage_m for b in blocks],
                               1000 + whole.mileage_m[0, starts], atol=1e-9)


def test_ground_truth_has_absolute_mileages(scenario):
    truth = ground_truth(scenario)
    ca, dip = truth.defects
    assert (ca.mileage_start_m, ca.mileage_end_m) == (1040.0, pytest.approx(1041.3))
    assert dip.defect_type == 'dipped_joint' and dip.side == 'right'
    assert dip.params['angle_rad'] == 0.01
    assert truth.track_end_mileage_m == 1050 and truth.speed_mps == pytest.approx(300 / 3.6)


def test_a_track_shorter_than_the_vehicle_is_refused(scenario):
    short = parse_scenario({**SCENARIO, 'defects': [],
                            'track': {**SCENARIO['track'], 'length_m': 20}})
    with pytest.raises(ValueError, match='too short'):
        simulation_config(short)


def test_one_sensor_per_axle_box_streams_left_and_right_channels_of_the_same_run(scenario):
    """``axle_box_sides``: four channels per wheelset, each the axle box's own reading of the same
    run; the features' track signal (the mean of the two boxes) is the wheelset's."""
    from dataclasses import replace

    from rail_msgs_py.channels import stream_channels

    quiet = replace(scenario, noise_white_percent=0.0)
    sided = [b.block for b in stream_scenario(replace(quiet, axle_box_sides=True), chunk_s=0.1)]
    plain = [b.block for b in stream_scenario(quiet, chunk_s=0.1)]
    assert sided[0].channels == stream_channels(4, True)
    assert sided[0].channels[:4] == ('wheelset_1/left/vertical', 'wheelset_1/left/lateral',
                                     'wheelset_1/right/vertical', 'wheelset_1/right/lateral')
    assert [b.mileage_m for b in sided] == [b.mileage_m for b in plain]
    x = np.concatenate([b.data for b in sided], axis=1).astype(float).reshape(4, 2, 2, -1)
    y = np.concatenate([b.data for b in plain], axis=1).astype(float).reshape(4, 2, -1)
    scale = np.abs(y).max()
    np.testing.assert_allclose(x.mean(axis=1), y, atol=1e-6 * scale)
    np.testing.assert_array_equal(x[:, 0, 1], x[:, 1, 1])           # no noise: the boxes move together laterally
    assert np.abs(x[:, 0, 0] - x[:, 1, 0]).max() > 1e-3 * scale     # the roll parts them vertically
    with pytest.raises(ValueError, match='axle_box_sides'):
        parse_scenario({**SCENARIO, 'axle_box_sides': 'yes'})
    assert parse_scenario({**SCENARIO, 'axle_box_sides': True}).to_mapping()['axle_box_sides'] is True
    assert 'axle_box_sides' not in scenario.to_mapping()
