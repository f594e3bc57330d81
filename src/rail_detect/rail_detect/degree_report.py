"""Markdown report of seed 000 Tables 11-14 and Fig. 14, ours beside the paper's.

:func:`write_degree_report` takes the results of
:func:`rail_detect.degree_pipeline.run_degree_experiments` (or their JSON) and writes
``degree_report.md``, ``degree_results.json`` and one confusion-matrix PNG per defect and
vehicle (matplotlib, Agg backend). Missing entries are shown as "-".
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from .degree_classes import degree_classes

__all__ = ["PAPER", "DEFECT_TITLES", "write_degree_report", "plot_confusion", "confusion_errors", "experiments_wall_s"]

DEFECT_TITLES = {"corrugation": "Rail corrugation (depth)", "fastener_looseness": "Fastener looseness (count)",
                 "ca_void": "CA mortar disengagement (length)"}

#: Seed 000's figures, percent.
PAPER: dict[str, Any] = {
    "table11": {
        "corrugation": {"CRH3": {"svm": 96.57, "1 wheelset": 99.10, "4 wheelsets": 100.0},
                        "CRH2": {"svm": 94.94, "1 wheelset": 99.94, "4 wheelsets": 100.0}},
        "fastener_looseness": {"CRH3": {"svm": 60.92, "1 wheelset": 91.22, "4 wheelsets": 99.67},
                               "CRH2": {"svm": 44.64, "1 wheelset": 89.44, "4 wheelsets": 96.33}},
        "ca_void": {"CRH3": {"svm": 47.35, "1 wheelset": 90.08, "4 wheelsets": 99.58},
                    "CRH2": {"svm": 40.90, "1 wheelset": 91.16, "4 wheelsets": 99.67}},
    },
    "table12": {
        "corrugation": {"CRH3": {"10000": 100.0, "5000": 100.0, "2500": 99.94},
                        "CRH2": {"10000": 100.0, "5000": 100.0, "2500": 99.76}},
        "fastener_looseness": {"CRH3": {"10000": 99.67, "5000": 99.78, "2500": 99.56},
                               "CRH2": {"10000": 96.33, "5000": 96.44, "2500": 96.56}},
        "ca_void": {"CRH3": {"10000": 99.58, "5000": 99.41, "2500": 99.67},
                    "CRH2": {"10000": 99.67, "5000": 99.58, "2500": 99.75}},
    },
    "table13": {
        "corrugation": {"cnn": 96.61, "resnet": 97.98, "rnn": 89.29, "lstm": 92.26, "proposed": 99.94},
        "fastener_looseness": {"cnn": 67.71, "resnet": 77.78, "rnn": 58.33, "lstm": 64.58, "proposed": 99.56},
        "ca_void": {"cnn": 61.42, "resnet": 72.50, "rnn": 57.50, "lstm": 62.5, "proposed": 99.67},
    },
    "table14": {
        "corrugation": {"CRH3->CRH2": {"none": 56.73, "mmd": 78.09, "coral": 71.07, "mom": 72.26, "mfmm": 79.35},
                        "CRH2->CRH3": {"none": 41.07, "mmd": 70.30, "coral": 61.96, "mom": 62.02, "mfmm": 76.79}},
        "fastener_looseness": {"CRH3->CRH2": {"none": 56.44, "mmd": 92.22, "coral": 88.89, "mom": 78.22, "mfmm": 97.56},
                               "CRH2->CRH3": {"none": 68.88, "mmd": 93.33, "coral": 91.56, "mom": 87.22, "mfmm": 97.00}},
        "ca_void": {"CRH3->CRH2": {"none": 76.25, "mmd": 96.83, "coral": 95.25, "mom": 95.83, "mfmm": 99.58},
                    "CRH2->CRH3": {"none": 78.33, "mmd": 97.92, "coral": 96.58, "mom": 96.75, "mfmm": 99.67}},
    },
    # Fig. 14 text: macro / micro precision and recall (the paper does not say which vehicle)
    "fig14": {
        "corrugation": {"accuracy": 100.0},
        "fastener_looseness": {"macro_precision": 96.40, "micro_precision": 96.33, "macro_recall": 96.33,
                               "micro_recall": 96.33},
        "ca_void": {"macro_precision": 99.67, "micro_precision": 99.67, "macro_recall": 99.67,
                    "micro_recall": 99.67},
    },
}

_METHOD_NAMES = {"none": "Not transfer", "mmd": "MMD", "coral": "CORAL", "mom": "MOM", "mfmm": "MFMM",
                 "adabn_only": "AdaBN only (ours, extra row)"}
_ARCH_NAMES = {"cnn": "CNN", "resnet": "ResNet", "rnn": "RNN", "lstm": "LSTM", "proposed": "Proposed"}


def nested_get(d: Mapping[str, Any] | None, *keys: str) -> Any:
    """``d[k1][k2]...``, or None where a level is missing or not a mapping (results JSON, PAPER)."""
    for k in keys:
        if not isinstance(d, Mapping) or k not in d:
            return None
        d = d[k]
    return d


def _dirs(dataset: str) -> str:
    """Markdown of a results' dataset entry: several directories (``os.pathsep``-joined) as ``a`` + ``b``."""
    return " + ".join(f"`{d}`" for d in dataset.split(os.pathsep) if d) or "`?`"


