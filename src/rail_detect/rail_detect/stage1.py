"""Stage 1 of the detector (seed 000 §5.1): nonlinear SVM classifiers of defect type and level.

- Classifier 1: FEA1 = [V, lambda, H1..H9, A(f_m)] (+ the depth estimate of
  :mod:`rail_detect.corrugation_gain`) -> corrugation level (0 none; 1: depth 0.04-0.05 mm;
  2: 0.06-0.08 mm; 3: 0.09-0.1 mm).
- Classifier 2: FEA2 = [V, EIV, T1V..T12V, EIL, T1L..T12L] -> normal, fastener looseness,
  CA mortar disengagement.

:class:`SVMDefectClassifier` is a scikit-learn estimator (fit / predict / predict_proba /
get_params / set_params, input validation): standardisation, then an RBF-kernel SVC whose C and
gamma are chosen by stratified cross-validation on the training data only. The paper's baselines
are :class:`sklearn.naive_bayes.GaussianNB` and :class:`RBFNetworkClassifier` (Gaussian radial
basis functions centred by k-means, a linear softmax output layer).
"""
from __future__ import annotations

from typing import Any, Sequence

import numpy as np
from sklearn.base import BaseEstimator, ClassifierMixin, clone
from sklearn.calibration import CalibratedClassifierCV
from sklearn.cluster import KMeans
from sklearn.linear_model import LogisticRegression
from sklearn.model_selection import GridSearchCV, StratifiedKFold
from sklearn.naive_bayes import GaussianNB
from sklearn.pipeline import Pipeline, make_pipeline
from sklearn.preprocessing import StandardScaler
from sklearn.svm import SVC
from sklearn.utils.multiclass import unique_labels
from sklearn.utils.validation import check_is_fitted, check_random_state, check_X_y, validate_data

CORRUGATION_LEVELS = {0: 'none', 1: 'level 1 (0.04-0.05 mm)', 2: 'level 2 (0.06-0.08 mm)',
                      3: 'level 3 (0.09-0.1 mm)'}
SUPPORT_CLASSES = ('normal', 'fastener_looseness', 'ca_mortar_disengagement')


def corrugation_level(depth_mm: float | None) -> int:
    """Corrugation level of seed 000 §5.1 for a depth in mm (0 for no corrugation).

    Depths between the paper's bands (e.g. 0.055 mm) go to the nearer band edge's level.

    Raises
    ------
    ValueError
        For a negative or non-finite depth, or a depth above 0.1 mm + 5 % (outside the
        classifier's training range).
    """
    if depth_mm is None or depth_mm == 0:
        return 0
    if not np.isfinite(depth_mm) or depth_mm < 0 or depth_mm > 0.105:
        raise ValueError(f'depth_mm: {depth_mm} is outside [0, 0.1] mm, the range of the '
                         'corrugation levels')
    if depth_mm < 0.055:
        return 1
    if depth_mm < 0.085:
        return 2
    return 3


