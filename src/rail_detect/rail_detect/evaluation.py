"""Evaluation of the stage-1 models: held-out accuracies, baselines, noise robustness,
localisation, and the Markdown report with PNG plots (matplotlib, Agg backend).

Two protocols, both reported:

* **held-out speeds** (the targets of issue 6): the shipped models are trained on the training
  speeds only; the test rows are every window of the runs at the held-out speeds (their
  irregularity seeds were never seen either). The NBM and RBF-network baselines are fitted on the
  same training rows.
* **paper protocol** (seed 000 Table 8): a class-balanced random 80/20 split of the windows of all
  runs (``stage1.balanced_split``), every classifier fitted on the 80 %. Windows of one run fall on
  both sides, so this is optimistic; it is the comparison with the paper's numbers.

Localisation replays the windows of every held-out run through
:class:`~rail_detect.detector.StreamingDetector` (fea1 / fea2 / support indices, in mileage
order) and scores the reports against the run's defect span
(:func:`rail_detect.scoring.score_reports`): hits, misses, false alarms (on healthy twins too),
and the mileage error of each hit (centre to centre).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from rail_detect.stage1 import RBFNetworkClassifier, SUPPORT_CLASSES, balanced_split
from rail_detect.training_data import EXCLUDED, TrainingData, WindowTable, group_split

__all__ = ['PAPER_TABLE8', 'PAPER_TABLE9', 'ClassifierEvaluation', 'LocalisationEvaluation',
           'Stage1Evaluation', 'evaluate_stage1', 'replay_run', 'write_report']

#: Seed 000 Table 8, average over the 4 cases (accuracy, %).
PAPER_TABLE8 = {'classifier1': {'NBM': 57.00, 'RBF': 70.31, 'SVM': 98.66},
                'classifier2': {'NBM': 86.31, 'RBF': 22.72, 'SVM': 89.09}}
#: Seed 000 Table 9, SVM, average over the 4 cases, by noise level % (accuracy, %).
PAPER_TABLE9 = {'classifier1': {1.0: 98.66, 3.0: 98.88, 5.0: 98.51},
                'classifier2': {1.0: 90.57, 3.0: 87.50, 5.0: 85.72}}
TARGETS = {'classifier1': 98.7, 'classifier2': 89.1, 'median_localisation_error_m': 2.0}


def _labels(table: WindowTable, mask: np.ndarray) -> np.ndarray:
    y = table.label[mask]
    return y.astype(int) if table.feature_set == 'fea1' else y.astype(str)


def _baselines(random_state: int) -> dict[str, Any]:
    from sklearn.naive_bayes import GaussianNB
    from sklearn.pipeline import make_pipeline
    from sklearn.preprocessing import StandardScaler
    return {'NBM': make_pipeline(StandardScaler(), GaussianNB()),
            'RBF': RBFNetworkClassifier(random_state=random_state)}


@dataclass
class ClassifierEvaluation:
    """Figures of one classifier (accuracies as fractions)."""

    name: str
    classes: list
    heldout: dict[str, float]            # model name -> accuracy (held-out speeds, 1 % noise)
    heldout_balanced: dict[str, float]   # model name -> balanced accuracy (mean class recall)
    heldout_by_noise: dict[float, float]  # noise % -> SVM balanced accuracy (held-out speeds)
    paper_protocol: dict[str, float]      # model name -> accuracy (balanced 80/20 split)
    confusion: np.ndarray                 # SVM, held-out speeds, 1 % noise (rows true)
    n_train: int
    n_test: int
    best_params: dict[str, Any] = field(default_factory=dict)


@dataclass
class LocalisationEvaluation:
    """Detection and localisation on the held-out runs."""

    hits: int
    misses: int
    false_alarms: int
    duplicates: int
    false_alarms_healthy: int
    healthy_runs: int
    errors_m: dict[str, list[float]]  # defect type -> mileage errors of the hits
    rows: list[dict[str, Any]]

    @property
    def discrete_errors_m(self) -> list[float]:
        return [e for k, v in self.errors_m.items() if k != 'rail_corrugation' for e in v]


@dataclass
class Stage1Evaluation:
    classifier1: ClassifierEvaluation
    classifier2: ClassifierEvaluation
    localisation: LocalisationEvaluation | None
    test_speeds_kmh: list[float]
    noise_levels: list[float]


def _evaluate_classifier(name: str, table: WindowTable, model: Any, test_speeds: Sequence[float],
                         noise_levels: Sequence[float], random_state: int) -> ClassifierEvaluation:
    from sklearn.base import clone
    from sklearn.metrics import balanced_accuracy_score, confusion_matrix

    from rail_detect.stage1_model import make_classifier

    test = group_split(table.speed_kmh, test_speeds)
    ok = table.trainable
    train = ok & ~test
    base_noise = min(noise_levels)
    test_ref = ok & test & np.isclose(table.noise_percent, base_noise)
    y_tr = _labels(table, train)
    y_te = _labels(table, test_ref)
    classes = sorted(set(y_tr.tolist()) | set(y_te.tolist()))
    heldout, balanced = {}, {}
    for bname, est in _baselines(random_state).items():
        fitted = clone(est).fit(table.X[train], y_tr)
        pb = fitted.predict(table.X[test_ref])
        heldout[bname] = float(np.mean(pb == y_te))
        balanced[bname] = float(balanced_accuracy_score(y_te, pb))
    pred = model.predict(table.X[test_ref])
    heldout['SVM'] = float(np.mean(pred == y_te))
    balanced['SVM'] = float(balanced_accuracy_score(y_te, pred))
    by_noise = {}
    for p in noise_levels:
        m = ok & test & np.isclose(table.noise_percent, p)
        if m.any():
            by_noise[float(p)] = float(balanced_accuracy_score(_labels(table, m),
                                                               model.predict(table.X[m])))
    # paper protocol: balanced random 80/20 split of all windows at the base noise level
    pool = np.flatnonzero(ok & np.isclose(table.noise_percent, base_noise) | (ok & ~test))
    y_pool = _labels(table, pool)
    tr_i, te_i = balanced_split(y_pool, 0.2, seed=random_state)
    paper = {}
    models = {**_baselines(random_state), 'SVM': make_classifier(random_state=random_state)}
    for mname, est in models.items():
        fitted = clone(est).fit(table.X[pool[tr_i]], y_pool[tr_i])
        paper[mname] = float(np.mean(fitted.predict(table.X[pool[te_i]]) == y_pool[te_i]))
    cm = confusion_matrix(y_te, pred, labels=classes)
    svm = model[-1] if hasattr(model, 'steps') else model
    return ClassifierEvaluation(name, classes, heldout, balanced, by_noise, paper, cm,
                                int(train.sum()), int(test_ref.sum()),
                                dict(getattr(svm, 'best_params_', {})))


# --------------------------------------------------------------------------------------------
# replay and localisation

def _vectors(table: WindowTable, rows: np.ndarray, feature_set: str) -> list[Any]:
    from rail_msgs_py.codecs import TrackFeatureVector
    return [TrackFeatureVector(names=table.names, values=table.X[i],
                               wheelset=int(table.wheelset[i]),
                               mileage_start_m=float(table.mileage_start_m[i]),
                               mileage_end_m=float(table.mileage_end_m[i]),
                               speed_mps=float(table.speed_mps[i]), feature_set=feature_set)
            for i in rows]


def _index_vectors(table: WindowTable, rows: np.ndarray) -> list[Any]:
    from rail_msgs_py.codecs import TrackFeatureVector
    out = []
    for i in rows:
        p2p = table.indices.get('ptp_vertical_mps2')
        if p2p is None or not math.isfinite(p2p[i]):
            continue
        out.append(TrackFeatureVector(
            names=('ptp_vertical_mps2',), values=np.array([p2p[i]]),
            wheelset=int(table.wheelset[i]), mileage_start_m=float(table.mileage_start_m[i]),
            mileage_end_m=float(table.mileage_end_m[i]), speed_mps=float(table.speed_mps[i]),
            feature_set='indices'))
    return out


def replay_run(models: Any, data: TrainingData, run_index: int, noise_percent: float,
               config: Any = None) -> list[Any]:
    """Stream the stored windows of one run through a fresh detector; its final reports.

    Returns the latest version of every report (one per ``defect_id``).
    """
    from rail_detect.detector import DetectorConfig, StreamingDetector

    det = StreamingDetector(models, config or DetectorConfig())
    records = []
    for table, fs in ((data.fea1, 'fea1'), (data.fea2, 'fea2')):
        rows = np.flatnonzero((table.run_index == run_index) &
                              np.isclose(table.noise_percent, noise_percent))
        records += _vectors(table, rows, fs)
        if fs == 'fea2':
            records += _index_vectors(table, rows)
    records.sort(key=lambda r: (r.mileage_end_m, r.wheelset))
    latest: dict[str, Any] = {}
    for r in records:
        for d in det.on_track_features(r):
            latest[d.defect_id] = d
    for d in det.flush():
        latest[d.defect_id] = d
    return list(latest.values())


def _evaluate_localisation(models: Any, data: TrainingData, dataset_dir: str | Path,
                           test_speeds: Sequence[float], noise_percent: float
                           ) -> LocalisationEvaluation:
    from rail_detect.scoring import score_reports
    from rail_detect.training_data import defect_span_m
    from rail_msgs_py.codecs import DefectTruth
    from rail_sim.dataset.store import Dataset

    with Dataset(dataset_dir) as ds:
        specs = ds.specs
    runs = sorted(set(np.concatenate([
        t.run_index[group_split(t.speed_kmh, test_speeds) & np.isclose(t.noise_percent,
                                                                       noise_percent)]
        for t in (data.fea1, data.fea2) if len(t)]).tolist()))
    hits = misses = fas = dups = fa_healthy = healthy = 0
    errors: dict[str, list[float]] = {}
    rows = []
    for i in runs:
        spec = specs[i]
        reports = replay_run(models, data, i, noise_percent)
        truth = []
        span = defect_span_m(spec.defect)
        if span is not None:
            truth.append(DefectTruth(spec.label, span[0], span[1]))
        score = score_reports(reports, truth)
        hits += score.hits
        misses += score.misses
        fas += score.false_alarms
        dups += score.duplicates
        if spec.defect is None:
            healthy += 1
            fa_healthy += score.false_alarms
        for o in score.outcomes:
            if o.kind == 'hit' and o.mileage_error_m is not None:
                errors.setdefault(o.truth.defect_type, []).append(float(o.mileage_error_m))
        rows.append({'run': i, 'label': spec.label, 'degree': spec.degree,
                     'speed_kmh': spec.speed_kmh, 'hits': score.hits, 'misses': score.misses,
                     'false_alarms': score.false_alarms,
                     'reports': [f'{r.defect_type}@{r.mileage_start_m:.0f}-{r.mileage_end_m:.0f}'
                                 for r in reports]})
    return LocalisationEvaluation(hits, misses, fas, dups, fa_healthy, healthy, errors, rows)


def evaluate_stage1(models: Any, data: TrainingData, dataset_dir: str | Path | None = None,
                    test_speeds_kmh: Sequence[float] | None = None, random_state: int = 0
                    ) -> Stage1Evaluation:
    """All figures of the report (see the module docstring).

    ``test_speeds_kmh`` defaults to the held-out speeds recorded in the models' metadata.
    Localisation needs ``dataset_dir`` (the runs' defect spans); it is skipped without it.
    """
    speeds = list(test_speeds_kmh if test_speeds_kmh is not None
                  else models.extra.get('test_speeds_kmh', []))
    if not speeds:
        raise ValueError('test_speeds_kmh: not given and not in the model metadata')
    levels = list(data.noise_levels)
    from rail_detect.stage1_model import with_depth_estimate
    c1 = _evaluate_classifier('classifier1', with_depth_estimate(data.fea1,
                                                                 models.corrugation_gain),
                              models.classifier1, speeds, levels, random_state)
    c2 = _evaluate_classifier('classifier2', data.fea2, models.classifier2, speeds, levels,
                              random_state)
    loc = (_evaluate_localisation(models, data, dataset_dir, speeds, min(levels))
           if dataset_dir is not None else None)
    return Stage1Evaluation(c1, c2, loc, speeds, levels)


# --------------------------------------------------------------------------------------------
# report

def _pct(x: float | None) -> str:
    return '-' if x is None or (isinstance(x, float) and math.isnan(x)) else f'{100 * x:.2f}%'


def _plot_confusion(ax: Any, ev: ClassifierEvaluation, title: str) -> None:
    cm = ev.confusion
    ax.imshow(cm, cmap='Blues')
    labels = [str(c).replace('_', ' ') for c in ev.classes]
    ax.set_xticks(range(len(labels)), labels, rotation=30, ha='right', fontsize=8)
    ax.set_yticks(range(len(labels)), labels, fontsize=8)
    for i in range(cm.shape[0]):
        for j in range(cm.shape[1]):
            ax.text(j, i, str(cm[i, j]), ha='center', va='center',
                    color='white' if cm[i, j] > cm.max() / 2 else 'black')
    ax.set_xlabel('predicted')
    ax.set_ylabel('true')
    ax.set_title(title, fontsize=9)


def write_report(ev: Stage1Evaluation, data: TrainingData, models: Any, out_dir: str | Path
                 ) -> Path:
    """Write ``report.md`` and its PNG plots into ``out_dir``; returns the Markdown path."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    c1, c2, loc = ev.classifier1, ev.classifier2, ev.localisation

    fig, axes = plt.subplots(1, 2, figsize=(10, 4.2))
    _plot_confusion(axes[0], c1, 'classifier 1 (FEA1 -> corrugation level)')
    _plot_confusion(axes[1], c2, 'classifier 2 (FEA2 -> support condition)')
    fig.tight_layout()
    fig.savefig(out / 'confusion_matrices.png', dpi=110)
    plt.close(fig)

    # Fig. 8: DCI vs corrugation depth
    t = data.fea1
    m = (t.label != EXCLUDED) & np.isfinite(t.indices.get('DCI', np.full(len(t), np.nan)))
    fig, ax = plt.subplots(figsize=(5.5, 4))
    depth = np.where(np.isnan(t.degree) | (t.label == 0), 0.0, t.degree)
    if m.any():
        ax.scatter(depth[m], t.indices['DCI'][m], s=8, alpha=0.5)
        ds = sorted(set(depth[m].tolist()))
        ax.plot(ds, [np.median(t.indices['DCI'][m][depth[m] == d]) for d in ds], 'k-o', ms=3,
                label='median')
        ax.set_yscale('log')
        ax.legend()
    ax.set_xlabel('corrugation depth (mm), 0 = none')
    ax.set_ylabel('DCI')
    ax.set_title('DCI vs corrugation depth (cf. seed 000 Fig. 8)', fontsize=9)
    fig.tight_layout()
    fig.savefig(out / 'dci_vs_depth.png', dpi=110)
    plt.close(fig)

    # the depth estimate classifier 1 leans on, against the true depth (held-out speeds marked)
    gain = getattr(models, 'corrugation_gain', None)
    if gain is not None:
        from rail_detect.stage1_model import with_depth_estimate
        t = with_depth_estimate(data.fea1, gain)
        corr = np.isin(t.label.astype(str), ['1', '2', '3']) & (t.degree > 0)
        held = group_split(t.speed_kmh, ev.test_speeds_kmh)
        fig, ax = plt.subplots(figsize=(5.5, 4))
        for sel, name, colour in ((corr & ~held, 'training speeds', 'tab:blue'),
                                  (corr & held, 'held-out speeds', 'tab:red')):
            if sel.any():
                ax.scatter(t.degree[sel], t.X[sel, -1], s=8, alpha=0.5, color=colour, label=name)
        ax.plot([0.03, 0.11], [0.03, 0.11], 'k--', lw=0.8, label='estimate = depth')
        for b in (0.055, 0.085):
            ax.axvline(b, color='0.7', lw=0.8)
        ax.set_xlabel('corrugation depth (mm)')
        ax.set_ylabel('depth estimate A / G(V, f) (mm)')
        ax.set_title('depth estimate of classifier 1 (level bounds grey)', fontsize=9)
        ax.legend(fontsize=8)
        fig.tight_layout()
        fig.savefig(out / 'depth_estimate_vs_depth.png', dpi=110)
        plt.close(fig)

    # Fig. 10: VDI vs LDI
    t = data.fea2
    fig, ax = plt.subplots(figsize=(5.5, 4))
    lo, hi = np.inf, -np.inf
    for lab, colour in zip(SUPPORT_CLASSES, ('tab:green', 'tab:blue', 'tab:red')):
        sel = ((t.label == lab) & np.isfinite(t.indices['VDI']) & np.isfinite(t.indices['LDI'])
               & (t.indices['VDI'] > 0) & (t.indices['LDI'] > 0))
        if sel.any():
            ax.scatter(t.indices['LDI'][sel], t.indices['VDI'][sel], s=8, alpha=0.5,
                       color=colour, label=lab.replace('_', ' '))
            both = np.concatenate([t.indices['LDI'][sel], t.indices['VDI'][sel]])
            lo, hi = min(lo, both.min()), max(hi, both.max())
    if np.isfinite(lo):
        ax.set_xscale('log')
        ax.set_yscale('log')
        ax.plot([lo, hi], [lo, hi], 'k--', lw=0.8, label='VDI = LDI')
    ax.set_xlabel('LDI')
    ax.set_ylabel('VDI')
    ax.legend(fontsize=8)
    ax.set_title('VDI vs LDI (cf. seed 000 Fig. 10)', fontsize=9)
    fig.tight_layout()
    fig.savefig(out / 'vdi_vs_ldi.png', dpi=110)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(5.5, 4))
    if loc is not None and loc.errors_m:
        bins = np.arange(0, max(12.0, max(max(v) for v in loc.errors_m.values()) + 1), 0.5)
        ax.hist([v for v in loc.errors_m.values()], bins=bins, stacked=True,
                label=[k.replace('_', ' ') for k in loc.errors_m])
        ax.legend(fontsize=8)
    ax.set_xlabel('localisation error |report centre - defect centre| (m)')
    ax.set_ylabel('hits')
    ax.set_title('Localisation error, held-out runs', fontsize=9)
    fig.tight_layout()
    fig.savefig(out / 'localisation_errors.png', dpi=110)
    plt.close(fig)

    L = []
    L.append('# Stage-1 evaluation\n')
    L.append(f'Models: `{getattr(models, "path", "")}` ({models.version}), trained '
             f'{models.trained_at}; training data manifest `{models.manifest_sha256[:16]}`.')
    L.append(f'Data: `{data.dataset}`, {len(data.fea1)} fea1 and {len(data.fea2)} fea2 windows. '
             f'Held-out speeds: {ev.test_speeds_kmh} km/h (all their irregularity seeds); '
             f'noise levels {ev.noise_levels} % of RMS.\n')
    L.append('## Classifier accuracy (analogue of seed 000 Table 8)\n')
    L.append('Held-out = trained on the training speeds, tested on every window of the held-out '
             f'speeds at {min(ev.noise_levels):g} % noise (the target protocol). Paper protocol = '
             'class-balanced random 80/20 split of the windows (windows of one run on both '
             'sides). Paper = seed 000 Table 8, average of the 4 cases.\n')
    L.append('Balanced = mean recall over the classes, i.e. the accuracy on a class-balanced '
             'test set as in the paper; the held-out windows are mostly normal.\n')
    L.append('| classifier | model | held-out, balanced (ours) | held-out, plain (ours) | '
             'paper protocol (ours) | paper |')
    L.append('|---|---|---|---|---|---|')
    for ev_c in (c1, c2):
        for mname in ('NBM', 'RBF', 'SVM'):
            L.append(f'| {ev_c.name} | {mname} | {_pct(ev_c.heldout_balanced.get(mname))} | '
                     f'{_pct(ev_c.heldout.get(mname))} | '
                     f'{_pct(ev_c.paper_protocol.get(mname))} | '
                     f'{PAPER_TABLE8[ev_c.name][mname]:.2f}% |')
    L.append(f'\nTraining / held-out windows: classifier 1 {c1.n_train} / {c1.n_test}, '
             f'classifier 2 {c2.n_train} / {c2.n_test}. SVM hyper-parameters (CV on the training '
             f'split): classifier 1 {c1.best_params}, classifier 2 {c2.best_params}.\n')
    L.append('## Noise robustness (analogue of seed 000 Table 9), SVM, held-out speeds, '
             'balanced accuracy\n')
    L.append('| classifier | noise | ours | paper |')
    L.append('|---|---|---|---|')
    for ev_c in (c1, c2):
        for p, acc in sorted(ev_c.heldout_by_noise.items()):
            paper = PAPER_TABLE9[ev_c.name].get(float(p))
            L.append(f'| {ev_c.name} | {p:g}% | {_pct(acc)} | '
                     f'{"-" if paper is None else f"{paper:.2f}%"} |')
    L.append('\n![confusion matrices](confusion_matrices.png)\n')
    L.append('## Indices\n')
    L.append('![DCI vs depth](dci_vs_depth.png) ![VDI vs LDI](vdi_vs_ldi.png)\n')
    if gain is not None:
        L.append('Classifier 1 also receives the depth estimate `A / G_w(V, lambda)`: the '
                 'window\'s amplitude at the corrugation frequency over the corrugation gain of '
                 f'its wheelset position, simulated for {gain.vehicle} by rail_sim '
                 f'({len(gain.speeds_mps)} speeds x {len(gain.wavelengths_m)} wavelengths '
                 f'{min(gain.wavelengths_m):.3f}-{max(gain.wavelengths_m):.3f} m, no labelled '
                 'data; `rail_detect.corrugation_gain`). DCI and H1..H9 drift with speed at one '
                 'depth; the estimate does not.\n')
        L.append('![depth estimate vs depth](depth_estimate_vs_depth.png)\n')
    L.append('## Localisation and false alarms (held-out runs)\n')
    if loc is None:
        L.append('Not computed (no dataset directory given).\n')
    else:
        disc = loc.discrete_errors_m
        med = float(np.median(disc)) if disc else math.nan
        L.append(f'{loc.hits} hits, {loc.misses} misses, {loc.false_alarms} false alarms '
                 f'({loc.false_alarms_healthy} on {loc.healthy_runs} healthy runs), '
                 f'{loc.duplicates} duplicates.\n')
        L.append('| defect | hits | median error (m) | max error (m) |')
        L.append('|---|---|---|---|')
        for k, v in sorted(loc.errors_m.items()):
            L.append(f'| {k} | {len(v)} | {np.median(v):.2f} | {np.max(v):.2f} |')
        missed = [r for r in loc.rows if r['misses']]
        if missed:
            L.append('\nMissed: ' + ', '.join(
                f"{r['label']} {r['degree']:g} (run {r['run']})" for r in missed) + '.')
        L.append(f'\nMedian localisation error of the discrete defects: {med:.2f} m.\n')
        L.append('![localisation errors](localisation_errors.png)\n')
    L.append('## Targets (issue 6)\n')
    L.append('| target | required | measured | met |')
    L.append('|---|---|---|---|')
    a1, a2 = 100 * c1.heldout_balanced['SVM'], 100 * c2.heldout_balanced['SVM']
    L.append(f'| classifier 1 balanced accuracy, held-out | >= 98.7% | {a1:.2f}% | '
             f'{"yes" if a1 >= 98.7 else "no"} |')
    L.append(f'| classifier 2 balanced accuracy, held-out | >= 89.1% | {a2:.2f}% | '
             f'{"yes" if a2 >= 89.1 else "no"} |')
    if loc is not None:
        disc = loc.discrete_errors_m
        med = float(np.median(disc)) if disc else math.nan
        L.append(f'| false alarms on healthy runs | 0 | {loc.false_alarms_healthy} | '
                 f'{"yes" if loc.false_alarms_healthy == 0 else "no"} |')
        L.append(f'| median localisation error, discrete defects | <= 2 m | {med:.2f} m | '
                 f'{"yes" if med <= 2 else "no"} |')
    path = out / 'report.md'
    path.write_text('\n'.join(L) + '\n')
    return path
