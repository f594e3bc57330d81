"""The stage-1 model bundle: classifier 1, classifier 2, the wheel-flat thresholds and the
dipped-joint calibration, with metadata, stored through :mod:`rail_detect.model_store`.

A bundle is a directory::

    classifier1.joblib (+ .meta.json)   FEA1 -> corrugation level 0..3
    classifier2.joblib (+ .meta.json)   FEA2 -> normal / fastener / CA

Each classifier is an sklearn Pipeline (:func:`make_classifier`): a signed logarithm (the
bispectral and time-frequency features span many decades), then
:class:`~rail_detect.stage1.SVMDefectClassifier` (standardisation + RBF SVC, Platt
probabilities) with C and gamma chosen by :func:`group_cv_search`, cross-validation over
(speed, irregularity seed) groups of the training runs.
    rules.json                          wheel-flat thresholds, dip calibration, corrugation
                                        gain, ModelMetadata

Classifier 1 sees FEA1 with the corrugation depth estimate appended
(:mod:`rail_detect.corrugation_gain`, the vehicle's gain simulated by rail_sim);
:meth:`Stage1Models.fea1_input` builds that input from FEA1 rows and their wheelset positions.

Every file carries :class:`~rail_detect.model_store.ModelMetadata` (feature names, the training
data manifest hash, training date, metrics, and in ``extra`` the feature configuration the
features were computed with). :meth:`Stage1Models.load` refuses a bundle whose files are missing,
of another kind, with other feature names, from different training data, or computed with
another feature configuration than the caller expects (:class:`ModelFileError`).
"""
from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from rail_detect.model_store import (FORMAT_MARKER, FORMAT_VERSION, ModelFileError, ModelMetadata,
                                     load_sklearn_model, save_sklearn_model)
from rail_detect.corrugation_gain import DEPTH_ESTIMATE_NAME, CorrugationGain, append_depth_estimate
from rail_detect.rules import DipCalibration, WheelFlatThresholds
from rail_detect.stage1 import CORRUGATION_LEVELS, SUPPORT_CLASSES, SVMDefectClassifier

__all__ = ['KIND_CLASSIFIER1', 'KIND_CLASSIFIER2', 'KIND_RULES', 'FEATURE_CONFIG_KEYS',
           'Stage1Models', 'default_model_dir', 'feature_config_mismatch']

KIND_CLASSIFIER1 = 'stage1_svm/classifier1'
KIND_CLASSIFIER2 = 'stage1_svm/classifier2'
KIND_RULES = 'stage1_rules'
CLASSIFIER1_FILE = 'classifier1.joblib'
CLASSIFIER2_FILE = 'classifier2.joblib'
RULES_FILE = 'rules.json'
#: Feature-configuration fields that change the feature values (a model trained with other
#: values does not fit the stream).
FEATURE_CONFIG_KEYS = ('window_length_m', 'hop_m', 'corrugation_window_length_m',
                       'corrugation_hop_m', 'grid_origin_m', 'eemd_trials', 'eemd_noise_std',
                       'eemd_max_imfs', 'bispectrum_nfft', 'wavelength_range_m', 'seed',
                       'support', 'revolution_record_m')


def _fea_names() -> tuple[tuple[str, ...], tuple[str, ...]]:
    from rail_features.corrugation import FEA1_NAMES
    from rail_features.support_indices import FEA2_NAMES
    return tuple(FEA1_NAMES), tuple(FEA2_NAMES)


def _norm(v: Any) -> Any:
    return json.loads(json.dumps(v, default=str))


def feature_config_mismatch(trained: Mapping[str, Any], used: Mapping[str, Any]) -> list[str]:
    """Names of the :data:`FEATURE_CONFIG_KEYS` whose values differ (empty when compatible)."""
    return [k for k in FEATURE_CONFIG_KEYS if _norm(trained.get(k)) != _norm(used.get(k))]


def default_model_dir() -> Path:
    """The shipped default models: the package share directory, else the source tree."""
    try:
        from ament_index_python.packages import get_package_share_directory
        p = Path(get_package_share_directory('rail_detect')) / 'models'
        if (p / RULES_FILE).is_file():
            return p
    except (ImportError, LookupError, ValueError, OSError):
        pass
    return Path(__file__).resolve().parents[1] / 'models'