class SVMDefectClassifier(ClassifierMixin, BaseEstimator):
    """RBF-kernel SVM with feature scaling and cross-validated hyper-parameters.

    Parameters
    ----------
    C_grid, gamma_grid : sequence of float
        Candidate values searched by cross-validation (``gamma`` also accepts ``'scale'``).
    cv : int
        Stratified folds of the search (reduced to the smallest class count when needed).
    class_weight : {'balanced', None}
    random_state : int
        Seeds the fold shuffling and the probability calibration of SVC.
    n_jobs : int or None
        Parallel jobs of the search.

    Attributes
    ----------
    classes_ : ndarray
    best_params_ : dict
        The C and gamma the search chose.
    cv_accuracy_ : float
        Mean cross-validated accuracy of the chosen parameters (training split only).
    pipeline_ : sklearn Pipeline
        The fitted scaler + SVC.
    feature_names_in_ : ndarray of str
        Set when ``fit`` is given feature names.
    """

    def __init__(self, C_grid: Sequence[float] = (1.0, 10.0, 100.0, 1000.0),
                 gamma_grid: Sequence[Any] = ('scale', 0.01, 0.1, 1.0), cv: int = 5,
                 class_weight: str | None = 'balanced', random_state: int = 0,
                 n_jobs: int | None = None) -> None:
        self.C_grid = C_grid
        self.gamma_grid = gamma_grid
        self.cv = cv
        self.class_weight = class_weight
        self.random_state = random_state
        self.n_jobs = n_jobs

    def fit(self, X: Any, y: Any, feature_names: Sequence[str] | None = None
            ) -> 'SVMDefectClassifier':
        """Fit on ``X`` (n_samples, n_features) and labels ``y`` (n_samples,)."""
        X, y = check_X_y(X, y, ensure_min_samples=2)
        self.classes_ = unique_labels(y)
        if len(self.classes_) < 2:
            raise ValueError(f'y: needs at least 2 classes, got {self.classes_.tolist()}')
        self.n_features_in_ = X.shape[1]
        if feature_names is not None:
            if len(feature_names) != X.shape[1]:
                raise ValueError(f'feature_names: expected {X.shape[1]} names, '
                                 f'got {len(feature_names)}')
            self.feature_names_in_ = np.asarray(feature_names, dtype=object)
        min_count = int(np.min(np.unique(y, return_counts=True)[1]))
        folds = max(2, min(self.cv, min_count))
        base = Pipeline([('scale', StandardScaler()),
                         ('svc', SVC(kernel='rbf', class_weight=self.class_weight,
                                     random_state=self.random_state))])
        search = GridSearchCV(
            base, {'svc__C': list(self.C_grid), 'svc__gamma': list(self.gamma_grid)},
            cv=StratifiedKFold(folds, shuffle=True, random_state=self.random_state),
            n_jobs=self.n_jobs, refit=True)
        search.fit(X, y)
        self.pipeline_ = search.best_estimator_
        self.best_params_ = {'C': search.best_params_['svc__C'],
                             'gamma': search.best_params_['svc__gamma']}
        self.cv_accuracy_ = float(search.best_score_)
        # Platt-scaled probabilities from the chosen SVM (what SVC(probability=True) did).
        self.calibrated_ = CalibratedClassifierCV(
            clone(self.pipeline_), method='sigmoid', ensemble=False,
            cv=StratifiedKFold(folds, shuffle=True, random_state=self.random_state)).fit(X, y)
        return self

    def _check(self, X: Any) -> np.ndarray:
        check_is_fitted(self, 'pipeline_')
        X = np.asarray(X, dtype=float)
        if X.ndim != 2 or X.shape[1] != self.n_features_in_:
            raise ValueError(f'X: expected shape (n_samples, {self.n_features_in_}), '
                             f'got {X.shape}')
        if not np.all(np.isfinite(X)):
            raise ValueError('X: contains NaN or inf')
        return X

    def predict(self, X: Any) -> np.ndarray:
        """Class labels, shape (n_samples,)."""
        return self.pipeline_.predict(self._check(X))

    def predict_proba(self, X: Any) -> np.ndarray:
        """Class probabilities (Platt scaling), shape (n_samples, n_classes), classes_ order.

        As with libsvm's probability estimates, the arg-max of the probabilities can differ
        from :meth:`predict` (the SVM decision) for samples near the decision boundary.
        """
        return self.calibrated_.predict_proba(self._check(X))

    def decision_function(self, X: Any) -> np.ndarray:
        """SVM decision values."""
        return self.pipeline_.decision_function(self._check(X))


