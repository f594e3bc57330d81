"""Seed-ensemble training wall time: members one after another (jobs 1) vs side by side (jobs N).

Dataset: ``--n`` random spans (default 400) of shape (4 wheelsets, 5 channels, 512 samples), 20
classes (the CA-void model's input and class count); the shipped CA settings (width 8, FC 64-32,
head_positions 16, batch 8, one torch thread per process), ``--epochs`` epochs without early
stopping. Trains a ``--members`` ensemble with :func:`rail_detect.degree_pipeline.train_degree`
once with ``jobs=1`` and once with ``jobs=--jobs`` (the reference is the first run), checks the
two ensembles give the same outputs and prints wall seconds and the ratio.

Run: ``.venv/bin/python benchmarks/detect_ensemble_training.py [--members 4] [--jobs 2] [--epochs 3]``
"""

from __future__ import annotations

import argparse
import os
import time
from dataclasses import replace

import numpy as np
import torch

from rail_detect.degree_data import DegreeData, DegreeSpanConfig
from rail_detect.degree_pipeline import DegreeTrainSettings, train_degree


def _data(n: int) -> DegreeData:
    rng = np.random.default_rng(0)
    y = np.arange(n) % 20
    X = rng.standard_normal((n, 4, 5, 512)).astype(np.float32)
    X[:, :, 3] += 0.1 * y[:, None, None].astype(np.float32)
    return DegreeData(defect="ca_void", X=X, y=y, degree=0.325 * (y + 1), vehicle=np.array(["CRH3"] * n),
                      run_id=np.array([f"r{i}" for i in range(n)]), speed_kmh=np.full(n, 300.0),
                      irregularity_seed=np.arange(n, dtype=np.uint64), wavelength_m=np.zeros((n, 4)),
                      fs_hz=10_000.0, config=DegreeSpanConfig(samples=512))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=400, help="spans in the dataset")
    ap.add_argument("--members", type=int, default=4)
    ap.add_argument("--jobs", type=int, default=os.cpu_count() or 2)
    ap.add_argument("--epochs", type=int, default=3)
    args = ap.parse_args()
    data = _data(args.n)
    st = DegreeTrainSettings(width=8, fc_dims=(64, 32), head_positions=16, epochs=args.epochs,
                             patience=args.epochs + 1, batch_size=8, ensemble=args.members, num_threads=1)
    print(f"torch {torch.__version__}; {args.n} spans x (4, 5, 512), {args.members} members, "
          f"{args.epochs} epochs each, {os.cpu_count()} CPUs")
    rows, outs = [], []
    for jobs in (1, args.jobs):
        t0 = time.perf_counter()
        model, _ = train_degree(data, settings=replace(st, jobs=jobs))
        rows.append((f"jobs {jobs}", time.perf_counter() - t0))
        with torch.no_grad():
            outs.append(model(torch.as_tensor(data.X[:32])).numpy())
    same = np.array_equal(outs[0], outs[1])
    ref = rows[0][1]
    print(f"{'run':12s} {'wall s':>8s} {'ratio to jobs 1':>16s}")
    for name, s in rows:
        print(f"{name:12s} {s:8.1f} {s / ref:16.3f}")
    print(f"same ensemble outputs: {same}")


if __name__ == "__main__":
    main()
