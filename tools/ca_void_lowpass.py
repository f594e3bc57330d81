#!/usr/bin/env python
"""Which band of a CA void's measured-minus-reference response is the same on another track?

    python tools/ca_void_lowpass.py [--vehicle CRH2] [--noise-percent 2] [--cutoffs 2 4 8] [--workers 2]
                                    [--template-speed-kmh 305]
    python tools/ca_void_lowpass.py --training-runs data/degree_ca_anywhere [--vehicle CRH2] [--cutoffs 4]
    python tools/ca_void_lowpass.py --train-arm A|L --warm MODEL [--vehicle CRH2] [--epochs 100] [--cutoffs 4]
    python tools/ca_void_lowpass.py --physics-templates data/degree_ca_anywhere [--vehicle CRH2] [--cutoffs 4]

For one vehicle at 300 km/h it simulates a void of each of the 20 class lengths starting at 10 places
0.65 m apart over one slab pitch, on three track realisations (irregularity seeds 101, 202, 303), and
builds each stage-2 input as the training data do (the shipped CA span: measured minus the healthy
twin, 2.5 m margins; with ``--noise-percent`` > 0 each run and twin get their own noise seed). Each
void of one realisation is then read as the length of its nearest input among the other two
realisations (all 400 of them; squared distance over the span of all wheelsets, without and with
shifts within the +-2.5 m margins, :func:`rail_detect.ca_void_separability.shift_distances`). It does
this for the residual as the models read it and low-passed along the track at each cut-off wavelength
(:func:`rail_detect.degree_data.lowpass_residual`), and prints exact / within-one shares. With
``--template-speed-kmh`` the other two realisations are simulated at that speed instead.

With ``--training-runs DIR`` nothing is simulated: every held-out run of the dataset (275 / 325 km/h,
exact start) is read as the degree of its nearest training input (the shipped CA span with its 2 %
noise), for the residual and low-passed at each cut-off.

With ``--train-arm`` one network is trained on ``data/degree_ca_anywhere`` from member 0 of the stage-2
CA model ``--warm`` (lr 0.0005, patience 40, as the warm starts of the shipped recipe): arm A reads the
5 channels, arm L also the residual low-passed at the first cut-off, as two more channels per wheelset
whose stem weights start at zero (so L starts as that member; their input scale is the residual's).
It prints one JSON line: exact and within-one readings of the 160 held-out runs at exact and drawn
starts.

With ``--physics-templates DIR`` (analysis by synthesis) every held-out run of the dataset is read as
the length of its nearest void simulated at the run's own speed on other tracks (irregularity seeds
101 and 202, noiseless; 20 lengths x 20 starts 0.325 m apart over one slab pitch), for the residual
and low-passed at each cut-off, with one and two template tracks, without and with shifts
(9 min on 2 cores).
README_degree, "CA voids: the quasi-static response", has the readings (3 min on 2 cores, 5 with noise).
"""
from __future__ import annotations

import argparse
from concurrent.futures import ProcessPoolExecutor
from dataclasses import replace

import numpy as np

SEEDS = (101, 202, 303)


def _one(args: tuple) -> np.ndarray:
    from rail_sim.dataset.runner import simulate_run

    from rail_detect.ca_void_separability import DEFECT_CHANNELS, _run_specs
    from rail_detect.degree_data import run_degree_input

    cfg, span, seed, start, length, noise_seed = args
    spec = replace(_run_specs(cfg, seed, start, length), noise_seed=noise_seed)
    twin = replace(_run_specs(cfg, seed), noise_seed=noise_seed)
    x, _, _ = run_degree_input(spec, simulate_run(spec), simulate_run(twin), twin, span.with_margin())
    return x[:, list(DEFECT_CHANNELS)].astype(np.float64)


