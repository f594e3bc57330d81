"""Dataset generation with the real coupled model on tiny runs: labels, shapes, seeds,
parallel == serial, Dask == local, and a killed generation resumes to the same result."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from rail_sim.dataset.factory import generate
from rail_sim.dataset.store import Dataset
from rail_sim.dataset.sweep import RUN_START_M, SweepConfig

TINY = {'name': 'tiny', 'seed': 3, 'vehicles': ['CRH3'], 'psds': ['chinese_hsr'],
        'speeds_kmh': [350], 'seeds_per_speed': 1, 'sampling_hz': 2500,
        'track': {'length_m': 6.0, 'defect_start_m': 1.0},
        'defects': {'fastener_looseness': {'count': [1, 3], 'rail': 'left'},
                    'ca_mortar_disengagement': {'length_m': [0.65]}}}


def _arrays(root: Path) -> dict[str, np.ndarray]:
    with Dataset(root) as ds:
        return {s.run_id: ds[i].accel for i, s in enumerate(ds.specs)}


@pytest.fixture(scope='module')
def reference(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp('ref') / 'ds'
    generate(SweepConfig.from_mapping(TINY), out, shard_size=1, workers=1, progress=False)
    return out


def test_generated_runs_have_labels_shapes_and_twins(reference):
    with Dataset(reference) as ds:
        assert ds.complete and len(ds) == 4
        labels = sorted(s.label for s in ds.specs)
        assert labels == ['ca_mortar_disengagement', 'fastener_looseness', 'fastener_looseness',
                          'normal']
        expected_n = round(6.0 / (350 / 3.6) * 2500)
        for i, spec in enumerate(ds.specs):
            run = ds[i]
            assert run.accel.dtype == np.float32 and run.accel.shape[0] == 8
            assert abs(run.accel.shape[1] - expected_n) <= 2
            assert run.channels[:2] == ('wheelset_1/vertical', 'wheelset_1/lateral')
            assert np.all(np.isfinite(run.accel))
            assert run.start_mileage_m == pytest.approx(RUN_START_M, abs=0.1)
            if spec.defect is not None:
                twin = ds[ds.twin_of(i)]
                assert twin.accel.shape == run.accel.shape
                assert spec.defect['start_m'] == RUN_START_M + 1.0
        fast = [s for s in ds.specs if s.label == 'fastener_looseness']
        assert sorted(s.degree for s in fast) == [1.0, 3.0]


def test_a_defect_changes_the_response_and_its_twin_does_not(reference):
    with Dataset(reference) as ds:
        for i, spec in enumerate(ds.specs):
            if spec.defect is None:
                continue
            diff = ds[i].accel - ds[ds.twin_of(i)].accel
            assert np.abs(diff).max() > 0  # the defect is felt


def test_parallel_generation_equals_serial(reference, tmp_path):
    generate(SweepConfig.from_mapping(TINY), tmp_path / 'ds', shard_size=1, workers=2,
             progress=False)
    a, b = _arrays(reference), _arrays(tmp_path / 'ds')
    assert a.keys() == b.keys()
    for k in a:
        np.testing.assert_array_equal(a[k], b[k])


def test_a_killed_generation_resumes_to_the_same_result(reference, tmp_path):
    cfg_path = tmp_path / 'sweep.yaml'
    cfg_path.write_text(yaml.safe_dump(TINY))
    out = tmp_path / 'ds'
    cmd = [sys.executable, '-m', 'rail_bringup.cli.main', 'dataset', 'generate', '--config',
           str(cfg_path), '--out', str(out), '--shard-size', '1', '--workers', '1',
           '--no-progress']
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    manifest = out / 'manifest.json'
    deadline = time.monotonic() + 300
    while time.monotonic() < deadline:
        if manifest.exists():
            shards = json.loads(manifest.read_text())['shards']
            if sum(s is not None for s in shards) >= 1:
                break
        time.sleep(0.05)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    with Dataset(out) as ds:
        written = sum(s is not None for s in ds.manifest['shards'])
    assert 1 <= written, 'no shard was written before the kill'
    report = generate(SweepConfig.from_mapping(TINY), out, shard_size=1, workers=1,
                      progress=False)
    assert report.shards_skipped == written and report.shards_skipped + \
        report.shards_written == 4
    a, b = _arrays(reference), _arrays(out)
    for k in a:
        np.testing.assert_array_equal(a[k], b[k])


def test_dask_cluster_gives_the_same_dataset(reference, tmp_path):
    distributed = pytest.importorskip('distributed')
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:
        generate(SweepConfig.from_mapping(TINY), tmp_path / 'ds', shard_size=2,
                 scheduler=cluster.scheduler_address, progress=False)
    a, b = _arrays(reference), _arrays(tmp_path / 'ds')
    for k in a:
        np.testing.assert_array_equal(a[k], b[k])


def test_a_sweep_with_axle_box_sides_stores_them_after_the_usual_channels(reference, tmp_path):
    """The first eight channels are the dataset without the option, to the bit; the axle boxes
    follow, left then right per wheelset, and average to the wheelset centre."""
    out = tmp_path / 'sides'
    generate(SweepConfig.from_mapping({**TINY, 'axle_box_sides': True}), out, shard_size=2, workers=1,
             progress=False)
    plain = _arrays(reference)
    with Dataset(out) as ds:
        assert len(ds) == 4
        for i, spec in enumerate(ds.specs):
            run = ds[i]
            assert run.channels[8:10] == ('wheelset_1/left/vertical', 'wheelset_1/right/vertical')
            assert run.channels[14:] == ('wheelset_4/left/vertical', 'wheelset_4/right/vertical')
            assert run.accel.shape[0] == 16
            np.testing.assert_array_equal(run.accel[:8], plain[spec.run_id])
            centre = 0.5 * (run.accel[8::2].astype(float) + run.accel[9::2])
            np.testing.assert_allclose(centre, run.accel[0:8:2], atol=1e-5 * np.abs(run.accel[0:8:2]).max())


def test_a_run_with_a_wheel_flat_carries_its_impacts_on_that_wheelset(tmp_path):
    """The flat recurs every revolution on its own wheelset: against the same run without it (its
    twin is flat-free), that wheelset's vertical response grows most, its bogie partner's next
    (through the bogie frame), the other bogie's little."""
    sweep = {**TINY, 'name': 'tiny_flat', 'track': {'length_m': 12.0, 'defect_start_m': 1.0},
             'defects': {'ca_mortar_disengagement': {'length_m': [0.65]}},
             'wheel_flats': {'fraction': 1.0, 'length_mm': 60, 'depth_mm': 0.5, 'wheelsets': [3]}}
    generate(SweepConfig.from_mapping(sweep), tmp_path / 'ds', shard_size=1, workers=1, progress=False)
    with Dataset(tmp_path / 'ds') as ds:
        i = next(k for k, s in enumerate(ds.specs) if s.defect is not None)
        spec, run, twin = ds.specs[i], ds[i], ds[ds.twin_of(i)]
        assert spec.wheel_flat['wheelset'] == 3 and ds.specs[ds.twin_of(i)].wheel_flat is None
        vertical = [run.channels.index(f'wheelset_{w}/vertical') for w in (1, 2, 3, 4)]
        gain = [np.std(run.accel[c] - twin.accel[c]) / np.std(twin.accel[c]) for c in vertical]
    assert gain[2] > 1.5 * gain[3] and gain[3] > 3 * max(gain[0], gain[1]), gain