@dataclass
class Stage1Models:
    """Fitted stage-1 models and their provenance.

    Attributes
    ----------
    classifier1 : sklearn Pipeline ending in SVMDefectClassifier
        FEA1 -> corrugation level (int 0..3).
    classifier2 : sklearn Pipeline ending in SVMDefectClassifier
        FEA2 -> one of :data:`~rail_detect.stage1.SUPPORT_CLASSES`.
    wheel_flat : WheelFlatThresholds
    dip : DipCalibration or None
        None when no dip calibration was made (dipped joints are then not reported).
    manifest_sha256 : str
        Hash of the training data (all files share it).
    feature_config : dict
        The features' configuration (``training_data.feature_config_dict``).
    metrics : dict
        Held-out figures, per classifier (``{'classifier1': {...}, 'classifier2': {...}}``).
    trained_at : str
        ISO 8601 UTC; filled on save when empty.
    corrugation_gain : CorrugationGain or None
        When set, classifier 1 takes FEA1 + ``depth_estimate_mm`` (:meth:`fea1_input`).
    """

    classifier1: Any
    classifier2: Any
    wheel_flat: WheelFlatThresholds
    dip: DipCalibration | None
    manifest_sha256: str
    feature_config: dict[str, Any]
    metrics: dict[str, Any] = field(default_factory=dict)
    trained_at: str = ''
    extra: dict[str, Any] = field(default_factory=dict)
    path: Path | None = None
    corrugation_gain: CorrugationGain | None = None

    @property
    def classifier1_names(self) -> tuple[str, ...]:
        """Input columns of classifier 1."""
        n1 = _fea_names()[0]
        return n1 + (DEPTH_ESTIMATE_NAME,) if self.corrugation_gain is not None else n1

    def fea1_input(self, X: Any, wheelset: Any, gain: CorrugationGain | None = None) -> np.ndarray:
        """Classifier-1 input rows from FEA1 rows (shape (n, 12) or (12,)) and wheelsets.

        ``gain`` replaces the model's own gain for the depth estimate: the running vehicle's
        gain, so that a vehicle other than the training one reads depth in the same units.
        """
        X = np.atleast_2d(np.asarray(X, dtype=float))
        if self.corrugation_gain is None:
            return X
        return append_depth_estimate(X, _fea_names()[0], wheelset, gain or self.corrugation_gain)[0]

    @property
    def version(self) -> str:
        """Short identifier for reports: ``stage1-<manifest hash[:8]>-<date>``."""
        return f'stage1-{self.manifest_sha256[:8]}-{self.trained_at[:10]}'

    def _meta(self, kind: str, classes: Any, names: Sequence[str], metrics: Mapping) -> ModelMetadata:
        return ModelMetadata(
            model_kind=kind, class_definitions=classes, feature_names=list(names),
            input_shape=[len(names)], training_manifest_sha256=self.manifest_sha256,
            trained_at=self.trained_at, metrics=dict(metrics),
            extra={'feature_config': self.feature_config, **self.extra})

    def save(self, directory: str | Path) -> Path:
        """Write the bundle into ``directory`` (created); returns it."""
        from rail_detect.model_store import utc_now_iso
        d = Path(directory)
        d.mkdir(parents=True, exist_ok=True)
        if not self.trained_at:
            self.trained_at = utc_now_iso()
        n1, n2 = _fea_names()
        save_sklearn_model(d / CLASSIFIER1_FILE, self.classifier1, self._meta(
            KIND_CLASSIFIER1, {'labels': {str(k): v for k, v in CORRUGATION_LEVELS.items()}},
            self.classifier1_names, self.metrics.get('classifier1', {})))
        save_sklearn_model(d / CLASSIFIER2_FILE, self.classifier2, self._meta(
            KIND_CLASSIFIER2, {'labels': list(SUPPORT_CLASSES)}, n2,
            self.metrics.get('classifier2', {})))
        meta = self._meta(KIND_RULES, {'wheel_flat': 'levels by WFI / threshold: <2, <4, >=4',
                                       'dipped_joint': 'levels by angle: <0.01, <0.014, >=0.014'},
                          ['crest_factor', 'wfi_mps2', 'ptp_vertical_mps2'],
                          self.metrics.get('rules', {}))
        payload = {'format': FORMAT_MARKER, 'format_version': FORMAT_VERSION,
                   'metadata': json.loads(meta.to_json()),
                   'wheel_flat': self.wheel_flat.to_dict(),
                   'dip': None if self.dip is None else self.dip.to_dict(),
                   'corrugation_gain': (None if self.corrugation_gain is None
                                        else self.corrugation_gain.to_dict())}
        (d / RULES_FILE).write_text(json.dumps(payload, indent=1, sort_keys=True))
        self.path = d
        return d

    @staticmethod
    def load(directory: str | Path | None = None,
             expected_feature_config: Mapping[str, Any] | None = None) -> 'Stage1Models':
        """Load and check a bundle (default: :func:`default_model_dir`).

        Raises
        ------
        ModelFileError
            A file is missing or corrupt, of another kind or feature names, the files come from
            different training data, or the features were computed with another configuration
            than ``expected_feature_config`` (names the differing fields).
        """
        d = default_model_dir() if directory is None else Path(directory)
        if not d.is_dir():
            raise ModelFileError(f'stage-1 model directory {d} does not exist')
        n1, n2 = _fea_names()
        rp = d / RULES_FILE
        if not rp.is_file():
            raise ModelFileError(f'rules file {rp} does not exist')
        try:
            rules = json.loads(rp.read_text())
        except json.JSONDecodeError as exc:
            raise ModelFileError(f'{rp} is not valid JSON: {exc}') from None
        if rules.get('format') != FORMAT_MARKER or rules.get('format_version') != FORMAT_VERSION:
            raise ModelFileError(f'{rp}: not a railmon model file of format version '
                                 f'{FORMAT_VERSION}')
        try:
            gain = (None if rules.get('corrugation_gain') is None
                    else CorrugationGain.from_dict(rules['corrugation_gain']))
        except (KeyError, TypeError, ValueError) as exc:
            raise ModelFileError(f'{rp}: corrugation_gain is malformed ({exc})') from None
        if gain is not None:
            n1 = n1 + (DEPTH_ESTIMATE_NAME,)
        c1, m1 = load_sklearn_model(d / CLASSIFIER1_FILE, expected_kind=KIND_CLASSIFIER1,
                                    expected_feature_names=n1)
        c2, m2 = load_sklearn_model(d / CLASSIFIER2_FILE, expected_kind=KIND_CLASSIFIER2,
                                    expected_feature_names=n2)
        mr = ModelMetadata.from_json(rules['metadata'])
        if mr.model_kind != KIND_RULES:
            raise ModelFileError(f'{rp}: model_kind is {mr.model_kind!r}, expected {KIND_RULES!r}')
        hashes = {m.training_manifest_sha256 for m in (m1, m2, mr)}
        if len(hashes) != 1:
            raise ModelFileError(f'{d}: the model files come from different training data '
                                 f'(manifest hashes {sorted(h[:12] for h in hashes)})')
        for name, m, est in ((CLASSIFIER1_FILE, m1, c1), (CLASSIFIER2_FILE, m2, c2)):
            if getattr(est, 'n_features_in_', None) != len(m.feature_names):
                raise ModelFileError(f'{d / name}: the estimator takes '
                                     f'{getattr(est, "n_features_in_", None)} features, the '
                                     f'metadata names {len(m.feature_names)}')
        fc = m1.extra.get('feature_config', {})
        if expected_feature_config is not None:
            bad = feature_config_mismatch(fc, expected_feature_config)
            if bad:
                raise ModelFileError(
                    f'{d}: the models were trained on features computed with another '
                    f'configuration; differing fields: ' + ', '.join(
                        f'{k} (model {fc.get(k)!r}, stream {dict(expected_feature_config).get(k)!r})'
                        for k in bad))
        extra = {k: v for k, v in m1.extra.items() if k != 'feature_config'}
        return Stage1Models(
            c1, c2, WheelFlatThresholds.from_dict(rules['wheel_flat']),
            None if rules.get('dip') is None else DipCalibration.from_dict(rules['dip']),
            m1.training_manifest_sha256, fc,
            {'classifier1': m1.metrics, 'classifier2': m2.metrics, 'rules': mr.metrics},
            m1.trained_at, extra, d, gain)


