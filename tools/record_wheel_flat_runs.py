#!/usr/bin/env python
"""Record ``extra.wheel_flat_runs`` in degree model files trained before it was recorded.

    python tools/record_wheel_flat_runs.py STAGE2.pt [STAGE3.pt ...] --out DIR [--suffix _wheel_flat]

A stage-2 file's count is found from its training runs (``rail_detect.degree_pipeline.
with_wheel_flat_runs``: its dataset must be on disk); a stage-3 file takes the count of the
stage-2 file given with it whose vehicle is its source vehicle (the runs it learnt labels from).
Each file is written to ``DIR/<stem><suffix>.pt`` with its weights unchanged.
"""
from __future__ import annotations

import argparse
from dataclasses import replace
from pathlib import Path

from rail_detect.degree_pipeline import with_wheel_flat_runs
from rail_detect.model_store import load_torch_model, save_torch_model


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[1])
    p.add_argument("models", nargs="+", type=Path)
    p.add_argument("--out", required=True, type=Path)
    p.add_argument("--suffix", default="")
    a = p.parse_args(argv)
    loaded = [(path, *load_torch_model(path)) for path in a.models]
    counts: dict[str, int] = {}
    out = []
    for path, model, meta in loaded:
        if meta.model_kind.startswith("stage2_degree/"):
            meta = with_wheel_flat_runs(meta)
            counts[meta.vehicle_type] = meta.extra["wheel_flat_runs"]
        out.append((path, model, meta))
    a.out.mkdir(parents=True, exist_ok=True)
    for path, model, meta in out:
        if meta.model_kind.startswith("stage3_degree/"):
            src = meta.extra["source_vehicle_type"]
            if src not in counts:
                raise SystemExit(f"{path}: give the stage-2 model of its source vehicle {src} with it")
            meta = replace(meta, extra={**meta.extra, "wheel_flat_runs": counts[src]})
        dest = a.out / f"{path.stem}{a.suffix}.pt"
        save_torch_model(dest, model, meta)
        print(f"{dest}: wheel_flat_runs {meta.extra['wheel_flat_runs']}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
