"""How far apart the stage-2 inputs of CA voids of neighbouring lengths lie, by the track's physics.

The CA-void degree models read 20 lengths 0.325 m apart, half the fastener spacing, from voids
that may start anywhere in a slab, and their errors sit on neighbouring classes. This module asks
whether the inputs themselves tell the lengths apart. For one vehicle and speed it simulates a
void of every class length starting at each point of a grid over one slab pitch, on two track
realisations (irregularity seeds ``A`` and ``B``), and builds each run's stage-2 input the way the
training data does (:func:`rail_detect.degree_data.run_degree_input`: measured minus the healthy
twin over the CA span, here without measurement noise). On the measured-minus-reference channels
of all wheelsets it reports

* **contrast** ``||x(s, L_i+1) - x(s, L_i)|| / ||x(s, L_i)||``: what one more class of length
  adds at the same start ``s`` (realisation A);
* **spread** ``||x_B(s, L) - x_A(s, L)|| / ||x_A(s, L)||``: what another track realisation changes
  in the same void;
* a **template reading**: each void starting half a grid step off the grid is read as the length
  of its nearest input of realisation A over every grid start and every shift of the span within
  the models' start uncertainty (``start_jitter_m``). It knows the vehicle, the speed and the
  physics exactly. Read on realisation A itself, what it gets wrong are lengths that look alike
  at another place in the slab; read on realisation B, the track realisation adds its spread.

``python -m rail_detect.ca_void_separability --out DIR`` writes ``separability.json``,
``separability.md`` and ``separability.png``.
"""
from __future__ import annotations

import argparse
import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

import numpy as np

__all__ = ["SeparabilityConfig", "void_inputs", "relative_difference", "shift_distances",
           "template_read", "analyse", "main"]

#: Slab pitch (slab + joint) of the CRTS II track, m; the sweeps' slab joints lie on multiples of it.
SLAB_PITCH_M = 6.5
#: Channels of the stage-2 input that carry measured minus reference (vertical, lateral).
DEFECT_CHANNELS = (3, 4)


@dataclass(frozen=True)
class SeparabilityConfig:
    """What to simulate.

    ``first_start_m``: the grid's first void start (track mileage, m; the sweeps start 3.5 m into
    the slab that begins at 32.5 m); ``start_step_m``: grid spacing, m, over one slab pitch;
    ``lengths_m``: void lengths (default: the 20 classes); ``seeds``: irregularity seeds of
    realisations A and B.
    """

    vehicle: str = "CRH3"
    speed_kmh: float = 300.0
    first_start_m: float = 36.0
    start_step_m: float = 0.325
    n_starts: int = 20
    lengths_m: tuple[float, ...] = ()
    seeds: tuple[int, int] = (101, 202)
    track_length_m: float = 50.0

    def __post_init__(self) -> None:
        if not (self.start_step_m > 0 and self.n_starts >= 1):
            raise ValueError(f"start_step_m must be > 0 and n_starts >= 1; got {self.start_step_m}, {self.n_starts}")
        if len(self.seeds) != 2 or self.seeds[0] == self.seeds[1]:
            raise ValueError(f"seeds must be two different irregularity seeds; got {self.seeds}")

    def lengths(self) -> np.ndarray:
        """Void lengths, m (the degree classes when none are given)."""
        if self.lengths_m:
            return np.asarray(self.lengths_m, dtype=float)
        from rail_detect.degree_classes import degree_classes

        return np.asarray(degree_classes("ca_void").values, dtype=float)

    def starts(self, offset_m: float = 0.0) -> np.ndarray:
        """Void starts of the grid, m (``offset_m`` moves every start)."""
        return self.first_start_m + offset_m + self.start_step_m * np.arange(self.n_starts)