def signed_log(X: np.ndarray) -> np.ndarray:
    """``sign(x) log(1 + |x|)``: the FEA1 bispectral values span 10 decades (H5 ~ 1e9)."""
    X = np.asarray(X, dtype=float)
    return np.sign(X) * np.log1p(np.abs(X))


def make_classifier(C: float | None = None, gamma: Any = None, random_state: int = 0,
                    n_jobs: int | None = None) -> Any:
    """Signed-log scaling, then :class:`SVMDefectClassifier` (fixed C and gamma when given)."""
    from sklearn.pipeline import Pipeline
    from sklearn.preprocessing import FunctionTransformer
    kw = {} if C is None else {'C_grid': (C,), 'gamma_grid': (gamma,)}
    return Pipeline([('signed_log', FunctionTransformer(signed_log)),
                     ('svm', SVMDefectClassifier(random_state=random_state, n_jobs=n_jobs,
                                                 **kw))])


def group_cv_search(X: np.ndarray, y: np.ndarray, groups: np.ndarray,
                    C_grid: Sequence[float] = (1.0, 10.0, 100.0, 1000.0),
                    gamma_grid: Sequence[Any] = ('scale', 0.01, 0.03, 0.1),
                    n_splits: int = 4, random_state: int = 0) -> tuple[dict[str, Any], float]:
    """C and gamma by cross-validation over (speed, seed) groups (balanced accuracy).

    Windows of one run are strongly correlated; folds by window reward memorising a track's
    irregularity. Folds by group ask what the deployed model faces: an unseen run.

    Returns
    -------
    (best parameters ``{'C': .., 'gamma': ..}``, mean balanced accuracy of the best)
    """
    from sklearn.metrics import balanced_accuracy_score
    from sklearn.model_selection import GroupKFold
    from sklearn.pipeline import Pipeline
    from sklearn.preprocessing import FunctionTransformer, StandardScaler
    from sklearn.svm import SVC

    k = min(n_splits, len(set(groups.tolist())))
    if k < 2:
        raise ValueError(f'groups: need >= 2 training groups for the search, got {k}')
    folds = list(GroupKFold(k).split(X, y, groups))
    best, best_score = None, -1.0
    for C in C_grid:
        for gamma in gamma_grid:
            scores = []
            for tr, te in folds:
                m = Pipeline([('slog', FunctionTransformer(signed_log)),
                              ('scale', StandardScaler()),
                              ('svc', SVC(C=C, gamma=gamma, class_weight='balanced',
                                          random_state=random_state))]).fit(X[tr], y[tr])
                scores.append(balanced_accuracy_score(y[te], m.predict(X[te])))
            score = float(np.mean(scores))
            if score > best_score + 1e-12:
                best, best_score = {'C': C, 'gamma': gamma}, score
    assert best is not None
    return best, best_score


