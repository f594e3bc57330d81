"""Saved stage-2 / stage-3 degree models read on a dataset, without training.

:func:`evaluate_degree_models` runs every ``stage2_*.pt`` / ``stage3_*.pt`` of a model
directory (default: the shipped models) on the defective runs of a :mod:`rail_sim.dataset`
dataset that match the model: its defect type and the vehicle it was trained or adapted for.
Each model's inputs are built as its metadata says (span configuration with the margins of its
training inputs, and the corrugation gain it carries), so a model is read exactly as the detector
node reads it (a model trained for an uncertain start averages its readings at the node's start
shifts, ``DegreeEstimator.shifts_of``). The question it answers is "how do these models do on
runs they were not trained on": another sweep, other irregularity seeds, or defect cases outside
the training sweep (one-rail fastener looseness).

:func:`write_degree_model_report` writes ``degree_models.md`` (accuracy, within one class,
mean absolute and signed degree error per model) with a confusion-matrix PNG per model, and
``degree_models.json``. Where the models allow, it sets them beside seed 000: Table 11 (4 wheelsets /
proposed) and Fig. 14's precision and recall from the stage-2 models, Table 14 from the stage-3 models
and the stage-2 models they were adapted from ("not transfer").
"""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path
from typing import Any, Callable, Iterable, Mapping, Sequence

import numpy as np
import torch

from .degree_classes import degree_classes
from .degree_data import DegreeData, DegreeSpanConfig, build_degree_data, dataset_dirs, runs_of
from .degree_estimator import DegreeEstimator, shift_samples, source_model_of
from .degree_pipeline import classification_metrics
from .degree_report import DEFECT_TITLES, PAPER, confusion_errors, format_percent, nested_get, plot_confusion

__all__ = ["evaluate_degree_models", "shift_averaged_labels", "source_model_of", "write_degree_model_report"]


def _summary(y: np.ndarray, pred: np.ndarray, defect: str) -> dict[str, Any]:
    met = classification_metrics(y, pred, degree_classes(defect).num_classes)
    within, mae, bias = confusion_errors(met["confusion"], defect)
    return {**met, "within_one_class": within, "mean_abs_error": mae, "mean_signed_error": bias}


def _group_value(spec: Any, group_by: str) -> str:
    """A run's value of ``group_by``: a field of its defect mapping, or whether it has a wheel flat."""
    if group_by == "wheel_flat":
        return "yes" if getattr(spec, "wheel_flat", None) else "no"
    return str((spec.defect or {}).get(group_by, "-"))


def shift_averaged_labels(model: Callable[[torch.Tensor], torch.Tensor], data: DegreeData, offsets: np.ndarray,
                          shifts: np.ndarray, batch_size: int = 128) -> np.ndarray:
    """Labels ``(N,)`` from the class probabilities averaged over crops of ``data`` at
    ``offsets + k`` for each ``k`` of ``shifts`` (samples; clipped to the built margins, so a crop
    near the edge of a wide start draw is read more than once). ``model``: a network in eval
    mode or the node's :class:`~rail_detect.inference.InferenceModel`."""
    prob = 0.0
    hi = 2 * data.margin
    for k in np.asarray(shifts, dtype=int):
        x = data.crops(np.clip(offsets + k, 0, hi)).X
        with torch.no_grad():
            prob = prob + torch.cat([torch.softmax(model(torch.as_tensor(x[i:i + batch_size])), 1)
                                     for i in range(0, len(x), batch_size)]).numpy()
    return np.asarray(prob).argmax(1) if len(data) else np.zeros(0, dtype=int)