def _span_config(models_dir: str | Path | None, vehicle: str) -> Any:
    """The shipped CA model's span settings, without measurement noise."""
    from rail_detect.degree_data import DegreeSpanConfig
    from rail_detect.model_store import read_metadata

    d = Path(models_dir) if models_dir else Path(__file__).resolve().parents[1] / "models"
    path = d / f"stage2_ca_void_{vehicle}.pt"
    if not path.exists():
        raise FileNotFoundError(f"no CA-void stage-2 model for vehicle {vehicle!r} in {d}")
    span = dict(read_metadata(path).extra["span"])
    span["noise_percent"] = 0.0
    return DegreeSpanConfig(**span)


def _run_specs(cfg: SeparabilityConfig, seed: int, start_m: float | None = None,
               length_m: float | None = None) -> Any:
    """The healthy twin's RunSpec on realisation ``seed``, or (with a start and length) the void's."""
    from rail_sim.dataset.sweep import RunSpec

    base = dict(vehicle=cfg.vehicle, psd="chinese_hsr", speed_kmh=float(cfg.speed_kmh),
                irregularity_seed=int(seed), noise_seed=0, track_length_m=cfg.track_length_m,
                sampling_hz=10000.0, noise_percent=0.0)
    twin_id = f"twin-{seed}"
    if start_m is None:
        return RunSpec(run_id=twin_id, label="normal", degree=None, degree_unit="", **base)
    return RunSpec(run_id=f"void-{seed}-{start_m:.4f}-{length_m:.4f}", label="ca_mortar_disengagement",
                   degree=float(length_m), degree_unit="m", twin=twin_id,
                   defect={"type": "ca_mortar_disengagement", "start_m": float(start_m),
                           "length_m": float(length_m)}, **base)


def _one_input(args: tuple) -> np.ndarray:
    from rail_sim.dataset.runner import simulate_run

    from rail_detect.degree_data import run_degree_input

    cfg, span, seed, start_m, length_m, twin = args
    spec = _run_specs(cfg, seed, start_m, length_m)
    x, _, _ = run_degree_input(spec, simulate_run(spec), twin, _run_specs(cfg, seed), span.with_margin())
    return x[:, list(DEFECT_CHANNELS)].astype(np.float64)


def void_inputs(cfg: SeparabilityConfig, seed: int, starts_m: Sequence[float], span: Any,
                workers: int = 1, progress: bool = True, desc: str = "voids") -> np.ndarray:
    """Measured-minus-reference stage-2 inputs of every (start, length) on one track realisation.

    The span of each input starts where the training data's does for that void (``span_before_m``
    ahead of it, with ``start_jitter_m`` of extra track each side).

    Returns
    -------
    ndarray, shape (n_starts, n_lengths, n_wheelsets, 2, samples + 2 * margin)
    """
    from rail_sim.dataset.runner import simulate_run
    from tqdm import tqdm

    lengths = cfg.lengths()
    twin = simulate_run(_run_specs(cfg, seed))
    jobs = [(cfg, span, seed, float(s), float(L), twin) for s in starts_m for L in lengths]
    if workers > 1:
        from concurrent.futures import ProcessPoolExecutor

        with ProcessPoolExecutor(workers) as ex:
            xs = list(tqdm(ex.map(_one_input, jobs, chunksize=4), total=len(jobs), desc=desc,
                           disable=not progress))
    else:
        xs = [_one_input(j) for j in tqdm(jobs, desc=desc, disable=not progress)]
    x = np.stack(xs)
    return x.reshape(len(starts_m), len(lengths), *x.shape[1:])


def relative_difference(a: np.ndarray, b: np.ndarray, margin: int, samples: int) -> np.ndarray:
    """``||b - a|| / ||a||`` over the centred span of inputs shaped (..., n_wheelsets, 2, n)."""
    sl = slice(margin, margin + samples)
    a_, b_ = a[..., sl], b[..., sl]
    num = np.sqrt(((b_ - a_) ** 2).sum(axis=(-3, -2, -1)))
    return num / np.sqrt((a_ ** 2).sum(axis=(-3, -2, -1)))


