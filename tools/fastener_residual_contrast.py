#!/usr/bin/env python
"""How much of a loose-fastener group's axle-box residual is the vehicle, and how much the track?

    python tools/fastener_residual_contrast.py [--out FILE.json] [--workers 2]

Simulates (rail_sim, no measurement noise, 40 m runs as the degree sweeps) groups of 3 and 8 loose
fasteners on both rails, 6 m into the run, at 275 / 300 / 325 km/h on three track realisations
(irregularity seeds 11-13), for CRH3 and CRH2 on the same tracks, and each run's healthy twin. The
residual is the measured minus the twin's vertical (or lateral) acceleration of the four wheelsets,
read on a 1 cm distance grid from 1 m before to 11 m after the group's start. It prints, over the
18 (speed, track, count) cases:

* ``vehicle misfit``: ``||r_CRH2 - g r_CRH3|| / ||r_CRH2||`` with the best scalar ``g`` (same track);
* ``track misfit``: the same between two tracks of one vehicle (vertical);
* the CRH2 / CRH3 ratio of residual RMS, and that ratio over the ratio of the healthy runs' RMS,
  which is what is left of the vehicle's amplitude after ``reference_rms_normalise``.

A misfit of 0 means a scaled copy, 1 an uncorrelated waveform.
"""
from __future__ import annotations

import argparse
import itertools
import json
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

START_M = 36.0                     # the sweeps' RUN_START_M (30 m) + defect_start_m (6 m)
SPEEDS_KMH = (275.0, 300.0, 325.0)
SEEDS = (11, 12, 13)
COUNTS = (3, 8)
VEHICLES = ('CRH3', 'CRH2')
GRID_M = np.arange(START_M - 1.0, START_M + 11.0, 0.01)


def _simulate(args: tuple[str, float, int, int]) -> tuple[tuple, np.ndarray]:
    from rail_sim.simulate import SimulationConfig, simulate
    vehicle, speed, seed, count = args
    defects = () if count == 0 else (
        {'type': 'fastener_looseness', 'start_m': START_M, 'count': count, 'rail': 'both'},)
    r = simulate(SimulationConfig(vehicle=vehicle, speed_kmh=speed, length_m=40, start_m=30.0,
                                  psd='chinese_hsr', irregularity_seed=seed, defects=defects,
                                  rate_hz=10000.0, noise_percent=0.0))
    m = r.mileage_m.astype(float)
    # (channel, wheelset, GRID_M): vertical and lateral accelerations on the distance grid, m/s^2
    grid = np.stack([np.stack([np.interp(GRID_M, m[w], acc[w]) for w in range(acc.shape[0])])
                     for acc in (r.acc_vertical, r.acc_lateral)])
    return args, grid


def _misfit(a: np.ndarray, b: np.ndarray) -> float:
    g = float(np.sum(a * b) / np.sum(a * a))
    return float(np.linalg.norm(b - g * a) / np.linalg.norm(b))


def _rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(x ** 2)))


def contrast(workers: int = 1) -> list[dict]:
    """One row per (speed, seed, count); see the module docstring."""
    grid = list(itertools.product(VEHICLES, SPEEDS_KMH, SEEDS, (0,) + COUNTS))
    with ProcessPoolExecutor(workers) as ex:
        runs = dict(ex.map(_simulate, grid))

    def residual(veh: str, speed: float, seed: int, count: int, ch: int) -> np.ndarray:
        return runs[(veh, speed, seed, count)][ch] - runs[(veh, speed, seed, 0)][ch]

    rows = []
    for speed, seed, count in itertools.product(SPEEDS_KMH, SEEDS, COUNTS):
        row: dict = {'speed_kmh': speed, 'seed': seed, 'count': count}
        for name, ch in (('vertical', 0), ('lateral', 1)):
            a, b = residual('CRH3', speed, seed, count, ch), residual('CRH2', speed, seed, count, ch)
            ratio = _rms(b) / _rms(a)
            ref = _rms(runs[('CRH2', speed, seed, 0)][ch]) / _rms(runs[('CRH3', speed, seed, 0)][ch])
            row[name] = {'vehicle_misfit': _misfit(a, b), 'rms_ratio': ratio, 'reference_rms_ratio': ref,
                         'rms_ratio_after_reference_normalise': ratio / ref}
        other = SEEDS[(SEEDS.index(seed) + 1) % len(SEEDS)]
        row['track_misfit_vertical'] = {v: _misfit(residual(v, speed, seed, count, 0), residual(v, speed, other, count, 0))
                                        for v in VEHICLES}
        rows.append(row)
    return rows


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[1])
    p.add_argument('--out', type=Path, help='write the rows as JSON')
    p.add_argument('--workers', type=int, default=1)
    a = p.parse_args(argv)
    rows = contrast(a.workers)
    if a.out:
        a.out.write_text(json.dumps(rows, indent=1))

    def span(vals: list[float]) -> str:
        return f'{np.median(vals):.2f} ({min(vals):.2f}-{max(vals):.2f})'
    print(f'{len(rows)} cases; median (min-max)')
    for ch in ('vertical', 'lateral'):
        print(f'{ch:9s} vehicle misfit {span([r[ch]["vehicle_misfit"] for r in rows])}, '
              f'CRH2/CRH3 RMS {span([r[ch]["rms_ratio"] for r in rows])}, '
              f'after the reference normalisation {span([r[ch]["rms_ratio_after_reference_normalise"] for r in rows])}')
    for v in VEHICLES:
        print(f'{v} on another track: vertical misfit {span([r["track_misfit_vertical"][v] for r in rows])}')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