def simulate(vehicle: str, noise_percent: float, workers: int, speed_kmh: float = 300.0) -> tuple[np.ndarray, object]:
    """Inputs ``(3, 10, 20, n_wheelsets, 2, n)`` (realisation, start, length) and the span used."""
    from tqdm import tqdm

    from rail_detect.ca_void_separability import SeparabilityConfig, _span_config

    cfg = SeparabilityConfig(vehicle=vehicle, speed_kmh=float(speed_kmh), n_starts=10, start_step_m=0.65)
    span = replace(_span_config(None, vehicle), noise_percent=float(noise_percent))
    starts, lengths = cfg.starts(), cfg.lengths()
    jobs = [(cfg, span, seed, float(s), float(L), 1000 * r + 20 * i + j) for r, seed in enumerate(SEEDS)
            for i, s in enumerate(starts) for j, L in enumerate(lengths)]
    with ProcessPoolExecutor(workers) as ex:
        xs = list(tqdm(ex.map(_one, jobs, chunksize=4), total=len(jobs), desc=f"{vehicle} voids"))
    x = np.stack(xs)
    return x.reshape(len(SEEDS), len(starts), len(lengths), *x.shape[1:]), span


def nearest(query: np.ndarray, templates: np.ndarray, margin: int, samples: int, shifted: bool) -> int:
    """Index of the template nearest to ``query`` (squared distance over the span ``[margin, margin +
    samples)``; with ``shifted``, the smallest over every shift of the template within its margins)."""
    from rail_detect.ca_void_separability import shift_distances

    if shifted:
        d2, _ = shift_distances(query, templates, margin, samples)
    else:
        sl = slice(margin, margin + samples)
        d2 = ((templates[..., sl] - query[..., sl]) ** 2).sum(axis=tuple(range(1, templates.ndim)))
    return int(np.argmin(d2))


def read_across_realisations(x: np.ndarray, margin: int, samples: int, shifted: bool,
                             templates_from: np.ndarray | None = None) -> tuple[float, float]:
    """Exact and within-one shares of the nearest-input reading of each realisation of ``x`` by the
    others (of ``templates_from``, same shape, e.g. another speed; default ``x``)."""

    r_, s_, l_ = x.shape[:3]
    t_all = x if templates_from is None else templates_from
    exact = within = 0
    for r in range(r_):
        templates = np.delete(t_all, r, axis=0).reshape(-1, *x.shape[3:])
        t_len = np.tile(np.arange(l_), (r_ - 1) * s_)
        for s in range(s_):
            for length in range(l_):
                read = t_len[nearest(x[r, s, length], templates, margin, samples, shifted)]
                exact += int(read == length)
                within += int(abs(read - length) <= 1)
    n = r_ * s_ * l_
    return exact / n, within / n


def read_training_runs(data_dir: str, vehicle: str, cutoffs: list[float], workers: int) -> None:
    """Print the nearest-training-input reading of the held-out runs of ``data_dir``."""
    from rail_detect.degree_data import DegreeSpanConfig, build_degree_data, held_out_split

    base = DegreeSpanConfig(span_length_m=13.0, samples=555, span_before_m=3.4, start_jitter_m=2.5,
                            noise_percent=2.0, measured_minus_reference=True, wavelength_method="spectral_peak")
    for name, span in [("residual", base)] + [(f"low-passed at {c:g} m", replace(base, residual_lowpass_m=c))
                                             for c in cutoffs]:
        d = build_degree_data(data_dir, "ca_void", span, vehicles=[vehicle], workers=workers, progress=False)
        tr, te = held_out_split(d, [275.0, 325.0])
        m, n = d.margin, span.samples
        templates, t_y = d.X[tr][:, :, 3:5].astype(np.float64), d.y[tr]
        queries, q_y = d.X[te][:, :, 3:5].astype(np.float64), d.y[te]
        for shifted in (False, True):
            r = np.asarray([t_y[nearest(q, templates, m, n, shifted)] for q in queries])
            print(f"{vehicle} held-out runs, {name:22s} {'shifts +-2.5 m' if shifted else 'no shift':14s} "
                  f"exact {100 * np.mean(r == q_y):5.2f} %, within one {100 * np.mean(abs(r - q_y) <= 1):5.2f} % "
                  f"(of {len(q_y)}; {len(t_y)} training inputs)", flush=True)