def format_percent(x: Any, ours: bool = True) -> str:
    """A table cell: a fraction (ours, 0-1) or a paper figure (already in %) as ``"99.67%"``; None as ``"-"``."""
    if x is None:
        return "-"
    return f"{100.0 * float(x):.2f}%" if ours else f"{float(x):.2f}%"


def _rate_key(d: Mapping[str, Any] | None, fs: str) -> Any:
    if not isinstance(d, Mapping):
        return None
    for k, v in d.items():
        try:
            if abs(float(k) - float(fs)) < 1e-6:
                return v
        except ValueError:
            continue
    return None


def confusion_errors(confusion: Any, defect: str) -> tuple[float, float, float]:
    """``(within one class, mean absolute degree error, mean signed degree error)`` of a
    confusion matrix (rows true, columns predicted); the errors in the class unit, signed as
    predicted minus true."""
    cm = np.asarray(confusion, dtype=float)
    if cm.ndim != 2 or cm.shape[0] != cm.shape[1] or not cm.sum() > 0:
        raise ValueError(f"confusion must be a non-empty square matrix; got shape {cm.shape}")
    ii, jj = np.indices(cm.shape)
    vals = np.asarray(degree_classes(defect).values, dtype=float)
    n = cm.sum()
    return (float(cm[np.abs(ii - jj) <= 1].sum() / n), float((cm * np.abs(vals[jj] - vals[ii])).sum() / n),
            float((cm * (vals[jj] - vals[ii])).sum() / n))