def evaluate_degree_models(dataset_dir: str | Path | Sequence[str | Path], model_dir: str | Path | None = None,
                           speeds_kmh: Iterable[float] | None = None, workers: int = 1,
                           progress: bool = True, group_by: str | None = None,
                           defects: Iterable[str] | None = None, start_jitter_m: float = 0.0,
                           seed: int = 0, start_shifts_m: Sequence[float] | None = None) -> dict[str, Any]:
    """Every degree model of ``model_dir`` on the matching runs of ``dataset_dir``.

    Parameters
    ----------
    dataset_dir : path, or several (see :func:`rail_detect.degree_data.dataset_dirs`)
    model_dir : path, optional
        Directory of ``stage2_*.pt`` / ``stage3_*.pt`` files; default the shipped models.
    speeds_kmh : iterable of float, optional
        Only runs at these speeds (km/h), e.g. the models' held-out speeds when the dataset is
        their training sweep; default all runs.
    workers : int
        Processes for building the inputs.
    group_by : str, optional
        A field of the runs' defect mappings (``rail``, ``wavelength_m``, ...), or ``wheel_flat``
        (the run's vehicle has a flat wheel: ``yes`` / ``no``): each model's figures also per value
        of it, under ``"groups"``.
    defects : iterable of str, optional
        Only the models of these defect types (``corrugation``, ``fastener_looseness``,
        ``ca_void``); default every model.
    start_jitter_m : float, default 0
        Read each run with its span start drawn uniformly within this many metres of the
        model's exact start (``seed``), as the node gets it from the stage-1 span: how much of
        the accuracy survives a misplaced start. 0: the exact start. The inputs are built with
        the margins the model's training inputs had (its span's ``start_jitter_m``), as the
        node builds them, and cut from those.
    start_shifts_m : sequence of float, optional
        Start shifts (m) whose readings a model trained for an uncertain start averages, for every
        such model (``[0]``: one read); default the node's (``DEFAULT_START_SHIFTS_M``). From a
        drawn start near the edge of the margins a shifted crop is clipped to them, which the node
        cannot do (it does not know the true start): there these reads are not the node's.

    Returns
    -------
    dict
        ``{"datasets": list of str, "model_dir": str, "speeds_kmh": list or None, "models": {file name:
        {"defect", "stage", "vehicle", "source_vehicle", "n", "accuracy", "within_one_class",
        "mean_abs_error", "mean_signed_error", "unit", "confusion", "groups", ...}}, "skipped":
        {file name: reason}}``. A model without matching runs in the dataset is listed in
        ``skipped``. Errors are in the class unit, signed as predicted minus true. A stage-3 model's
        entry also holds its ``"method"``, its recorded adapt-or-not choice ``"transfer_choice"``
        ("adapted", "not transfer", or None where none is recorded) and, as Table 14's "not transfer",
        ``"not_transfer"``: the figures of the stage-2 model it was adapted from
        (:func:`source_model_of`), read on the same inputs, starts and shifts, or
        ``"not_transfer_skipped"`` with the reason there is none.

    Raises
    ------
    ValueError
        If a defect type is unknown, or no model matches any run of the dataset.
    """
    wanted = None if defects is None else set(defects)
    if wanted is not None and not wanted <= set(DEFECT_TITLES):
        raise ValueError(f"defects: unknown {sorted(wanted - set(DEFECT_TITLES))}; allowed {sorted(DEFECT_TITLES)}")
    est = DegreeEstimator.from_directory(model_dir, start_shifts_m=start_shifts_m)
    chosen = [m for m in est.models if wanted is None or m.defect in wanted]
    if not chosen:
        raise ValueError(f"defects: {model_dir or 'the shipped models'} has no degree model of "
                         f"{sorted(wanted or ())}; it has {sorted({m.defect for m in est.models})}")
    speeds = None if speeds_kmh is None else [float(s) for s in speeds_kmh]
    cache: dict[tuple[str, DegreeSpanConfig, str], Any] = {}
    models: dict[str, Any] = {}
    skipped: dict[str, str] = {}
    for m in chosen:
        meta = m.metadata
        # the rate the model was trained at: a faster dataset is decimated, a slower one skipped;
        # the inputs are built with the margins of the model's training inputs (as the node builds
        # them: the resampling depends on the record length), or wider ones for a wider jitter
        trained = est.span_config(m)
        span = replace(trained, sampling_hz=float(meta.sampling_rate_hz),
                       start_jitter_m=max(float(start_jitter_m), trained.start_jitter_m))
        vehicle = meta.vehicle_type
        key = (m.defect, span, vehicle)
        if key not in cache:
            gains = {vehicle: est.gain_of(m)} if span.gain_normalise else None
            try:
                cache[key] = build_degree_data(dataset_dir, m.defect, span, vehicles=[vehicle], speeds_kmh=speeds,
                                               workers=workers, progress=progress, gains=gains)
            except ValueError as exc:
                cache[key] = f"model at {meta.sampling_rate_hz:g} Hz, {meta.span_length_m:g} m span: {exc}"
        data = cache[key]
        if isinstance(data, str):
            skipped[m.path.name] = data
            continue
        shifts = est.shifts_of(m)
        offsets = data.start_offsets(seed, within_m=float(start_jitter_m))
        pred = shift_averaged_labels(m.inference, data, offsets, shift_samples(shifts, trained))
        row = {**_summary(data.y, pred, m.defect), "defect": m.defect, "stage": m.stage, "vehicle": vehicle,
               "source_vehicle": meta.extra.get("source_vehicle_type"), "unit": degree_classes(m.defect).unit,
               "version": m.version, "speeds_kmh": sorted(set(data.speed_kmh.tolist())),
               "start_shifts_m": list(shifts)}
        if m.stage == 3:
            row["method"] = meta.extra.get("method")
            row["transfer_choice"] = (meta.extra.get("transfer_choice") or {}).get("chosen")
            source, how = source_model_of(m, est.models)
            if source is None:
                row["not_transfer_skipped"] = how
            elif est.span_config(source) != trained:
                row["not_transfer_skipped"] = f"{source.path.name} builds its inputs with other span settings"
            else:  # Table 14's "not transfer": the source model on the very inputs the stage-3 model read
                src_pred = shift_averaged_labels(source.inference, data, offsets,
                                                 shift_samples(est.shifts_of(source), trained))
                row["not_transfer"] = {**_summary(data.y, src_pred, m.defect), "model": source.path.name,
                                       "version": source.version, "matched_by": how}
        if group_by:
            values = np.array([_group_value(spec, group_by) for _, spec in runs_of(dataset_dir, data.run_id)])
            row["groups"] = {v: _summary(data.y[values == v], pred[values == v], m.defect)
                             for v in sorted(set(values))}
        models[m.path.name] = row
    if not models:
        raise ValueError(f"no degree model of {model_dir or 'the shipped models'} matches a run of {dataset_dir}: "
                         + "; ".join(f"{k}: {v}" for k, v in skipped.items()))
    return {"datasets": dataset_dirs(dataset_dir), "model_dir": str(model_dir or "shipped models"), "speeds_kmh": speeds,
            "group_by": group_by, "start_jitter_m": float(start_jitter_m), "models": models, "skipped": skipped}