class RBFNetworkClassifier(ClassifierMixin, BaseEstimator):
    """Radial basis function network: k-means centres, Gaussian units, softmax output layer.

    Parameters
    ----------
    n_centers : int
        Hidden units (capped at the number of training samples).
    width_scale : float
        Each unit's width is ``width_scale`` times the mean distance between centres.
    C : float
        Inverse L2 regularisation of the output layer.
    random_state : int
    """

    def __init__(self, n_centers: int = 20, width_scale: float = 1.0, C: float = 10.0,
                 random_state: int = 0) -> None:
        self.n_centers = n_centers
        self.width_scale = width_scale
        self.C = C
        self.random_state = random_state

    def _hidden(self, X: np.ndarray) -> np.ndarray:
        Z = self.scaler_.transform(X)
        d2 = ((Z[:, None, :] - self.centers_[None, :, :]) ** 2).sum(-1)
        return np.exp(-d2 / (2.0 * self.width_ ** 2))

    def fit(self, X: Any, y: Any) -> 'RBFNetworkClassifier':
        """Fit centres, widths and the output layer."""
        X, y = check_X_y(X, y, ensure_min_samples=2)
        self.classes_ = unique_labels(y)
        self.n_features_in_ = X.shape[1]
        self.scaler_ = StandardScaler().fit(X)
        Z = self.scaler_.transform(X)
        k = min(self.n_centers, len(Z))
        km = KMeans(n_clusters=k, n_init=4, random_state=check_random_state(
            self.random_state).randint(2**31 - 1)).fit(Z)
        self.centers_ = km.cluster_centers_
        if k > 1:
            dist = np.sqrt(((self.centers_[:, None] - self.centers_[None]) ** 2).sum(-1))
            mean = dist[np.triu_indices(k, 1)].mean()
        else:
            mean = 1.0
        self.width_ = self.width_scale * max(mean, 1e-9)
        self.output_ = LogisticRegression(C=self.C, max_iter=2000).fit(self._hidden(X), y)
        return self

    def predict_proba(self, X: Any) -> np.ndarray:
        """Class probabilities, shape (n_samples, n_classes)."""
        check_is_fitted(self, 'output_')
        X = validate_data(self, X, reset=False)
        return self.output_.predict_proba(self._hidden(X))

    def predict(self, X: Any) -> np.ndarray:
        """Class labels."""
        return self.classes_[np.argmax(self.predict_proba(X), axis=1)]


def baselines(random_state: int = 0) -> dict[str, BaseEstimator]:
    """The comparison classifiers of seed 000 Table 8 (plus the SVM), unfitted."""
    return {'NBM': make_pipeline(StandardScaler(), GaussianNB()),
            'RBF': RBFNetworkClassifier(random_state=random_state),
            'SVM': SVMDefectClassifier(random_state=random_state)}


def balanced_split(y: Any, test_fraction: float = 0.2, seed: int = 0,
                   balance: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """Indices of a stratified train/test split with every class equally represented.

    With ``balance`` every class is first undersampled (seeded) to the smallest class count, as
    seed 000 §5.1 ("ensuring each class is balanced"); then each class is split
    ``1 - test_fraction`` / ``test_fraction``.

    Raises
    ------
    ValueError
        If ``test_fraction`` is not in (0, 1) or a class has fewer than 2 samples.
    """
    if not 0 < test_fraction < 1:
        raise ValueError(f'test_fraction: must be in (0, 1), got {test_fraction}')
    y = np.asarray(y)
    rng = np.random.default_rng(seed)
    classes, counts = np.unique(y, return_counts=True)
    if counts.min() < 2:
        raise ValueError(f'y: every class needs >= 2 samples, class '
                         f'{classes[counts.argmin()]!r} has {counts.min()}')
    n_keep = counts.min() if balance else None
    train, test = [], []
    for c in classes:
        idx = rng.permutation(np.flatnonzero(y == c))
        if n_keep is not None:
            idx = idx[:n_keep]
        n_test = max(1, int(round(test_fraction * len(idx))))
        test.append(idx[:n_test])
        train.append(idx[n_test:])
    return np.sort(np.concatenate(train)), np.sort(np.concatenate(test))


def fit_compare(X_train: np.ndarray, y_train: np.ndarray, X_test: np.ndarray,
                y_test: np.ndarray, random_state: int = 0) -> dict[str, tuple[BaseEstimator,
                                                                               float]]:
    """Fit the SVM and its baselines; return ``{name: (fitted model, test accuracy)}``."""
    out = {}
    for name, est in baselines(random_state).items():
        model = clone(est).fit(X_train, y_train)
        out[name] = (model, float(np.mean(model.predict(X_test) == y_test)))
    return out