def plot_confusion(confusion: Any, defect: str, title: str, path: str | Path) -> Path:
    """PNG of a confusion matrix (rows true, columns predicted) with the class values as ticks."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cm = np.asarray(confusion, dtype=float)
    cls = degree_classes(defect)
    row = cm.sum(1, keepdims=True)
    frac = np.divide(cm, row, out=np.zeros_like(cm), where=row > 0)
    fig, ax = plt.subplots(figsize=(1.2 + 0.38 * cm.shape[0], 1.0 + 0.36 * cm.shape[0]))
    im = ax.imshow(frac, cmap="Blues", vmin=0, vmax=1)
    ticks = [f"{v:g}" for v in cls.values]
    ax.set_xticks(range(len(ticks)), ticks, rotation=90, fontsize=7)
    ax.set_yticks(range(len(ticks)), ticks, fontsize=7)
    ax.set_xlabel(f"predicted {cls.quantity}")
    ax.set_ylabel(f"true {cls.quantity}")
    for i in range(cm.shape[0]):
        for j in range(cm.shape[1]):
            if cm[i, j]:
                ax.text(j, i, int(cm[i, j]), ha="center", va="center", fontsize=6,
                        color="white" if frac[i, j] > 0.5 else "black")
    fig.colorbar(im, ax=ax, fraction=0.046, label="fraction of true class")
    ax.set_title(title, fontsize=9)
    fig.tight_layout()
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def experiments_wall_s(setup: dict[str, Any]) -> tuple[float | None, bool]:
    """Wall time of the runs behind a results file's tables, s, and whether it is exact.

    Exact when every defect's setup names its run (results written since runs were recorded):
    the sum over those runs, each counted once, so a run whose rows later results replaced no
    longer counts. Otherwise ``setup["wall_s"]``, which for merged results is the sum over every
    merged file, replaced rows included (not exact).
    """
    per_defect = setup.get("per_defect") or {}
    behind = list(per_defect.values()) + [v for t in (setup.get("rows_from") or {}).values() for v in t.values()]
    if per_defect and all("run_wall_s" in v for v in behind):
        runs = {v["run"]: float(v["run_wall_s"]) for v in behind}
        return sum(runs.values()), True
    wall = setup.get("wall_s")
    return (None if wall is None else float(wall)), setup.get("merged_results", 1) <= 1


def _jittered_section(results: Mapping[str, Any], defects: list[str], vehicles: list[str], dirs: list[str],
                      per_defect: Mapping[str, Any]) -> list[str]:
    """Tables 11 and 14 again with the span start off by up to ``start_jitter_m`` (models trained for it)."""
    jit = results.get("jittered") or {}
    rows = [d for d in defects if d in jit.get("table11", {}) or d in jit.get("table14", {})]
    if not rows:
        return []
    lines = ["", "## The span start off, as stage 1 gives it (ours, extra)", "",
             "The same held-out runs, each read from a start drawn uniformly within the model's "
             "`start_jitter_m` of the exact one (a stage-1 fastener or CA span starts at a 5 m window "
             "boundary, not at the defect). The tables above read the exact start.", "",
             "| Defect | start off by up to | Input / method | " + " | ".join(vehicles + dirs) + " |",
             "|---|---|---|" + "---|" * (len(vehicles) + len(dirs))]
    for d in rows:
        j = (per_defect.get(d, {}).get("span") or {}).get("start_jitter_m")
        off = f"+-{j:g} m" if j else "?"
        t11 = [format_percent(nested_get(jit, "table11", d, v)) for v in vehicles]
        lines.append(f"| {DEFECT_TITLES[d]} | {off} | 4 wheelsets / proposed | " + " | ".join(t11 + ["-"] * len(dirs)) + " |")
        for m, name in _METHOD_NAMES.items():
            vals = [nested_get(jit, "table14", d, k, m) for k in dirs]
            if all(v is None for v in vals):
                continue
            lines.append(f"| {DEFECT_TITLES[d]} | {off} | {name} | " + " | ".join(["-"] * len(vehicles)
                                                                            + [format_percent(v) for v in vals]) + " |")
    return lines


def write_degree_report(results: Mapping[str, Any] | str | Path, out_dir: str | Path) -> Path:
    """Write ``degree_report.md`` (Tables 11-14, Fig. 14), the PNGs and the results JSON; returns the .md path."""
    if isinstance(results, (str, Path)):
        results = json.loads(Path(results).read_text())
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    (out / "degree_results.json").write_text(json.dumps(results, indent=1, sort_keys=True))
    setup = results.get("setup", {})
    vehicles = setup.get("vehicles", ["CRH3", "CRH2"])
    lines = ["# Defect degree recognition (seed 000 §5.2-5.3): ours vs the paper", ""]
    datasets = sorted({str(v.get("dataset")) for v in (setup.get("per_defect") or {}).values()}) \
        or [str(setup.get("dataset", "?"))]
    lines += [f"Dataset{'s' if len(datasets) > 1 else ''} " + ", ".join(_dirs(d) for d in datasets)
              + f"; held-out test speeds {setup.get('test_speeds_kmh', '?')} km/h "
              "(their irregularity seeds are never used in training). Accuracy on the held-out runs; "
              "paper's figures in brackets.", ""]
    if setup.get("counts"):
        lines.append("Runs per defect and vehicle (train / test): " + "; ".join(
            f"{d}: " + ", ".join(f"{v} {c['train']}/{c['test']}" for v, c in cv.items())
            for d, cv in setup["counts"].items()))
        lines.append("")
    def network(s: dict[str, Any]) -> str:
        head = f", positional head {s['head_positions']}" if int(s.get("head_positions") or 1) > 1 else ""
        best = s.get("select_on", "val_loss").replace("val_", "validation ")
        k = int(s.get("ensemble") or 1)
        seeds = (f"seeds {s.get('seed')}-{int(s.get('seed') or 0) + k - 1} (ensemble of {k}, mean probability)"
                 if k > 1 else f"seed {s.get('seed')}")
        return (f"width {s.get('width')}, layers {s.get('layers')}, FC {s.get('fc_dims')}{head}; "
                f"up to {s.get('epochs')} epochs, early stopping (patience {s.get('patience')}, best epoch by "
                f"{best}) on a {s.get('val_fraction')} validation split of the training runs; transfer "
                f"{s.get('transfer_epochs')} epochs, k = {s.get('k_scale')}, target BatchNorm "
                f"{s.get('target_batchnorm')}; {seeds}")

    def warm_start(v: dict[str, Any]) -> str:
        warm = v.get("initialised_from") or {}
        return ("; the 4-wheelset models warm-started from " + ", ".join(f"`{x}`" for x in warm.values())
                if warm else "")

    per_defect = setup.get("per_defect") or {}
    distinct = {json.dumps(v, sort_keys=True) for v in per_defect.values()}
    if len(distinct) > 1:
        lines += ["Per defect (they were run apart):", "", "| Defect | Dataset | Input | Network |", "|---|---|---|---|"]
        for d, v in per_defect.items():
            sp = v.get("span") or {}
            opts = [k for k in ("measured_minus_reference", "reference_rms_normalise", "gain_normalise") if sp.get(k)]
            if sp.get("log_amplitude_mps2"):
                opts.append(f"log_amplitude_mps2={sp['log_amplitude_mps2']}")
            jit = (f" from {sp.get('span_before_m')} m ahead, trained for a start off by up to "
                   f"+-{sp['start_jitter_m']:g} m" if sp.get("start_jitter_m") else "")
            inp = f"{sp.get('samples')} samples over {sp.get('span_length_m')} m{jit}; " + (", ".join(opts) or "raw")
            lines.append(f"| {DEFECT_TITLES.get(d, d)} | {_dirs(str(v.get('dataset')))} | {inp} | "
                         f"{network(v.get('settings') or {})}{warm_start(v)} |")
        lines.append("")
    elif setup.get("settings"):
        only = next(iter(per_defect.values()), {})
        lines += [f"Network: {network(setup['settings'])}{warm_start(only)}.", ""]
    table_names = {"table11": "Table 11", "table12": "Table 12", "table13": "Table 13", "table14": "Table 14",
                   "confusion": "Fig. 14"}
    for d, tables in (setup.get("rows_from") or {}).items():
        for t, v in tables.items():
            lines += [f"{DEFECT_TITLES.get(d, d)}, {table_names.get(t, t)}: from an earlier run ("
                      f"{_dirs(str(v.get('dataset')))}; {network(v.get('settings') or {})}{warm_start(v)}), "
                      "not the run described above.", ""]
    defects = [d for d in ("corrugation", "fastener_looseness", "ca_void")
               if any(d in results.get(t, {}) for t in ("table11", "table12", "table13", "table14", "confusion"))]

    def cell(ours: Any, paper: Any) -> str:
        return f"{format_percent(ours)} ({format_percent(paper, ours=False)})"

    lines += ["Chance level (uniform guess): " + ", ".join(
        f"{DEFECT_TITLES[d]} {100 / degree_classes(d).num_classes:.1f}%" for d in defects) + ".", ""]
    lines += ["## Table 11: degree accuracy by input", "",
              "| Defect | Input / model | " + " | ".join(vehicles) + " |",
              "|---|---|" + "---|" * len(vehicles)]
    members: list[str] = []
    for d in defects:
        for key, name in (("svm", "Feature vector / SVM"), ("1 wheelset", "1 wheelset / proposed"),
                          ("4 wheelsets", "4 wheelsets / proposed")):
            ours = [nested_get(results, "table11", d, v, key) for v in vehicles]
            if all(o is None for o in ours):  # a row this run did not compute
                continue
            lines.append(f"| {DEFECT_TITLES[d]} | {name} | " + " | ".join(
                cell(o, nested_get(PAPER, "table11", d, v, key)) for o, v in zip(ours, vehicles)) + " |")
        for v in vehicles:
            acc = nested_get(results, "confusion", d, v, "member_accuracy")
            if acc:
                members.append(f"{DEFECT_TITLES[d]} {v}: " + ", ".join(f"{100 * a:.2f}" for a in acc) + " %")
    if members:
        lines += ["", "The 4-wheelset models are seed ensembles; their members alone reach: "
                  + "; ".join(members) + "."]
    # a run restricted to some tables (setup "tables") leaves the others out instead of showing dashes
    run_tables = set(setup.get("tables") or ("11", "12", "13", "14"))
    if "12" in run_tables:
        lines += ["", "## Table 12: sampling rate", "",
                  "| Defect | Rate | " + " | ".join(vehicles) + " |", "|---|---|" + "---|" * len(vehicles)]
        for d in defects:
            for fs in ("10000", "5000", "2500"):
                lines.append(f"| {DEFECT_TITLES[d]} | {float(fs) / 1000:g} kHz | " + " | ".join(
                    cell(_rate_key(nested_get(results, "table12", d, v), fs), nested_get(PAPER, "table12", d, v, fs))
                    for v in vehicles) + " |")
    if "13" in run_tables:
        t13v = setup.get("table13_vehicle", vehicles[0])
        lines += ["", f"## Table 13: recognition models (ours on {t13v})", "",
                  "| Defect | " + " | ".join(_ARCH_NAMES.values()) + " |", "|---|" + "---|" * len(_ARCH_NAMES)]
        for d in defects:
            lines.append(f"| {DEFECT_TITLES[d]} | " + " | ".join(
                cell(nested_get(results, "table13", d, a), nested_get(PAPER, "table13", d, a)) for a in _ARCH_NAMES) + " |")
    dirs = [f"{vehicles[0]}->{vehicles[1]}", f"{vehicles[1]}->{vehicles[0]}"] if len(vehicles) > 1 else []
    lines += ["", "## Table 14: transfer to the other vehicle (no target labels)", "",
              "| Defect | Method | " + " | ".join(dirs) + " |", "|---|---|" + "---|" * len(dirs)]
    for d in defects:
        for m, name in _METHOD_NAMES.items():
            if not any(nested_get(results, "table14", d, k, m) is not None for k in dirs):
                continue  # a method this run left out (or the extra AdaBN row of older results)
            lines.append(f"| {DEFECT_TITLES[d]} | {name} | " + " | ".join(
                cell(nested_get(results, "table14", d, k, m), nested_get(PAPER, "table14", d, k, m)) for k in dirs) + " |")
    lines += ["", "## Fig. 14: confusion matrices of the 4-wheelset models", "",
              "| Defect | Vehicle | n | accuracy | macro precision | micro precision | macro recall | micro recall "
              "| within 1 class (ours) | mean abs. degree error (ours) |",
              "|---|---|---|---|---|---|---|---|---|---|"]
    images: list[str] = []
    for d in defects:
        for v in vehicles:
            met = nested_get(results, "confusion", d, v)
            if not met:
                continue
            p = {**PAPER["fig14"][d]}
            p.setdefault("accuracy", nested_get(PAPER, "table11", d, v, "4 wheelsets"))
            within, mae, _ = confusion_errors(met["confusion"], d)
            lines.append(f"| {DEFECT_TITLES[d]} | {v} | {met['n']} | " + " | ".join(
                cell(met.get(k), p.get(k)) for k in ("accuracy", "macro_precision", "micro_precision",
                                                    "macro_recall", "micro_recall"))
                + f" | {format_percent(within)} | {mae:.3g} {degree_classes(d).unit} |")
            png = plot_confusion(met["confusion"], d, f"{DEFECT_TITLES[d]}, {v}: accuracy "
                                 f"{100 * met['accuracy']:.1f}%", out / f"confusion_{d}_{v}.png")
            images.append(f"![{d} {v}]({png.name})")
    lines += _jittered_section(results, defects, vehicles, dirs, per_defect)
    lines += [""] + images
    wall, exact = experiments_wall_s(setup)
    if wall is not None:
        lines += ["", f"Wall time of the experiments: {wall / 60:.1f} min." if exact else
                  f"Wall time of the experiments: {wall / 60:.1f} min, summed over the merged results "
                  "files, runs whose rows later results replaced included."]
    md = out / "degree_report.md"
    md.write_text("\n".join(lines) + "\n")
    return md
