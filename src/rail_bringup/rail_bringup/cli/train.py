"""``railmon train <stage>``: train the detector's models from a generated dataset.

    railmon train stage1 --data DIR --out MODEL_DIR [--test-speeds 325] [--workers N]

Stages register here: stage 1 is defined in this module; another stage adds a module
``rail_bringup/cli/train_<stage>.py`` with ``add_parser(stages)`` (``stages`` is the
sub-parser collection of ``railmon train``), and it is picked up automatically.
"""
from __future__ import annotations

import argparse
import importlib
import pkgutil
from pathlib import Path
from typing import Any

FEATURES_CACHE = 'stage1_features.npz'
GAIN_CACHE = 'stage1_corrugation_gain.json'
DIP_CACHE = 'stage1_dip_calibration.npz'


def add_parser(subparsers: Any) -> None:
    parser = subparsers.add_parser('train', help="Train the detector's models from a dataset",
                                   description=__doc__.splitlines()[0])
    stages = parser.add_subparsers(dest='train_stage', metavar='<stage>')
    parser.set_defaults(_parser=parser)
    _add_stage1(stages)
    import rail_bringup.cli as cli_pkg
    for mod in sorted(m.name for m in pkgutil.iter_modules(cli_pkg.__path__)):
        if mod.startswith('train_'):
            importlib.import_module(f'rail_bringup.cli.{mod}').add_parser(stages)


def _add_stage1(stages: Any) -> None:
    p = stages.add_parser('stage1', help='SVM classifiers 1 and 2, wheel-flat thresholds, '
                                         'dipped-joint calibration (seed 000 §5.1)')
    p.add_argument('--data', type=Path, required=True, help='dataset directory')
    p.add_argument('--out', type=Path, required=True, help='model directory to write')
    p.add_argument('--test-speeds', type=float, nargs='+', default=[325.0],
                   help='held-out speeds, km/h (default 325); never used in fitting')
    p.add_argument('--noise', type=float, nargs='+', default=[1.0, 3.0, 5.0],
                   help='measurement noise levels, %% of RMS (default 1 3 5)')
    p.add_argument('--workers', type=int, default=None,
                   help='processes for the features (default: usable cores)')
    p.add_argument('--features-cache', type=Path, default=None,
                   help=f'features cache (default DATA/{FEATURES_CACHE}; reused when it matches)')
    p.add_argument('--no-dip', action='store_true',
                   help='skip the dipped-joint calibration runs (no dipped-joint reports)')
    p.add_argument('--no-corrugation-gain', action='store_true',
                   help="skip the vehicle's simulated corrugation gain (classifier 1 then sees "
                        "FEA1 without the depth estimate)")
    p.add_argument('--seed', type=int, default=0, help='random state of the classifiers')
    p.add_argument('--no-progress', action='store_true')
    p.set_defaults(func=cmd_stage1)


def load_or_build_features(data: Path, cache: Path | None, noise: list[float],
                           test_speeds: list[float], workers: int | None, progress: bool):
    """The stage-1 training data of ``data``, from the cache when it matches."""
    from rail_detect.training_data import TrainingData, build_training_data, default_workers
    from rail_features.pipeline import FeatureConfig
    from rail_detect.training_data import feature_config_dict

    cache = cache or data / FEATURES_CACHE
    fc = feature_config_dict(FeatureConfig())
    fresh = build = None
    if cache.is_file():
        try:
            fresh = TrainingData.load(cache)
        except (OSError, KeyError, ValueError):
            fresh = None
        if fresh is not None:
            from rail_sim.dataset.store import Dataset
            from rail_detect.model_store import manifest_hash
            import json
            with Dataset(data) as ds:
                m = json.loads((data / 'manifest.json').read_text())
                digest = manifest_hash({'config_hash': m['config_hash'],
                                        'runs': [ds.specs[i].run_id for i in ds.available]})
            from rail_features.corrugation import FEA1_NAMES
            from rail_features.support_indices import FEA2_NAMES
            from rail_detect.training_data import LABELLING_VERSION
            if (fresh.manifest_sha256 != digest or fresh.feature_config != fc
                    or fresh.labelling != LABELLING_VERSION
                    or tuple(fresh.fea1.names) != tuple(FEA1_NAMES)
                    or tuple(fresh.fea2.names) != tuple(FEA2_NAMES)
                    or list(fresh.noise_levels) != [float(x) for x in noise]):
                fresh = None
            elif not set(round(v, 3) for v in test_speeds) <= set(
                    round(float(v), 3) for v in fresh.fea2.speed_kmh[
                        fresh.fea2.noise_percent == max(noise)]):
                fresh = None
    if fresh is not None:
        print(f'features: reusing {cache}')
        return fresh
    build = build_training_data(data, noise_levels=noise, all_noise_speeds_kmh=test_speeds,
                                workers=workers or default_workers(), progress=progress)
    try:
        build.save(cache)
        print(f'features: cached in {cache}')
    except OSError as exc:
        print(f'features: cache not written ({exc})')
    return build