def shift_distances(query: np.ndarray, templates: np.ndarray, margin: int, samples: int) -> np.ndarray:
    """Squared distance of a centred span to each template's span at every shift, minimised over shift.

    ``query``: (..., n) channels of one input; ``templates``: (T, ..., n) with the same channel
    shape. The query's span ``[margin, margin + samples)`` is compared with each template's
    ``[margin + k, margin + k + samples)`` for every ``k`` in ``[-margin, margin]``
    (cross-correlation by FFT; ``||a - b_k||^2 = ||a||^2 + ||b_k||^2 - 2 <a, b_k>``).

    Returns
    -------
    d2 : ndarray, shape (T,)
        The smallest squared distance over the shifts.
    shift : ndarray of int, shape (T,)
        The shift ``k`` (samples) where it is reached.
    """
    n = templates.shape[-1]
    if query.shape != templates.shape[1:]:
        raise ValueError(f"query shape {query.shape} must equal a template's {templates.shape[1:]}")
    if not (0 <= margin and margin + samples <= n and 2 * margin + samples <= n):
        raise ValueError(f"margin {margin} and samples {samples} do not fit records of {n} samples")
    a = query[..., margin:margin + samples].reshape(-1, samples)
    b = templates.reshape(templates.shape[0], -1, n)
    nfft = 1 << int(math.ceil(math.log2(n + samples)))
    fa = np.fft.rfft(a, nfft)
    fb = np.fft.rfft(b, nfft)
    # <a, b[j : j + samples]> for every start j of the template window
    corr = np.fft.irfft((fb * np.conj(fa)[None]).sum(axis=1), nfft)[:, :n - samples + 1]
    csum = np.concatenate([np.zeros((b.shape[0], 1)), np.cumsum((b ** 2).sum(axis=1), axis=1)], axis=1)
    bb = csum[:, samples:] - csum[:, :-samples]
    starts = np.arange(0, 2 * margin + 1)
    d2 = (a ** 2).sum() + bb[:, starts] - 2 * corr[:, starts]
    k = np.argmin(d2, axis=1)
    return np.maximum(d2[np.arange(d2.shape[0]), k], 0.0), k - margin


def template_read(queries: np.ndarray, templates: np.ndarray, template_lengths: np.ndarray,
                  margin: int, samples: int, progress: bool = True) -> np.ndarray:
    """Length of each query's nearest template (over all templates and shifts).

    ``queries``: (Q, ...); ``templates``: (T, ...); ``template_lengths``: (T,). Returns (Q,).
    """
    from tqdm import tqdm

    out = np.empty(len(queries))
    for q in tqdm(range(len(queries)), desc="template reading", disable=not progress):
        d2, _ = shift_distances(queries[q], templates, margin, samples)
        out[q] = template_lengths[int(np.argmin(d2))]
    return out


