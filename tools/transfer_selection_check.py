#!/usr/bin/env python
"""Would deep embedded validation have chosen between each shipped stage-3 model and its source?

    python tools/transfer_selection_check.py [--models DIR] [--defects ca_void ...] [--workers 2] [--C 0.1 1 10]
                                             [--json OUT] [--record-out DIR]

For every stage-3 file of ``--models`` (default: the shipped models) and the stage-2 model it was
adapted from, both candidates ("not transfer": the source model; "adapted": the stage-3 model) are read
by :func:`rail_detect.degree_pipeline.transfer_choice` (deep embedded validation), as `railmon train
stage3` reads them:

- labelled source validation: the source vehicle's held-out runs (275 / 325 km/h, exact start), the
  candidate's 0-1 loss there and its adaptation features (an ensemble: its members' features side by side);
- unlabelled target: the target vehicle's training runs (the other speeds), the candidate's features.

No target label is read for the choice. The target vehicle's held-out runs (exact start, one read)
then say which candidate was better: the check is whether the lower DEV risk names it. The data are
those of the shipped models' report (README_degree, Rebuild, report_shipped); about 5 min on 2 cores.
"""
from __future__ import annotations

import argparse
import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch

DATA = {"corrugation": ["data/degree_medium", "data/degree_corrugation", "data/degree_corrugation_short"],
        "fastener_looseness": ["data/degree_large_fastener", "data/degree_fastener_one_rail"],
        "ca_void": ["data/degree_ca_anywhere"]}
HELD_OUT_KMH = (275.0, 325.0)


def main(argv: list[str] | None = None) -> int:
    from rail_detect.degree_data import build_degree_data, held_out_split
    from rail_detect.degree_estimator import DegreeEstimator
    from rail_detect.degree_estimator import source_model_of
    from rail_detect.degree_pipeline import transfer_choice
    from rail_detect.degree_training import predict_labels
    from rail_detect.model_store import save_torch_model

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--models", default=None, help="model directory (default: the shipped models)")
    p.add_argument("--defects", nargs="+", default=list(DATA), choices=list(DATA))
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--C", type=float, nargs="+", default=None,
                   help="inverse L2 strengths of the domain classifier (default: transfer_choice's, 0.1 1 10)")
    p.add_argument("--json", default=None, help="write the readings here")
    p.add_argument("--record-out", default=None, metavar="DIR",
                   help="write each stage-3 file to DIR with its choice recorded (extra.transfer_choice, as "
                        "railmon train stage3 records it; weights unchanged)")
    args = p.parse_args(argv)
    torch.set_num_threads(1)

    est = DegreeEstimator.from_directory(args.models)
    cache: dict = {}

    def data(defect, model, vehicle):
        span = est.span_config(model)
        span = replace(span, sampling_hz=float(model.metadata.sampling_rate_hz))
        gains = {vehicle: est.gain_of(model)} if span.gain_normalise else None
        key = (defect, span, vehicle, None if gains is None else model.path.name)
        if key not in cache:
            d = build_degree_data(DATA[defect], defect, span, vehicles=[vehicle], workers=args.workers,
                                  progress=False, gains=gains)
            tr, te = held_out_split(d, HELD_OUT_KMH)
            cache[key] = (d.subset(tr), d.subset(te))
        return cache[key]

    rows = []
    for m3 in [m for m in est.models if m.stage == 3 and m.defect in args.defects]:
        src, how = source_model_of(m3, est.models)
        if src is None:
            print(f"{m3.path.name}: no source model ({how})")
            continue
        sv, tv = m3.metadata.extra["source_vehicle_type"], m3.metadata.vehicle_type
        _, source_val = data(m3.defect, src, sv)
        target_train, target_test = data(m3.defect, m3, tv)
        choice = transfer_choice(src.model, m3.model, source_val, target_train,
                                 **({} if args.C is None else {"C": args.C}))
        chosen = choice["chosen"]
        truth = {name: float(np.mean(predict_labels(model, target_test.centred().X) == target_test.y))
                 for name, model in (("not transfer", src.model), ("adapted", m3.model))}
        better = max(truth, key=truth.get) if truth["adapted"] != truth["not transfer"] else "tie"
        row = {"stage3": m3.path.name, "source": src.path.name, "matched_by": how, "direction": f"{sv}->{tv}",
               "n_target_test": len(target_test), "better_on_target": better, "target_accuracy": truth,
               "transfer_choice": choice, "chosen": chosen}
        rows.append(row)
        if args.record_out:
            Path(args.record_out).mkdir(parents=True, exist_ok=True)
            save_torch_model(Path(args.record_out) / m3.path.name, m3.model,
                             replace(m3.metadata, extra={**m3.metadata.extra, "transfer_choice": choice}))
        print(f"{m3.defect:18s} {sv}->{tv}: target accuracy not transfer {100 * truth['not transfer']:6.2f} %, "
              f"adapted {100 * truth['adapted']:6.2f} % | DEV estimate "
              + " | ".join(f"C {c}: " + ", ".join(
                  f"{k} {100 * (1 - v['risk']):6.2f} % (source {100 * (1 - v['source_risk']):6.2f} %, "
                  f"ESS {v['effective_sample_size']:5.1f} of {v['n_source']})" for k, v in e.items())
                  + f" -> {choice['chosen_at_C'][c]}" for c, e in choice["estimates"].items())
              + f" | chosen: {chosen}; better: {better}", flush=True)
    right = sum(r["chosen"] == r["better_on_target"] for r in rows)
    ties = sum(r["better_on_target"] == "tie" for r in rows)
    print(f"DEV named the better candidate in {right} of {len(rows) - ties} pairs ({ties} ties)")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump({"rows": rows}, fh, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