def train_stage1(data: Any, test_speeds_kmh: Sequence[float], *, dip: DipCalibration | None = None,
                 corrugation_gain: CorrugationGain | None = None, random_state: int = 0,
                 n_jobs: int | None = None) -> tuple[Stage1Models, dict]:
    """Fit both classifiers on the training groups of ``data`` and the rules on healthy twins.

    C and gamma are chosen by :func:`group_cv_search` on the training groups only; the final
    estimator is :func:`make_classifier` with them (an sklearn Pipeline: signed log, then
    :class:`SVMDefectClassifier`, whose own search then has a single candidate).

    Parameters
    ----------
    data : rail_detect.training_data.TrainingData
    test_speeds_kmh : sequence of float
        Held-out speeds (all their irregularity seeds); nothing of them is used in fitting.
    dip : DipCalibration, optional
        Stored as is (see ``training_data.simulate_dip_calibration`` and
        ``rules.fit_dip_calibration``).
    corrugation_gain : CorrugationGain, optional
        The vehicle's corrugation gain (``corrugation_gain.simulate_corrugation_gain``); when
        given, classifier 1 is trained on FEA1 + the depth estimate and the gain is stored;
        None trains classifier 1 on FEA1 alone.

    Returns
    -------
    (models, split) with ``split = {'fea1': test mask, 'fea2': test mask}`` over the tables.
    """
    from rail_detect.rules import fit_wheel_flat_thresholds
    from rail_detect.training_data import group_split

    models, split, search = {}, {}, {}
    for key, table in (('classifier1', with_depth_estimate(data.fea1, corrugation_gain)),
                       ('classifier2', data.fea2)):
        test = group_split(table.speed_kmh, test_speeds_kmh)
        train = table.trainable & ~test
        y = table.label[train]
        y = y.astype(int) if key == 'classifier1' else y.astype(str)
        params, score = group_cv_search(table.X[train], y, table.groups[train],
                                        random_state=random_state)
        clf = make_classifier(params['C'], params['gamma'], random_state, n_jobs)
        clf.fit(table.X[train], y, svm__feature_names=table.names)
        models[key] = clf
        split[table.feature_set] = test
        search[key] = {'best_params': params, 'group_cv_balanced_accuracy': score}
    h = data.healthy
    test_v = {round(float(v) / 3.6, 6) for v in test_speeds_kmh}
    keep = np.array([round(float(v), 6) not in test_v for v in h.rev_speed_mps], dtype=bool) \
        if h.rev_speed_mps.size else np.zeros(0, bool)
    thresholds = fit_wheel_flat_thresholds(h.rev_speed_mps[keep], h.rev_crest_factor[keep],
                                           h.rev_wfi_mps2[keep])
    bundle = Stage1Models(models['classifier1'], models['classifier2'], thresholds, dip,
                          data.manifest_sha256, data.feature_config,
                          extra={'test_speeds_kmh': [float(v) for v in test_speeds_kmh],
                                 'dataset': data.dataset,
                                 'noise_levels_percent': list(data.noise_levels),
                                 'search': search},
                          corrugation_gain=corrugation_gain)
    return bundle, split


def with_depth_estimate(fea1: Any, gain: CorrugationGain | None) -> Any:
    """A copy of a fea1 :class:`~rail_detect.training_data.WindowTable` whose X carries the
    depth estimate as its last column (the table itself when ``gain`` is None)."""
    if gain is None or len(fea1) == 0:
        return fea1
    from dataclasses import replace
    X, names = append_depth_estimate(fea1.X, fea1.names, fea1.wheelset, gain)
    return replace(fea1, X=X, names=names)