def dip_calibration(data: Path, td: Any, test_speeds: list[float], progress: bool):
    """Simulated dip runs at the training speeds (cached) -> DipCalibration."""
    import numpy as np

    from rail_detect.rules import fit_dip_calibration
    from rail_detect.training_data import simulate_dip_calibration

    speeds = sorted({round(float(v), 3) for v in td.fea2.speed_kmh}
                    - {round(v, 3) for v in test_speeds})
    cache = data / DIP_CACHE
    runs = None
    if cache.is_file():
        with np.load(cache) as z:
            if sorted(set(np.round(z['speed_mps'] * 3.6, 3).tolist())) == speeds:
                runs = {k: z[k] for k in z.files}
    if runs is None:
        runs = simulate_dip_calibration(speeds, progress=progress)
        try:
            np.savez(cache, **runs)
        except OSError:
            pass
    h = td.healthy
    keep = np.isin(np.round(h.ptp_speed_mps * 3.6, 3), speeds)
    return fit_dip_calibration(runs['speed_mps'], runs['angle_rad'], runs['p2p_mps2'],
                               h.ptp_speed_mps[keep], h.ptp_vertical_mps2[keep]), runs


def corrugation_gain(data: Path, workers: int | None, progress: bool):
    """The dataset vehicle's simulated corrugation gain (cached in DATA/GAIN_CACHE)."""
    import json

    from rail_detect.corrugation_gain import cached_corrugation_gain
    from rail_detect.training_data import default_workers

    vehicles = json.loads((data / 'manifest.json').read_text()).get('sweep', {}).get('vehicles')
    if not vehicles or len(vehicles) != 1:
        raise ValueError(f'the corrugation gain needs a dataset of one vehicle type, got '
                         f'{vehicles}; use --no-corrugation-gain')
    return cached_corrugation_gain(data / GAIN_CACHE, vehicles[0], workers=workers or default_workers(),
                                   progress=progress)


def cmd_stage1(args: argparse.Namespace) -> int | str:
    from rail_detect.evaluation import evaluate_stage1
    from rail_detect.stage1_model import train_stage1

    if not (args.data / 'manifest.json').is_file():
        return f'railmon train: {args.data} is not a dataset (no manifest.json)'
    if any(p <= 0 for p in args.noise):
        return f'railmon train: --noise: levels must be > 0 %, got {args.noise}'
    try:
        td = load_or_build_features(args.data, args.features_cache, args.noise,
                                    args.test_speeds, args.workers, not args.no_progress)
        dip = None
        if not args.no_dip:
            dip, _ = dip_calibration(args.data, td, args.test_speeds, not args.no_progress)
        gain = None
        if not args.no_corrugation_gain:
            gain = corrugation_gain(args.data, args.workers, not args.no_progress)
        print('fitting classifier 1 and classifier 2 (cross-validated C, gamma) ...')
        models, _ = train_stage1(td, args.test_speeds, dip=dip, corrugation_gain=gain,
                                 random_state=args.seed)
        ev = evaluate_stage1(models, td, None, args.test_speeds, random_state=args.seed)
    except ValueError as exc:
        return f'railmon train: {exc}'
    models.metrics = {
        name: {'heldout_accuracy': e.heldout['SVM'],
               'heldout_accuracy_by_noise_percent': {str(k): v
                                                     for k, v in e.heldout_by_noise.items()},
               'heldout_balanced_accuracy': e.heldout_balanced['SVM'],
               'baselines_heldout_balanced_accuracy': {
                   k: v for k, v in e.heldout_balanced.items() if k != 'SVM'},
               'group_cv': models.extra['search'][name],
               'best_params': e.best_params, 'n_train': e.n_train, 'n_test': e.n_test,
               'test_speeds_kmh': list(args.test_speeds)}
        for name, e in (('classifier1', ev.classifier1), ('classifier2', ev.classifier2))}
    models.metrics['rules'] = {'wheel_flat_healthy_revolutions': models.wheel_flat.n_revolutions,
                               'dip_speeds_mps': list(dip.speeds_mps) if dip else []}
    out = models.save(args.out)
    for name, e in (('classifier 1', ev.classifier1), ('classifier 2', ev.classifier2)):
        accs = ', '.join(f'{k} {100 * v:.1f}%' for k, v in e.heldout_balanced.items())
        print(f'{name}: held-out balanced accuracy {accs} ({e.n_test} windows at '
              f'{args.test_speeds} km/h)')
    print(f'models written to {out}')
    return 0
