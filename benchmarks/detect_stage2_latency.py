"""Stage-2 inference latency per span on one CPU core, against the Table-13 baselines, same run.

One span = the 4 wheelsets x 5 channels x L samples of ``degree_input.build_degree_input``
(default L = 2048 over a 20 m span, i.e. ~1 cm spacing). Timed, with ``torch.set_num_threads(1)``
and batch size 1 (one span at a time, as in the detector node):

- ``input``: building the tensor from raw records (10 kHz, 250 km/h -> 2880 samples per wheelset);
- ``forward``: the network in eval mode under ``torch.inference_mode``;
- for the proposed network (default size), the one-wheelset ablation, and the CNN / plain
  ResNet / RNN / LSTM baselines of the same depth.

Prints the median and 90th percentile in ms, the ratio to the proposed network and to the goal
(<= 20 ms per span for stage 2).

``--shipped`` also times ``DegreeEstimator.estimate`` end to end with the shipped models (cutting
the span from 0.1 s AccelerationBlocks of a simulated 10 kHz CRH3 run, wavelength estimate and
gain normalisation of the corrugation model included), one defect type per row, with the
number of networks in the model (a seed ensemble runs each member) and of the start-shifted
reads it averages (``--start-shifts``, default ``DEFAULT_START_SHIFTS_M``: one read; with more,
beside one read of the same model in the same run);
then the forward pass alone of the node's inference copy (``rail_detect.inference``: BatchNorm
folded, native convolutions) against the network as trained, on the same inputs.

Run: ``.venv/bin/python benchmarks/detect_stage2_latency.py [--length 2048] [--repeats 50]``
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch

from rail_detect.degree_input import build_degree_input
from rail_detect.ensemble import ensemble_members
from rail_detect.resnet1d import MultiWheelsetResNet1d, count_layers
from rail_detect.sequence_baselines import make_baseline

GOAL_MS = 20.0


def _time(fn, repeats: int) -> tuple[float, float]:
    for _ in range(3):
        fn()
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    ts_ms = np.array(ts) * 1e3
    return float(np.median(ts_ms)), float(np.percentile(ts_ms, 90))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--length", type=int, default=2048, help="samples per span (L)")
    ap.add_argument("--repeats", type=int, default=50)
    ap.add_argument("--classes", type=int, default=20, help="output classes (20 = CA void length)")
    ap.add_argument("--shipped", action="store_true", help="also time the shipped models end to end")
    ap.add_argument("--start-shifts", type=float, nargs="+", default=None, metavar="M",
                    help="with --shipped: start shifts (m) averaged by the models trained for an uncertain start")
    args = ap.parse_args()
    torch.set_num_threads(1)
    torch.manual_seed(0)
    L = args.length

    rng = np.random.default_rng(0)
    fs, v, span = 10_000.0, 250 / 3.6, 20.0
    n = int(span * fs / v) + 2
    meas, ref = rng.normal(size=(4, 2, n)), rng.normal(size=(4, 2, n))
    med_in, p90_in = _time(lambda: build_degree_input(meas, ref, fs, v, 0.13, span, samples=L), args.repeats)

    models = {
        "proposed (4 wheelsets)": MultiWheelsetResNet1d(args.classes),
        "proposed (1 wheelset)": MultiWheelsetResNet1d(args.classes, n_wheelsets=1),
        "CNN": make_baseline("cnn", args.classes),
        "plain ResNet": make_baseline("resnet", args.classes),
        "RNN": make_baseline("rnn", args.classes),
        "LSTM": make_baseline("lstm", args.classes),
    }
    print(f"torch {torch.__version__}, threads={torch.get_num_threads()}, span input (nw, 5, {L}), batch 1")
    print(f"input build (4 x 2 x {n} samples -> 4 x 5 x {L}): median {med_in:.2f} ms, p90 {p90_in:.2f} ms")
    rows = []
    for name, m in models.items():
        m.eval()
        x = torch.randn(1, m.n_wheelsets, 5, L)
        with torch.inference_mode():
            med, p90 = _time(lambda: m(x), args.repeats)
        params = sum(p.numel() for p in m.parameters())
        rows.append((name, med, p90, params, count_layers(m)["total"]))
    ref_ms = rows[0][1]
    print(f"{'model':24s} {'median ms':>10s} {'p90 ms':>8s} {'params':>9s} {'layers':>6s} "
          f"{'/proposed':>9s} {'(in+fwd)/goal':>13s}")
    for name, med, p90, params, layers in rows:
        print(f"{name:24s} {med:10.2f} {p90:8.2f} {params:9d} {layers:6d} {med / ref_ms:9.2f} "
              f"{(med + med_in) / GOAL_MS:13.2f}")
    total = rows[0][1] + med_in
    print(f"stage 2 per span (input + proposed forward): {total:.2f} ms; goal <= {GOAL_MS:.0f} ms: "
          f"{'met' if total <= GOAL_MS else 'NOT met'}")
    if args.shipped:
        _shipped(args.repeats, args.start_shifts)


def _shipped(repeats: int, start_shifts_m: list[float] | None = None) -> None:
    import tempfile

    from rail_detect.degree_data import wheelset_span_records
    from rail_detect.degree_estimator import DegreeEstimator
    from rail_msgs_py.codecs import AccelerationBlock
    from rail_sim.dataset.factory import generate
    from rail_sim.dataset.store import Dataset
    from rail_sim.dataset.sweep import SweepConfig

    sweep = {"name": "latency", "seed": 1, "vehicles": ["CRH3"], "psds": ["chinese_hsr"], "speeds_kmh": [300],
             "seeds_per_speed": 1, "sampling_hz": 10000, "track": {"length_m": 52, "defect_start_m": 8},
             "healthy_twins": True,
             "defects": {"rail_corrugation": {"depth_mm": [0.08], "wavelength_m": [0.13], "length_m": 6}}}
    est = DegreeEstimator.from_directory(start_shifts_m=start_shifts_m)
    once = DegreeEstimator.from_directory(start_shifts_m=[0.0])
    with tempfile.TemporaryDirectory() as tmp:
        generate(SweepConfig.from_mapping(sweep), tmp, workers=1, progress=False, shard_size=4)
        with Dataset(tmp) as ds:
            i = next(k for k, sp in enumerate(ds.specs) if sp.label == "rail_corrugation")
            run, spec, twin = ds[i], ds.specs[i], ds[ds.twin_of(i)]
    chunk = int(run.sample_rate_hz / 10)
    blocks = [AccelerationBlock(data=run.accel[:, j:j + chunk], channels=run.channels,
                                sample_rate_hz=run.sample_rate_hz,
                                mileage_m=run.start_mileage_m + run.speed_mps * j / run.sample_rate_hz,
                                speed_mps=run.speed_mps, wheelset_offsets_m=run.wheelset_offsets_m, sequence=k,
                                vehicle_type="CRH3")
              for k, j in enumerate(range(0, run.accel.shape[1], chunk))]
    start = float(spec.defect["start_m"])
    print(f"shipped models, DegreeEstimator.estimate on {len(blocks)} blocks of 0.1 s (CRH3, 300 km/h):")
    for defect in ("corrugation", "fastener_looseness", "ca_void"):
        m, _, _ = est.select(defect, "CRH3")
        lo, hi = est.span_of(defect, start, "CRH3")  # the span with its margins
        ref = wheelset_span_records(twin.accel, twin.sample_rate_hz, twin.speed_mps, twin.start_mileage_m,
                                    twin.wheelset_offsets_m, lo, hi - lo)
        med, p90 = _time(lambda: est.estimate(defect, start, blocks, ref, reference_speed_mps=twin.speed_mps),
                         max(5, repeats // 5))
        k = len(ensemble_members(m.model))
        reads = len(est.shifts_of(m))
        line = (f"  {defect:20s} {m.path.name:32s} {k} network{'s' if k > 1 else ' '} x {reads} read"
                f"{'s' if reads > 1 else ' '} median {med:7.2f} ms, p90 {p90:7.2f} ms, /goal {med / GOAL_MS:5.2f}")
        if reads > 1:
            med1, _ = _time(lambda: once.estimate(defect, start, blocks, ref, reference_speed_mps=twin.speed_mps),
                            max(5, repeats // 5))
            line += f"; one read {med1:7.2f} ms (x{med / med1:.2f})"
        print(line)
        x = torch.randn(reads, *m.metadata.input_shape)

        def eager() -> None:
            with torch.inference_mode():
                m.model.eval()(x)

        med_e, _ = _time(eager, repeats)
        med_i, _ = _time(lambda: m.inference(x), repeats)
        print(f"  {'':20s} forward of {reads} input{'s' if reads > 1 else ' '}: as trained {med_e:7.2f} ms, "
              f"inference copy {med_i:7.2f} ms (x{med_i / med_e:.2f})")


if __name__ == "__main__":
    main()
