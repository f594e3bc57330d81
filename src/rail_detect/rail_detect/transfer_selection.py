"""Adapt or not, without target labels: deep embedded validation of stage-3 candidates.

Stage 3 adapts a model to a vehicle whose labels it never sees, and an adaptation can read the
target worse than the source model did (negative transfer). Deep embedded validation (DEV; You,
Wang, Cao and Long, ICML 2019) estimates each candidate's risk on the target from labelled source
validation samples. Each sample's loss ``L`` is weighted by the density ratio
``w(z) = p_t(z) / p_s(z)`` of the candidate's own features ``z``, read from a domain classifier, and
a control variate (``E_s[w] = 1``) takes out most of the weights' variance::

    R_DEV = mean(w L) + eta mean(w) - eta,    eta = -Cov(w L, w) / Var(w)

The domain classifier is an L2-regularised logistic regression on standardised features. Each
source sample's weight comes from a classifier fitted without it (k-fold cross-fitting), so that a
weight is not the classifier's memory of its own training sample. With the 0-1 loss, ``1 - R_DEV``
estimates the candidate's accuracy on the target.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np

__all__ = ["DevEstimate", "choose_by_dev", "deep_embedded_validation", "density_ratio", "dev_risk"]


@dataclass(frozen=True)
class DevEstimate:
    """One candidate's DEV reading.

    Attributes
    ----------
    risk : float
        ``R_DEV``, the control-variate estimate of the target risk (for the 0-1 loss, the error rate),
        clipped to the range of the losses: a weighted mean of them cannot leave it, but the control
        variate can when the weights degenerate (a domain classifier that separates the domains).
    raw_risk : float
        ``R_DEV`` before the clip; outside the losses' range it says the estimate is unreliable.
    weighted_risk : float
        ``mean(w L)``, the plain importance-weighted estimate.
    source_risk : float
        ``mean(L)``, the source validation risk (no weights).
    eta : float
        The control variate's coefficient.
    effective_sample_size : float
        ``(sum w)^2 / sum w^2`` of the source validation samples: how many of them the estimate
        rests on. Few (against the number of samples) means the target lies where the source
        validation samples are scarce, and the estimate is unsure.
    n_source, n_target : int
    """

    risk: float
    raw_risk: float
    weighted_risk: float
    source_risk: float
    eta: float
    effective_sample_size: float
    n_source: int
    n_target: int

    def to_dict(self) -> dict[str, Any]:
        return {k: getattr(self, k) for k in self.__dataclass_fields__}


def _features(z: Any, name: str) -> np.ndarray:
    a = np.asarray(z, dtype=np.float64)
    if a.ndim != 2 or a.shape[0] < 2 or a.shape[1] < 1:
        raise ValueError(f"{name} must be a 2-D array (samples, features) with at least 2 samples; got shape {a.shape}")
    if not np.isfinite(a).all():
        raise ValueError(f"{name} must be finite")
    return a


def density_ratio(source_features: Any, target_features: Any, *, n_folds: int = 5, C: float = 1.0,
                  seed: int = 0) -> np.ndarray:
    """``p_t(z) / p_s(z)`` at each source sample, from a cross-fitted logistic domain classifier.

    Parameters
    ----------
    source_features : array_like, shape (n_s, d)
    target_features : array_like, shape (n_t, d)
    n_folds : int, default 5
        Folds of the cross-fitting (stratified by domain): each source sample is read by the
        classifier fitted on the other folds.
    C : float, default 1.0
        Inverse L2 strength of the logistic regression (scikit-learn's ``C``), on features
        standardised over both domains.
    seed : int, default 0
        Shuffles the folds.

    Returns
    -------
    ndarray, shape (n_s,)
        ``(n_s / n_t) p / (1 - p)`` with ``p`` the classifier's probability that the sample is a
        target sample (clipped to [1e-6, 1 - 1e-6]).
    """
    from sklearn.linear_model import LogisticRegression
    from sklearn.model_selection import StratifiedKFold
    from sklearn.pipeline import make_pipeline
    from sklearn.preprocessing import StandardScaler

    zs, zt = _features(source_features, "source_features"), _features(target_features, "target_features")
    if zs.shape[1] != zt.shape[1]:
        raise ValueError(f"source_features and target_features must have the same features; got "
                         f"{zs.shape[1]} and {zt.shape[1]}")
    if not (isinstance(n_folds, (int, np.integer)) and 2 <= n_folds <= min(len(zs), len(zt))):
        raise ValueError(f"n_folds must be an int in 2..{min(len(zs), len(zt))} (the smaller domain's samples); "
                         f"got {n_folds!r}")
    if not (np.isfinite(C) and C > 0):
        raise ValueError(f"C must be a finite number > 0; got {C!r}")
    z = np.concatenate([zs, zt])
    d = np.r_[np.zeros(len(zs), dtype=int), np.ones(len(zt), dtype=int)]
    p = np.empty(len(zs))
    for fit, read in StratifiedKFold(int(n_folds), shuffle=True, random_state=int(seed)).split(z, d):
        clf = make_pipeline(StandardScaler(), LogisticRegression(C=float(C), max_iter=2000))
        clf.fit(z[fit], d[fit])
        src = read[read < len(zs)]
        p[src] = clf.predict_proba(z[src])[:, 1]
    p = np.clip(p, 1e-6, 1 - 1e-6)
    return (len(zs) / len(zt)) * p / (1 - p)


def dev_risk(losses: Any, weights: Any, n_target: int = 0) -> DevEstimate:
    """``R_DEV`` of per-sample source validation ``losses`` (n_s,) under density-ratio ``weights`` (n_s,)."""
    L = np.asarray(losses, dtype=np.float64).reshape(-1)
    w = np.asarray(weights, dtype=np.float64).reshape(-1)
    if L.shape != w.shape or L.size < 2:
        raise ValueError(f"losses and weights must be 1-D of one length >= 2; got {L.shape} and {w.shape}")
    if not (np.isfinite(L).all() and np.isfinite(w).all() and (w >= 0).all()):
        raise ValueError("losses must be finite and weights finite and >= 0")
    wl = w * L
    var = np.var(w, ddof=1)
    eta = 0.0 if var <= 0 else -float(np.cov(wl, w, ddof=1)[0, 1] / var)
    ess = float(w.sum() ** 2 / (w @ w)) if w.any() else 0.0
    raw = float(wl.mean() + eta * w.mean() - eta)
    return DevEstimate(risk=float(np.clip(raw, L.min(), L.max())), raw_risk=raw, weighted_risk=float(wl.mean()),
                       source_risk=float(L.mean()), eta=eta, effective_sample_size=ess,
                       n_source=int(L.size), n_target=int(n_target))


def deep_embedded_validation(source_features: Any, source_losses: Any, target_features: Any,
                             **density_kwargs: Any) -> DevEstimate:
    """DEV reading of one candidate: its features on labelled source validation samples (n_s, d),
    its losses there (n_s,), and its features on unlabelled target samples (n_t, d).
    ``density_kwargs`` go to :func:`density_ratio`."""
    zs = _features(source_features, "source_features")
    w = density_ratio(zs, target_features, **density_kwargs)
    return dev_risk(source_losses, w, n_target=len(np.asarray(target_features)))


def choose_by_dev(candidates: Mapping[str, tuple[Any, Any, Any]], **density_kwargs: Any
                  ) -> tuple[str, dict[str, DevEstimate]]:
    """The candidate of lowest ``R_DEV`` and every candidate's reading.

    ``candidates``: name -> (source validation features, source validation losses, target features),
    each in that candidate's own feature space. A tie goes to the first candidate.
    """
    if not candidates:
        raise ValueError("candidates must name at least one model")
    est = {k: deep_embedded_validation(*v, **density_kwargs) for k, v in candidates.items()}
    return min(est, key=lambda k: est[k].risk), est
