"""The evaluation report: tables beside the paper's numbers, plots, and figures that agree with
the confusion matrix."""
from __future__ import annotations

import numpy as np
import pytest

from rail_detect.evaluation import PAPER_TABLE8, evaluate_stage1, write_report
from rail_detect.stage1_model import train_stage1
from rail_detect.training_data import HealthyStatistics, TrainingData, WindowTable
from rail_features.corrugation import FEA1_NAMES
from rail_features.support_indices import FEA2_NAMES

from stage1_helpers import fea1, fea2

SPEEDS = (250.0, 275.0, 300.0, 325.0)


def _table(feature_set, classes, make, rng, per=12):
    rows, labels, speeds, seeds, noise = [], [], [], [], []
    for v in SPEEDS:
        for seed in (1, 2):
            for p in ((1.0, 3.0) if v == 300.0 else (1.0,)):
                for c in classes:
                    for _ in range(per):
                        rows.append(make(c, rng))
                        labels.append(c)
                        speeds.append(v)
                        seeds.append(seed)
                        noise.append(p)
    n = len(rows)
    X = np.vstack(rows)
    X[:, 0] = np.asarray(speeds) / 3.6
    return WindowTable(
        feature_set, tuple(FEA1_NAMES if feature_set == 'fea1' else FEA2_NAMES), X,
        np.array(labels, dtype=object), np.full(n, np.nan), np.arange(n) // 4,
        np.arange(n) % 4 + 1, np.zeros(n), np.full(n, 5.0), np.asarray(speeds) / 3.6,
        np.asarray(speeds), np.asarray(seeds), np.asarray(noise), np.zeros(n),
        {'DCI': rng.random(n)} if feature_set == 'fea1' else
        {'VDI': rng.random(n), 'LDI': rng.random(n), 'ptp_vertical_mps2': rng.random(n)})


@pytest.fixture(scope='module')
def evaluated():
    rng = np.random.default_rng(0)
    f1 = _table('fea1', [0, 1, 2, 3], fea1, rng)
    f2 = _table('fea2', ['normal', 'fastener_looseness', 'ca_mortar_disengagement'], fea2, rng)
    m = 200
    healthy = HealthyStatistics(np.full(m, 80.0), 2 + rng.random(m), 5 + rng.random(m),
                                np.full(m, 80.0), 30 + rng.random(m))
    td = TrainingData(f1, f2, healthy, 'c' * 64, 'synthetic', {}, (1.0, 3.0))
    models, _ = train_stage1(td, [300.0])  # no corrugation gain: FEA1 alone
    return td, models, evaluate_stage1(models, td, None, [300.0])


def test_heldout_figures_agree_with_the_confusion_matrix(evaluated):
    _, _, ev = evaluated
    for c in (ev.classifier1, ev.classifier2):
        cm = c.confusion
        assert cm.sum() == c.n_test
        assert c.heldout['SVM'] == pytest.approx(np.trace(cm) / cm.sum())
        recall = np.diag(cm) / cm.sum(axis=1)
        assert c.heldout_balanced['SVM'] == pytest.approx(recall.mean())
        assert set(c.heldout_by_noise) == {1.0, 3.0}
        # separable clusters: the SVM is right on the unseen speed
        assert c.heldout_balanced['SVM'] > 0.95


def test_report_has_tables_plots_and_the_papers_numbers(evaluated, tmp_path):
    td, models, ev = evaluated
    path = write_report(ev, td, models, tmp_path / 'report')
    text = path.read_text()
    for png in ('confusion_matrices.png', 'dci_vs_depth.png', 'vdi_vs_ldi.png',
                'localisation_errors.png'):
        assert (tmp_path / 'report' / png).stat().st_size > 1000
        # localisation needs the dataset's defect spans: not computed here
        assert (f'({png})' in text) == (png != 'localisation_errors.png')
    assert f'{PAPER_TABLE8["classifier1"]["SVM"]:.2f}%' in text
    assert f'{PAPER_TABLE8["classifier2"]["RBF"]:.2f}%' in text
    assert 'Table 9' in text and '| classifier1 | 3% |' in text
    assert '## Targets' in text and '>= 98.7%' in text


def test_train_and_evaluate_commands(tmp_path):
    """`railmon train stage1` then `railmon evaluate` on a dataset of a fast synthetic runner."""
    from rail_bringup.cli.main import main
    from rail_detect.stage1_model import Stage1Models
    from rail_sim.dataset.factory import generate
    from rail_sim.dataset.sweep import SweepConfig

    sweep = SweepConfig.from_mapping({
        'name': 'cli', 'seed': 3, 'vehicles': ['CRH3'], 'psds': ['chinese_hsr'],
        'speeds_kmh': [280, 300, 320], 'seeds_per_speed': 1, 'sampling_hz': 10000,
        'track': {'length_m': 100, 'defect_start_m': 40},
        'defects': {'rail_corrugation': {'depth_mm': [0.09], 'wavelength_m': [0.13],
                                         'length_m': 40},
                    'fastener_looseness': {'count': [3]}}})
    data = tmp_path / 'ds'
    generate(sweep, data, workers=1, runner='test_training_data:synthetic_run', progress=False)
    models = tmp_path / 'models'
    assert main(['train', 'stage1', '--data', str(data), '--out', str(models), '--test-speeds',
                 '300', '--noise', '3', '--no-dip', '--no-corrugation-gain', '--workers', '1',
                 '--no-progress']) == 0
    m = Stage1Models.load(models)
    assert m.extra['test_speeds_kmh'] == [300.0] and m.dip is None
    assert 'heldout_balanced_accuracy' in m.metrics['classifier2']
    assert (data / 'stage1_features.npz').is_file()  # the features cache
    report = tmp_path / 'report'
    assert main(['evaluate', '--data', str(data), '--models', str(models), '--report',
                 str(report), '--no-progress']) == 0
    text = (report / 'report.md').read_text()
    assert 'Held-out speeds: [300.0] km/h' in text and 'Median localisation error' in text
    # a dataset directory that is not one is a clear error
    assert 'not a dataset' in main(['train', 'stage1', '--data', str(tmp_path), '--out',
                                    str(models)])