def _paper_section(results: Mapping[str, Any]) -> list[str]:
    """Table 11 / Fig. 14 rows of the stage-2 models and Table 14 rows of the stage-3 models, the paper's
    figures in brackets (none when the results hold neither)."""
    rows = results["models"]
    stage2 = [(n, r) for n, r in rows.items() if r["stage"] == 2]
    stage3 = [(n, r) for n, r in rows.items() if r["stage"] == 3]
    if not (stage2 or stage3):
        return []

    def cell(ours: Any, paper: Any) -> str:
        return f"{format_percent(ours)} ({format_percent(paper, ours=False)})"

    jit = results.get("start_jitter_m")
    lines = ["", "## Beside seed 000: Tables 11 and 14, Fig. 14", "",
             "The paper's figures in brackets. Its test runs are a random 20 % of its runs; these are the runs "
             "named above" + (f", each read from a start drawn within +-{jit:g} m of the exact one "
                              "(the paper reads exact starts)" if jit else "") + "."]
    if stage2:
        keys = ("accuracy", "macro_precision", "micro_precision", "macro_recall", "micro_recall")
        lines += ["", "Table 11, 4 wheelsets / proposed, with Fig. 14's precision and recall (the paper gives "
                  "those for one vehicle it does not name):", "",
                  "| Model | Defect | Vehicle | n | accuracy | macro precision | micro precision | macro recall "
                  "| micro recall |", "|---|---|---|---|---|---|---|---|---|"]
        for name, r in stage2:
            paper = {**PAPER["fig14"].get(r["defect"], {})}
            paper["accuracy"] = nested_get(PAPER, "table11", r["defect"], r["vehicle"], "4 wheelsets")
            lines.append(f"| `{name}` | {DEFECT_TITLES[r['defect']]} | {r['vehicle']} | {r['n']} | "
                         + " | ".join(cell(r.get(k), paper.get(k)) for k in keys) + " |")
    if stage3:
        lines += ["", "Table 14, transfer to the other vehicle without its labels (not transfer: the stage-2 "
                  "model it was adapted from, on the same runs):", "",
                  "| Model | Defect | Transfer | n | Not transfer | Adapted | Method | source model | recorded choice "
                  "(DEV, no target labels) |",
                  "|---|---|---|---|---|---|---|---|---|"]
        for name, r in stage3:
            key = f"{r['source_vehicle']}->{r['vehicle']}"
            method = str(r.get("method") or "-")
            none = r.get("not_transfer") or {}
            src = (f"`{none['model']}` (by {none['matched_by']})" if none
                   else f"none: {r.get('not_transfer_skipped', '-')}")
            lines.append(f"| `{name}` | {DEFECT_TITLES[r['defect']]} | {key} | {r['n']} | "
                         f"{cell(none.get('accuracy'), nested_get(PAPER, 'table14', r['defect'], key, 'none'))} | "
                         f"{cell(r['accuracy'], nested_get(PAPER, 'table14', r['defect'], key, method))} | "
                         f"{method.upper()} | {src} | {r.get('transfer_choice') or '-'} |")
    return lines


