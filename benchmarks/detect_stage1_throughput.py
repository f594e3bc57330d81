"""Throughput of the stage-1 streaming detector as a multiple of real time, on one core.

The shipped stage-1 models read the records the features library makes of a simulated run: a
CRH2 at ``--speed-kmh`` over ``--track-m`` of slab track with loose fasteners and a 0.3 mm flat on
wheelset 3, whose bogie partner then reads CA mortar disengagement in most support windows (the
vehicle-background rule's case). Simulation and features are set-up, not timed. The records go
through the detector with the vehicle-background rule on (the default) and off
(``vehicle_background_cells=0``), so the run also prints what the rule costs and what it changes.

Measured: CPU time of the calling process (``time.process_time``, BLAS pinned to one thread),
best of ``--repeats``. Ratio = the run's duration / CPU time (real time is 1).

    .venv/bin/python benchmarks/detect_stage1_throughput.py [--track-m 500] [--speed-kmh 300]
"""
from __future__ import annotations

import os

os.environ.setdefault('OMP_NUM_THREADS', '1')
os.environ.setdefault('OPENBLAS_NUM_THREADS', '1')
os.environ.setdefault('MKL_NUM_THREADS', '1')

import argparse  # noqa: E402
import time  # noqa: E402
import warnings  # noqa: E402
from pathlib import Path  # noqa: E402

SCENARIO = Path(__file__).resolve().parents[1] / 'src' / 'rail_bringup' / 'scenarios' / 'fastener_looseness_wheel_flat.yaml'


def scenario(track_m: float, speed_kmh: float):
    """The built-in scenario of loose fasteners met by a flat wheel, on CRH2 with the flat 0.3 mm
    deep (the case of a false CA report without the rule); the fasteners mid-track."""
    import yaml

    from rail_sim.scenario import parse_scenario

    d = yaml.safe_load(SCENARIO.read_text())
    d.update(name='bench_stage1', vehicle='CRH2', speed_kmh=speed_kmh)
    d['track']['length_m'] = track_m
    for defect in d['defects']:
        if defect['type'] == 'wheel_flat':
            defect['depth_mm'] = 0.3
        else:
            defect['start_m'] = 0.5 * track_m
    return parse_scenario(d, str(SCENARIO))


def make_records(scen) -> list:
    """The features library's records of the run (TrackFeatureVector and WheelRevolutions), in order."""
    from rail_features.pipeline import FeatureConfig, FeatureExtractor
    from rail_features.reference import TrackReference, healthy_twin
    from rail_sim.streaming import stream_scenario

    reference = TrackReference.from_blocks(item.block for item in stream_scenario(healthy_twin(scen)))
    ex = FeatureExtractor(FeatureConfig(), reference)
    out = []
    for item in stream_scenario(scen):
        out += ex.push(item.block)
    return out + ex.flush()


def run(models, records, config) -> tuple[float, list[str], int]:
    """CPU s, the final reports' types, the windows the rule turned."""
    from rail_detect.detector import StreamingDetector

    det = StreamingDetector(models, config)
    t0 = time.process_time()
    latest = {}
    for r in records:
        got = det.on_track_features(r) if hasattr(r, 'feature_set') else det.on_wheel_revolutions(r)
        latest.update((d.defect_id, d.defect_type) for d in got)
    latest.update((d.defect_id, d.defect_type) for d in det.flush())
    return time.process_time() - t0, sorted(latest.values()), det.background_windows


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    p.add_argument('--track-m', type=float, default=500.0, help='track simulated (m)')
    p.add_argument('--speed-kmh', type=float, default=300.0)
    p.add_argument('--repeats', type=int, default=3)
    a = p.parse_args(argv)
    from rail_detect.detector import DetectorConfig
    from rail_detect.stage1_model import Stage1Models

    warnings.simplefilter('ignore', UserWarning)  # wavelet-packet level capping, per window
    models = Stage1Models.load()
    scen = scenario(a.track_m, a.speed_kmh)
    print(f'simulating {a.track_m:g} m (and its healthy twin) and computing its features ...', flush=True)
    records = make_records(scen)
    duration = a.track_m / (a.speed_kmh / 3.6)
    print(f'stage-1 detector, shipped models {models.version}: {len(records)} records over '
          f'{a.track_m:g} m ({duration:.1f} s at {a.speed_kmh:g} km/h), one core, best of {a.repeats}')
    print(f"{'vehicle background':<20} {'CPU s':>8} {'records/s':>10} {'x real time':>12} {'turned':>7}  reports")
    best = {}
    for label, cells in (('on (20 cells)', 20), ('off', 0)):
        cfg = DetectorConfig(vehicle_background_cells=cells)
        runs = [run(models, records, cfg) for _ in range(a.repeats)]
        cpu = min(r[0] for r in runs)
        best[label] = cpu
        print(f'{label:<20} {cpu:8.3f} {len(records) / cpu:10.0f} {duration / cpu:12.1f} {runs[0][2]:7d}  '
              f'{", ".join(runs[0][1])}')
    print(f"rule on / off CPU time: x{best['on (20 cells)'] / best['off']:.3f}")
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