def train_arm(arm: str, warm: str, vehicle: str, cutoff_m: float, epochs: int, workers: int) -> dict:
    """Train arm A or L from member 0 of ``warm`` and read the held-out runs (see the module notes)."""
    import json

    import torch
    from ca_void_place import CA_SPAN, _split, _widened

    from rail_detect.degree_data import DegreeSpanConfig, build_degree_data, lowpass_residual
    from rail_detect.degree_pipeline import classification_metrics
    from rail_detect.degree_training import fit_degree_model, predict_labels

    span = DegreeSpanConfig(**CA_SPAN)
    d = build_degree_data("data/degree_ca_anywhere", "ca_void", span, vehicles=[vehicle], workers=workers,
                          progress=False)
    if arm == "L":
        low = lowpass_residual(d.X[:, :, 3:5], span.span_length_m / span.samples, cutoff_m)
        d = replace(d, X=np.concatenate([d.X, low], axis=2))
    train, test = _split(d)
    net = _widened(warm, train.X.shape[2])
    if arm == "L":
        with torch.no_grad():
            net.input_scale[5:7] = net.input_scale[3:5]
    model, hist = fit_degree_model(train.X, train.y, model=net, lr=5e-4, patience=40, num_classes=20,
                                   crop_length=span.samples, val_fraction=0.2, epochs=epochs, batch_size=8,
                                   select_on="val_accuracy", seed=0, progress=False, num_threads=1)
    out = {"arm": arm, "warm": warm, "vehicle": vehicle, "cutoff_m": cutoff_m if arm == "L" else None,
           "channels": int(train.X.shape[2]), "best_epoch": hist["best_epoch"], "val_acc_best": max(hist["val_acc"])}
    for name, x in (("heldout_exact", test.centred().X), ("heldout_drawn", test.crops(test.start_offsets(0, within_m=2.5)).X)):
        pred = predict_labels(model, x)
        m = classification_metrics(test.y, pred, 20)
        out[name] = {"n": m["n"], "exact": int(np.sum(pred == test.y)), "accuracy": m["accuracy"],
                     "within_one": float(np.mean(np.abs(pred - test.y) <= 1))}
    print(json.dumps(out), flush=True)
    return out


def read_physics_templates(data_dir: str, vehicle: str, cutoffs: list[float], workers: int) -> None:
    """Print the analysis-by-synthesis reading of the held-out runs of ``data_dir`` (module notes)."""
    from rail_detect.ca_void_separability import SeparabilityConfig, _span_config, void_inputs
    from rail_detect.degree_data import DegreeSpanConfig, build_degree_data, held_out_split, lowpass_residual

    base = DegreeSpanConfig(span_length_m=13.0, samples=555, span_before_m=3.4, start_jitter_m=2.5,
                            noise_percent=2.0, measured_minus_reference=True, wavelength_method="spectral_peak")
    d = build_degree_data(data_dir, "ca_void", base, vehicles=[vehicle], workers=workers, progress=False)
    _, te = held_out_split(d, [275.0, 325.0])
    held = d.subset(te)
    bank = {}
    for v in sorted(set(float(x) for x in held.speed_kmh)):
        cfg = SeparabilityConfig(vehicle=vehicle, speed_kmh=v, n_starts=20, start_step_m=0.325)
        bank[v] = np.stack([void_inputs(cfg, seed, cfg.starts(), _span_config(None, vehicle), workers,
                                        desc=f"{v:g} km/h, track {seed}") for seed in (101, 202)])
        n_lengths = len(cfg.lengths())
    m, n = held.margin, base.samples
    dx = base.span_length_m / base.samples
    bands = [("residual", None)] + [(f"low-passed at {c:g} m", c) for c in cutoffs]
    for name, cut in bands:
        def band(z: np.ndarray) -> np.ndarray:
            return z if cut is None else lowpass_residual(z, dx, cut).astype(np.float64)

        for tracks in (1, 2):
            for shifted in (False, True):
                read = []
                for i in range(len(held)):
                    t = bank[float(held.speed_kmh[i])][:tracks]
                    t_len = np.tile(np.arange(n_lengths), t.shape[0] * t.shape[1])
                    t = band(t.reshape(-1, *t.shape[3:]))
                    q = band(held.X[i][:, 3:5].astype(np.float64))
                    read.append(t_len[nearest(q, t, m, n, shifted)])
                r = np.asarray(read)
                print(f"{vehicle} held-out runs against simulated voids, {name:22s} {tracks} track(s), "
                      f"{'shifts +-2.5 m' if shifted else 'no shift':14s} exact {100 * np.mean(r == held.y):5.2f} %, "
                      f"within one {100 * np.mean(abs(r - held.y) <= 1):5.2f} % (of {len(r)})", flush=True)