def write_degree_model_report(results: Mapping[str, Any], out_dir: str | Path) -> Path:
    """Write ``degree_models.md``, ``degree_models.json`` and a confusion PNG per model; returns the .md path."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    (out / "degree_models.json").write_text(json.dumps(results, indent=1, sort_keys=True))
    speeds = results.get("speeds_kmh")
    lines = ["# Saved degree models on a dataset", "",
             f"Models `{results['model_dir']}` on the defective runs of "
             + ", ".join(f"`{d}`" for d in results["datasets"]) + " "
             + (f"at {speeds} km/h" if speeds else "(all speeds)")
             + ", each model on the runs of its defect type and vehicle, inputs built as its metadata says"
             + (f", the span start drawn within +-{results['start_jitter_m']:g} m of the exact one"
                if results.get("start_jitter_m") else "") + "."
             + "".join(f" `{name}` averages its readings at start shifts {r['start_shifts_m']} m."
                       for name, r in results["models"].items() if len(r.get("start_shifts_m", [0])) > 1), "",
             "| Model | Defect | Stage | Vehicle | n | accuracy | within 1 class | mean abs. error | mean signed error |",
             "|---|---|---|---|---|---|---|---|---|"]
    images = []
    group_by = results.get("group_by")

    def cells(r: Mapping[str, Any], unit: str) -> str:
        return (f"{r['n']} | {100 * r['accuracy']:.2f}% | {100 * r['within_one_class']:.2f}% | "
                f"{r['mean_abs_error']:.3g} {unit} | {r['mean_signed_error']:+.3g} {unit} |")

    for name, r in results["models"].items():
        stage = "2" if r["stage"] == 2 else f"3 (from {r['source_vehicle']})"
        lines.append(f"| `{name}` | {DEFECT_TITLES[r['defect']]} | {stage} | {r['vehicle']} | " + cells(r, r["unit"]))
        for value, g in (r.get("groups") or {}).items():
            lines.append(f"| ... {group_by} = {value} | | | | " + cells(g, r["unit"]))
        png = plot_confusion(r["confusion"], r["defect"], f"{name}: accuracy {100 * r['accuracy']:.1f}%",
                             out / f"confusion_{Path(name).stem}.png")
        images.append(f"![{name}]({png.name})")
    lines += _paper_section(results)
    if results.get("skipped"):
        lines += ["", "Models without matching runs:", ""]
        lines += [f"* `{k}`: {v}" for k, v in results["skipped"].items()]
    md = out / "degree_models.md"
    md.write_text("\n".join(lines + [""] + images) + "\n")
    return md
