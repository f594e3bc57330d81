"""Corrugation gain: the vehicle's axle-box acceleration per metre of corrugation depth.

A sinusoidal rail profile of depth ``d`` (peak to trough, as ``depth_mm`` of the simulator's
corrugation and of seed 000) passed at speed ``V`` excites the wheelset at ``f = V / lambda``;
for the small depths of interest the wheel-rail system is linear (the fitted exponent of depth is
0.99 to 1.00 on the simulated sweeps), so the measured amplitude at ``f``
(``amplitude_mps2`` of FEA1, :func:`rail_features.corrugation.amplitude_at`) is

    A = d * G_w(V, f),

with ``G_w`` the receptance-like gain of wheelset position ``w`` (the leading and trailing
wheelsets of a bogie differ by about 30 %). :class:`CorrugationGain` fits ``log G_w`` as a
cubic in ``log f`` plus a linear term in ``log V`` on the labelled corrugation windows of the
training split (least squares, inputs standardised, clamped to the training range when applied),
and inverts it: ``depth_estimate = A / G_w(V, f)``. Classifier 1 receives that estimate as one
more feature (:func:`append_depth_estimate`); the SVM then separates levels on a quantity that
does not drift with speed, which H1..H9 do (their logarithms move by 2.5 between 250 and
350 km/h at one depth).

The gain is stored in the stage-1 bundle's ``rules.json`` (JSON, like the dip calibration).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

__all__ = ['DEPTH_ESTIMATE_NAME', 'CorrugationGain', 'fit_corrugation_gain',
           'append_depth_estimate']

#: Name of the feature :func:`append_depth_estimate` adds to FEA1.
DEPTH_ESTIMATE_NAME = 'depth_estimate_mm'
_FREQUENCY_DEGREE = 3


def _column(names: Sequence[str], name: str) -> int:
    try:
        return list(names).index(name)
    except ValueError:
        raise ValueError(f'features: need a {name!r} column, got {list(names)}') from None


@dataclass(frozen=True)
class CorrugationGain:
    """Fitted ``log G_w(V, f)`` per wheelset position (see the module docstring).

    Attributes
    ----------
    wheelsets : tuple of int
        Wheelset positions with a fit.
    coefficients : tuple of tuple of float
        Per wheelset, the coefficients of ``[1, zv, zf, zf^2, zf^3]``; ``zv``, ``zf`` are the
        standardised ``log V`` and ``log f``.
    log_speed_mean, log_speed_scale, log_frequency_mean, log_frequency_scale : float
        Standardisation (``log`` of m/s and Hz).
    log_speed_range, log_frequency_range : (float, float)
        Training range; inputs are clamped to it.
    residual_std : float
        RMS of the training residuals of ``log G`` (``0.01`` = 1 % depth error).
    """

    wheelsets: tuple[int, ...]
    coefficients: tuple[tuple[float, ...], ...]
    log_speed_mean: float
    log_speed_scale: float
    log_frequency_mean: float
    log_frequency_scale: float
    log_speed_range: tuple[float, float]
    log_frequency_range: tuple[float, float]
    residual_std: float

    def _basis(self, speed_mps: np.ndarray, frequency_hz: np.ndarray) -> np.ndarray:
        lv = np.clip(np.log(speed_mps), *self.log_speed_range)
        lf = np.clip(np.log(frequency_hz), *self.log_frequency_range)
        zv = (lv - self.log_speed_mean) / self.log_speed_scale
        zf = (lf - self.log_frequency_mean) / self.log_frequency_scale
        return np.column_stack([np.ones_like(zv), zv] + [zf ** k for k in
                                                         range(1, _FREQUENCY_DEGREE + 1)])

    def gain(self, speed_mps: Any, wavelength_m: Any, wheelset: Any) -> np.ndarray:
        """``G_w(V, V / lambda)`` in (m/s^2) per metre of depth, shape of the broadcast inputs.

        Raises
        ------
        ValueError
            For a non-positive speed or wavelength, or a wheelset position without a fit.
        """
        v, lam, w = np.broadcast_arrays(np.asarray(speed_mps, float),
                                        np.asarray(wavelength_m, float),
                                        np.asarray(wheelset))
        shape = v.shape
        v, lam, w = v.ravel(), lam.ravel(), w.ravel().astype(int)
        if np.any(~(v > 0)) or np.any(~(lam > 0)):
            raise ValueError('speed_mps and wavelength_m: must be > 0')
        unknown = sorted(set(w.tolist()) - set(self.wheelsets))
        if unknown:
            raise ValueError(f'wheelset: positions {unknown} have no corrugation gain; '
                             f'the gain was fitted for {list(self.wheelsets)}')
        basis = self._basis(v, v / lam)
        coef = np.asarray(self.coefficients)[[self.wheelsets.index(k) for k in w]]
        return np.exp(np.einsum('ij,ij->i', basis, coef)).reshape(shape)

    def depth_mm(self, amplitude_mps2: Any, speed_mps: Any, wavelength_m: Any,
                 wheelset: Any) -> np.ndarray:
        """Depth estimate ``A / G`` in mm (array of the broadcast shape)."""
        return 1e3 * np.asarray(amplitude_mps2, float) / self.gain(speed_mps, wavelength_m,
                                                                   wheelset)

    def to_dict(self) -> dict[str, Any]:
        return {'wheelsets': list(self.wheelsets),
                'coefficients': [list(c) for c in self.coefficients],
                'log_speed_mean': self.log_speed_mean, 'log_speed_scale': self.log_speed_scale,
                'log_frequency_mean': self.log_frequency_mean,
                'log_frequency_scale': self.log_frequency_scale,
                'log_speed_range': list(self.log_speed_range),
                'log_frequency_range': list(self.log_frequency_range),
                'residual_std': self.residual_std}

    @staticmethod
    def from_dict(d: dict[str, Any]) -> 'CorrugationGain':
        return CorrugationGain(
            tuple(int(k) for k in d['wheelsets']),
            tuple(tuple(float(x) for x in c) for c in d['coefficients']),
            float(d['log_speed_mean']), float(d['log_speed_scale']),
            float(d['log_frequency_mean']), float(d['log_frequency_scale']),
            tuple(float(x) for x in d['log_speed_range']),  # type: ignore[arg-type]
            tuple(float(x) for x in d['log_frequency_range']),  # type: ignore[arg-type]
            float(d['residual_std']))


def fit_corrugation_gain(amplitude_mps2: Any, depth_mm: Any, speed_mps: Any, wavelength_m: Any,
                         wheelset: Any, min_windows: int = 2) -> CorrugationGain:
    """Least-squares fit of ``log(A / d)`` per wheelset position (module docstring).

    Parameters
    ----------
    amplitude_mps2, depth_mm, speed_mps, wavelength_m, wheelset : array_like, shape (n,)
        Corrugated training windows: measured amplitude at the main frequency (m/s^2), the
        true depth (mm), speed (m/s), the estimated wavelength (m) and the wheelset position.
    min_windows : int
        Fewest windows per wheelset position.

    Raises
    ------
    ValueError
        Unequal lengths, non-positive values, or a wheelset with fewer than ``min_windows``.
    """
    arrays = [np.asarray(a, float).ravel() for a in
              (amplitude_mps2, depth_mm, speed_mps, wavelength_m)]
    w = np.asarray(wheelset).ravel().astype(int)
    if len({a.size for a in arrays} | {w.size}) != 1:
        raise ValueError('amplitude_mps2, depth_mm, speed_mps, wavelength_m, wheelset: '
                         'need equal lengths')
    a, d, v, lam = arrays
    for name, x in zip(('amplitude_mps2', 'depth_mm', 'speed_mps', 'wavelength_m'), arrays):
        if x.size == 0 or np.any(~(x > 0)) or not np.all(np.isfinite(x)):
            raise ValueError(f'{name}: need finite values > 0 (got {x.size} values)')
    lv, lf = np.log(v), np.log(v / lam)
    scale = lambda x: float(x.std()) if x.std() > 1e-12 else 1.0  # noqa: E731
    proto = CorrugationGain((), (), float(lv.mean()), scale(lv), float(lf.mean()), scale(lf),
                            (float(lv.min()), float(lv.max())), (float(lf.min()), float(lf.max())),
                            0.0)
    y = np.log(a) - np.log(1e-3 * d)
    basis = proto._basis(v, v / lam)
    wheelsets, coefs, resid = [], [], []
    for k in sorted(set(w.tolist())):
        sel = w == k
        if sel.sum() < min_windows:
            raise ValueError(f'wheelset {k}: {int(sel.sum())} corrugated windows, '
                             f'need >= {min_windows}')
        c, *_ = np.linalg.lstsq(basis[sel], y[sel], rcond=1e-10)
        wheelsets.append(k)
        coefs.append(tuple(float(x) for x in c))
        resid.append(y[sel] - basis[sel] @ c)
    r = np.concatenate(resid)
    return CorrugationGain(tuple(wheelsets), tuple(coefs), proto.log_speed_mean,
                           proto.log_speed_scale, proto.log_frequency_mean,
                           proto.log_frequency_scale, proto.log_speed_range,
                           proto.log_frequency_range, float(np.sqrt(np.mean(r * r))))


def append_depth_estimate(X: Any, names: Sequence[str], wheelset: Any,
                          gain: CorrugationGain) -> tuple[np.ndarray, tuple[str, ...]]:
    """FEA1 rows with :data:`DEPTH_ESTIMATE_NAME` appended.

    Parameters
    ----------
    X : array_like, shape (n, k) or (k,)
        FEA1 values with the columns ``speed_mps``, ``wavelength_m`` and ``amplitude_mps2``.
    names : sequence of str, length k
    wheelset : array_like of int, shape (n,) or scalar
    gain : CorrugationGain

    Returns
    -------
    (ndarray of shape (n, k + 1), names + (DEPTH_ESTIMATE_NAME,))
    """
    X = np.atleast_2d(np.asarray(X, dtype=float))
    if X.shape[1] != len(names):
        raise ValueError(f'X: {X.shape[1]} columns for {len(names)} names')
    iv, il, ia = (_column(names, n) for n in ('speed_mps', 'wavelength_m', 'amplitude_mps2'))
    w = np.broadcast_to(np.asarray(wheelset), (X.shape[0],))
    depth = gain.depth_mm(X[:, ia], X[:, iv], X[:, il], w)
    return np.column_stack([X, depth]), tuple(names) + (DEPTH_ESTIMATE_NAME,)