def analyse(cfg: SeparabilityConfig, models_dir: str | Path | None = None, workers: int = 1,
            progress: bool = True) -> dict[str, Any]:
    """Simulate the grid on both realisations and compute contrast, spread and the template reading."""
    span = _span_config(models_dir, cfg.vehicle)
    margin, samples = span.margin_samples, span.samples
    lengths = cfg.lengths()
    seed_a, seed_b = cfg.seeds
    grid = cfg.starts()
    off = cfg.starts(cfg.start_step_m / 2)
    xa = void_inputs(cfg, seed_a, grid, span, workers, progress, desc=f"voids, seed {seed_a}")
    xb = void_inputs(cfg, seed_b, grid, span, workers, progress, desc=f"voids, seed {seed_b}")
    xqa = void_inputs(cfg, seed_a, off, span, workers, progress, desc=f"voids off the grid, seed {seed_a}")
    xq = void_inputs(cfg, seed_b, off, span, workers, progress, desc=f"voids off the grid, seed {seed_b}")
    contrast = relative_difference(xa[:, :-1], xa[:, 1:], margin, samples)
    spread = relative_difference(xa, xb, margin, samples)
    nl = len(lengths)
    templates = xa.reshape(-1, *xa.shape[2:])
    t_len = np.tile(lengths, len(grid))
    step = lengths[1] - lengths[0] if nl > 1 else 1.0

    def reading(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        r = template_read(x.reshape(-1, *x.shape[2:]), templates, t_len, margin, samples, progress)
        r = r.reshape(len(off), nl)
        return r, np.rint((r - lengths[None]) / step).astype(int)

    read_same, err_same = reading(xqa)
    read, err_classes = reading(xq)
    return {"config": {**{k: v for k, v in vars(cfg).items() if k != "lengths_m"},
                       "lengths_m": lengths.tolist(), "seeds": list(cfg.seeds)},
            "span": span.to_dict(), "starts_m": grid.tolist(), "query_starts_m": off.tolist(),
            "starts_in_slab_m": np.mod(grid, SLAB_PITCH_M).tolist(),
            "contrast": contrast.tolist(), "spread": spread.tolist(), "template_read_m": read.tolist(),
            "template_error_classes": err_classes.tolist(),
            "template_read_same_m": read_same.tolist(), "template_error_classes_same": err_same.tolist(),
            "summary": _summary(contrast, spread, err_classes, err_same, lengths)}


def _summary(contrast: np.ndarray, spread: np.ndarray, err: np.ndarray, err_same: np.ndarray,
             lengths: np.ndarray) -> dict[str, Any]:
    per_pair_spread = np.maximum(spread[:, :-1], spread[:, 1:])
    return {"contrast_median": float(np.median(contrast)),
            "contrast_min": float(contrast.min()),
            "spread_median": float(np.median(spread)),
            "spread_max": float(spread.max()),
            "pairs_below_spread": int((contrast < per_pair_spread).sum()),
            "pairs": int(contrast.size),
            "pairs_below_10_percent": int((contrast < 0.10).sum()),
            "template_exact": int((err == 0).sum()),
            "template_within_one": int((np.abs(err) <= 1).sum()),
            "template_cases": int(err.size),
            "template_same_exact": int((err_same == 0).sum()),
            "template_same_within_one": int((np.abs(err_same) <= 1).sum()),
            "template_exact_per_length": {f"{L:g}": int((err[:, i] == 0).sum()) for i, L in enumerate(lengths)}}


def _markdown(res: dict[str, Any]) -> str:
    c = res["config"]
    s = res["summary"]
    lengths = c["lengths_m"]
    contrast = np.asarray(res["contrast"])
    lines = [f"# CA voids: how far apart neighbouring lengths lie ({c['vehicle']}, {c['speed_kmh']:g} km/h)", "",
             f"{len(res['starts_m'])} void starts {c['start_step_m']:g} m apart over one slab pitch "
             f"(from {res['starts_m'][0]:g} m, {res['starts_in_slab_m'][0]:g} m into a slab), "
             f"{len(lengths)} lengths, irregularity seeds {c['seeds'][0]} (A) and {c['seeds'][1]} (B), "
             "no measurement noise; measured-minus-reference channels of the stage-2 input "
             f"({res['span']['samples']} samples over {res['span']['span_length_m']:g} m).", "",
             "| measure | value |", "|---|---|",
             f"| contrast between neighbouring lengths, median (min) | {s['contrast_median']:.1%} ({s['contrast_min']:.1%}) |",
             f"| spread between the two realisations, median (max) | {s['spread_median']:.1%} ({s['spread_max']:.1%}) |",
             f"| neighbouring pairs with contrast below 10 % | {s['pairs_below_10_percent']} of {s['pairs']} |",
             f"| neighbouring pairs with contrast below the realisations' spread | {s['pairs_below_spread']} of {s['pairs']} |",
             f"| template reading off the grid, realisation A (the templates' own track): exact | {s['template_same_exact']} of {s['template_cases']} |",
             f"| ... within one class | {s['template_same_within_one']} of {s['template_cases']} |",
             f"| template reading off the grid, realisation B: exact | {s['template_exact']} of {s['template_cases']} |",
             f"| ... within one class | {s['template_within_one']} of {s['template_cases']} |", "",
             "Contrast (%) by void start (rows, m into the slab) and the shorter length of each pair (columns, m):", "",
             "| start in slab | " + " | ".join(f"{L:g}" for L in lengths[:-1]) + " |",
             "|---|" + "---|" * (len(lengths) - 1)]
    for i, s0 in enumerate(res["starts_in_slab_m"]):
        lines.append(f"| {s0:.3f} | " + " | ".join(f"{100 * v:.0f}" for v in contrast[i]) + " |")
    lines += ["", "Template reading of realisation B, exact per length (of "
              f"{len(res['query_starts_m'])} starts): "
              + ", ".join(f"{k} m: {v}" for k, v in s["template_exact_per_length"].items()), ""]
    return "\n".join(lines)


def _plot(res: dict[str, Any], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    lengths = np.asarray(res["config"]["lengths_m"])
    # rows in the order of the start within the slab (the grid wraps at the slab joint)
    order = np.argsort(np.asarray(res["starts_in_slab_m"]))
    contrast = 100 * np.asarray(res["contrast"])[order]
    starts = np.asarray(res["starts_in_slab_m"])[order]
    half = res["config"]["start_step_m"] / 2
    rows = (starts[0] - half, starts[-1] + half)
    dl = (lengths[1] - lengths[0]) / 2 if lengths.size > 1 else 0.1625
    fig, axes = plt.subplots(1, 3, figsize=(17, 4.8), constrained_layout=True)
    im = axes[0].imshow(contrast, aspect="auto", origin="lower", cmap="viridis", vmin=0,
                        vmax=min(100, float(np.percentile(contrast, 95))),
                        extent=(lengths[0] - dl, lengths[-2] + dl, *rows))
    fig.colorbar(im, ax=axes[0], label="contrast to the next length (%)")
    axes[0].set_xlabel("void length L_i (m)")
    axes[0].set_ylabel("void start in the slab (m)")
    axes[0].set_title("||x(L_i+1) - x(L_i)|| / ||x(L_i)||")
    seeds = res["config"]["seeds"]
    for ax, key, what in ((axes[1], "template_error_classes_same", f"the templates' track (seed {seeds[0]})"),
                          (axes[2], "template_error_classes", f"another track (seed {seeds[1]})")):
        im2 = ax.imshow(np.asarray(res[key])[order], aspect="auto", origin="lower", cmap="coolwarm", vmin=-3, vmax=3,
                        extent=(lengths[0] - dl, lengths[-1] + dl, *rows))
        ax.set_xlabel("void length (m)")
        ax.set_title(f"nearest template, voids off the grid on {what}", fontsize=9)
    fig.colorbar(im2, ax=list(axes[1:]), label="template reading error (classes)")
    c = res["config"]
    fig.suptitle(f"CA voids, {c['vehicle']} at {c['speed_kmh']:g} km/h")
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m rail_detect.ca_void_separability",
                                description=__doc__.split("\n")[0])
    p.add_argument("--out", required=True, help="output directory")
    p.add_argument("--vehicle", default="CRH3")
    p.add_argument("--speed-kmh", type=float, default=300.0)
    p.add_argument("--start-step", type=float, default=0.325, help="grid spacing of the void starts, m")
    p.add_argument("--n-starts", type=int, default=20)
    p.add_argument("--lengths", type=float, nargs="+", default=None, help="void lengths, m (default: the classes)")
    p.add_argument("--seeds", type=int, nargs=2, default=[101, 202])
    p.add_argument("--models", default=None, help="model directory whose CA span settings are used")
    p.add_argument("--workers", type=int, default=1)
    a = p.parse_args(argv)
    cfg = SeparabilityConfig(vehicle=a.vehicle, speed_kmh=a.speed_kmh, start_step_m=a.start_step,
                             n_starts=a.n_starts, lengths_m=tuple(a.lengths or ()), seeds=tuple(a.seeds))
    res = analyse(cfg, a.models, a.workers)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "separability.json").write_text(json.dumps(res, indent=1))
    md = _markdown(res)
    (out / "separability.md").write_text(md)
    _plot(res, out / "separability.png")
    print(md)
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