def main(argv: list[str] | None = None) -> int:
    from rail_detect.degree_data import lowpass_residual

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--vehicle", default="CRH2")
    p.add_argument("--noise-percent", type=float, default=0.0)
    p.add_argument("--cutoffs", type=float, nargs="+", default=[2.0, 4.0, 8.0], help="cut-off wavelengths, m")
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--template-speed-kmh", type=float, default=None,
                   help="read the 300 km/h voids against the other realisations simulated at this speed")
    p.add_argument("--training-runs", default=None, metavar="DIR",
                   help="read the held-out runs of this CA dataset against its training runs instead")
    p.add_argument("--train-arm", choices=("A", "L"), default=None,
                   help="train one network from --warm: A the 5 channels, L with the low-passed residual beside them")
    p.add_argument("--warm", default=None, help="stage-2 CA model file whose member 0 --train-arm starts from")
    p.add_argument("--epochs", type=int, default=100)
    p.add_argument("--physics-templates", default=None, metavar="DIR",
                   help="read the held-out runs of this CA dataset against voids simulated at their speeds")
    a = p.parse_args(argv)
    if a.physics_templates:
        read_physics_templates(a.physics_templates, a.vehicle, a.cutoffs, a.workers)
        return 0
    if a.train_arm:
        if not a.warm:
            p.error("--train-arm needs --warm MODEL")
        train_arm(a.train_arm, a.warm, a.vehicle, a.cutoffs[0], a.epochs, a.workers)
        return 0
    if a.training_runs:
        read_training_runs(a.training_runs, a.vehicle, a.cutoffs, a.workers)
        return 0
    x, span = simulate(a.vehicle, a.noise_percent, a.workers)
    other = None
    if a.template_speed_kmh is not None:
        other, _ = simulate(a.vehicle, a.noise_percent, a.workers, a.template_speed_kmh)
    margin, samples = span.margin_samples, span.samples
    dx = span.span_length_m / span.samples
    def low(z: np.ndarray | None, c: float) -> np.ndarray | None:
        return None if z is None else lowpass_residual(z, dx, c).astype(np.float64)

    reps = [("residual", x, other)] + [(f"low-passed at {c:g} m", low(x, c), low(other, c)) for c in a.cutoffs]
    for name, z, t in reps:
        for shifted in (False, True):
            e, w = read_across_realisations(z, margin, samples, shifted, t)
            print(f"{a.vehicle} {a.noise_percent:g} % noise, {name:22s} {'shifts +-2.5 m' if shifted else 'no shift':14s} "
                  f"exact {100 * e:5.1f} %, within one {100 * w:5.1f} %", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
