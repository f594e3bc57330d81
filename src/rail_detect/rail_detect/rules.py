"""Rule-based detectors for wheel flats and dipped joints (until learned models come).

Wheel flats (seed 004 §5): a flat hits the rail once per wheel revolution, so the per-revolution
crest factor and WFI (max - RMS) of the vertical axle-box acceleration stand out in *most*
revolutions of the wheel, not in one. Thresholds come from healthy-wheel statistics
(:func:`fit_wheel_flat_thresholds`, on runs without wheel defects; never from the scenarios that
are scored): the healthy ``quantile`` of each index, widened by ``margin``, per speed band
(RMS and WFI grow with speed). A wheel is reported when at least ``min_fraction`` of its last
``window_revolutions`` revolutions exceed the thresholds of both indices.

Dipped joints and squats (seed 003 §4): at a given speed the peak-to-peak axle-box acceleration
of a dip grows linearly with the dip angle (seed 003 Fig. 11; the P2-force formula, Eq. 3, is
linear in the angle too), with a slope that depends on speed through the wheelset resonance
(Eq. 4-5). :class:`DipCalibration` holds that slope per speed, fitted by least squares on runs of
known angle (simulated dips); the rule flags an event whose peak-to-peak exceeds the healthy-track
threshold at that speed and estimates the angle as peak-to-peak / slope. Levels: below 0.01 rad
level 1, 0.01 to 0.014 rad level 2, from 0.014 rad level 3 (seed 003's two reference angles).
"""
from __future__ import annotations

import math
from collections import deque
from dataclasses import asdict, dataclass, field
from typing import Any, Sequence

import numpy as np

DIP_LEVEL_THRESHOLDS_RAD = (0.01, 0.014)


def _speed_bins(speeds_mps: np.ndarray, width_mps: float) -> np.ndarray:
    return np.floor(np.asarray(speeds_mps, float) / width_mps).astype(int)


@dataclass(frozen=True)
class WheelFlatThresholds:
    """Healthy-wheel thresholds of crest factor and WFI, per speed band.

    ``bins`` are speed-band indices ``floor(speed / band_mps)``; ``crest_factor`` and
    ``wfi_mps2`` the thresholds of each band.
    """

    band_mps: float
    bins: tuple[int, ...]
    crest_factor: tuple[float, ...]
    wfi_mps2: tuple[float, ...]
    quantile: float
    margin: float
    n_revolutions: int

    def at(self, speed_mps: float) -> tuple[float, float]:
        """(crest factor, WFI) thresholds at a speed (nearest band with data)."""
        b = int(np.floor(speed_mps / self.band_mps))
        i = int(np.argmin(np.abs(np.asarray(self.bins) - b)))
        return self.crest_factor[i], self.wfi_mps2[i]

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @staticmethod
    def from_dict(d: dict[str, Any]) -> 'WheelFlatThresholds':
        return WheelFlatThresholds(**{k: tuple(v) if isinstance(v, list) else v
                                      for k, v in d.items()})


def fit_wheel_flat_thresholds(speeds_mps: Sequence[float], crest_factor: Sequence[float],
                              wfi_mps2: Sequence[float], quantile: float = 0.999,
                              margin: float = 1.25, band_mps: float = 25 / 3.6
                              ) -> WheelFlatThresholds:
    """Thresholds from per-revolution indices of healthy wheels.

    Parameters
    ----------
    speeds_mps, crest_factor, wfi_mps2 : sequences of shape (n_revolutions,)
        One entry per healthy revolution.
    quantile : float
        Healthy quantile each threshold starts from.
    margin : float
        Factor (> 1) applied to the quantile.

    Raises
    ------
    ValueError
        On mismatched lengths, fewer than 20 revolutions, or out-of-range parameters.
    """
    v = np.asarray(speeds_mps, float)
    cf = np.asarray(crest_factor, float)
    wfi = np.asarray(wfi_mps2, float)
    if not (v.shape == cf.shape == wfi.shape) or v.ndim != 1:
        raise ValueError(f'speeds_mps, crest_factor, wfi_mps2: need equal 1-D shapes, got '
                         f'{v.shape}, {cf.shape}, {wfi.shape}')
    if v.size < 20:
        raise ValueError(f'need >= 20 healthy revolutions, got {v.size}')
    if not 0.5 < quantile < 1:
        raise ValueError(f'quantile: must be in (0.5, 1), got {quantile}')
    if not margin >= 1:
        raise ValueError(f'margin: must be >= 1, got {margin}')
    ok = np.isfinite(v) & np.isfinite(cf) & np.isfinite(wfi)
    v, cf, wfi = v[ok], cf[ok], wfi[ok]
    bins = _speed_bins(v, band_mps)
    keys = sorted(set(bins.tolist()))
    return WheelFlatThresholds(
        band_mps=band_mps, bins=tuple(keys),
        crest_factor=tuple(float(margin * np.quantile(cf[bins == k], quantile)) for k in keys),
        wfi_mps2=tuple(float(margin * np.quantile(wfi[bins == k], quantile)) for k in keys),
        quantile=quantile, margin=margin, n_revolutions=int(v.size))


@dataclass
class WheelFlatDecision:
    """A wheel judged flat: the evidence of its recent revolutions."""

    wheelset: int
    side: str
    fraction_exceeding: float
    crest_factor_median: float
    wfi_median_mps2: float
    severity_ratio: float
    mileage_start_m: float
    mileage_end_m: float
    level: int


class WheelFlatRule:
    """Streaming wheel-flat rule for one vehicle (all wheels).

    Parameters
    ----------
    thresholds : WheelFlatThresholds
    window_revolutions : int
        Revolutions the decision looks back over.
    min_fraction : float
        Fraction of them that must exceed both thresholds.
    """

    def __init__(self, thresholds: WheelFlatThresholds, window_revolutions: int = 12,
                 min_fraction: float = 0.6) -> None:
        if window_revolutions < 3:
            raise ValueError(f'window_revolutions: must be >= 3, got {window_revolutions}')
        if not 0 < min_fraction <= 1:
            raise ValueError(f'min_fraction: must be in (0, 1], got {min_fraction}')
        self.thresholds = thresholds
        self.window = window_revolutions
        self.min_fraction = min_fraction
        self._history: dict[tuple[int, str], deque] = {}

    def judged_to_m(self, wheelset: int, side: str) -> float:
        """Mileage of the latest revolution of a wheel once a full window of them has been
        judged (m); -inf before."""
        hist = self._history.get((wheelset, side))
        return hist[-1][0] if hist is not None and len(hist) >= self.window else -math.inf

    def update(self, wheelset: int, side: str, speed_mps: float, mileage_m: Sequence[float],
               crest_factor: Sequence[float], wfi_mps2: Sequence[float]
               ) -> WheelFlatDecision | None:
        """Add a batch of revolutions of one wheel; returns a decision when the wheel is flat."""
        cf_t, wfi_t = self.thresholds.at(speed_mps)
        hist = self._history.setdefault((wheelset, side), deque(maxlen=self.window))
        for m, cf, wfi in zip(mileage_m, crest_factor, wfi_mps2):
            if np.isfinite(cf) and np.isfinite(wfi):
                hist.append((float(m), float(cf), float(wfi), cf > cf_t and wfi > wfi_t))
        if len(hist) < self.window:
            return None
        exceed = np.array([h[3] for h in hist])
        fraction = float(exceed.mean())
        if fraction < self.min_fraction:
            return None
        cf_med = float(np.median([h[1] for h in hist]))
        wfi_med = float(np.median([h[2] for h in hist]))
        ratio = wfi_med / wfi_t
        level = 1 if ratio < 2 else 2 if ratio < 4 else 3
        return WheelFlatDecision(wheelset, side, fraction, cf_med, wfi_med, ratio,
                                 hist[0][0], hist[-1][0], level)


@dataclass(frozen=True)
class DipCalibration:
    """Peak-to-peak acceleration per radian of dip angle, per speed, and the healthy threshold.

    ``speeds_mps`` ascending; ``slope_mps2_per_rad[i]`` the fitted p2p / angle at that speed;
    ``healthy_p2p_mps2[i]`` the detection threshold (healthy quantile x margin).
    """

    speeds_mps: tuple[float, ...]
    slope_mps2_per_rad: tuple[float, ...]
    healthy_p2p_mps2: tuple[float, ...]

    def slope(self, speed_mps: float) -> float:
        """Slope at a speed (linear interpolation, constant beyond the ends)."""
        return float(np.interp(speed_mps, self.speeds_mps, self.slope_mps2_per_rad))

    def threshold(self, speed_mps: float) -> float:
        """Detection threshold of the peak-to-peak acceleration at a speed (m/s^2)."""
        return float(np.interp(speed_mps, self.speeds_mps, self.healthy_p2p_mps2))

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @staticmethod
    def from_dict(d: dict[str, Any]) -> 'DipCalibration':
        return DipCalibration(**{k: tuple(v) for k, v in d.items()})


def fit_dip_calibration(speeds_mps: Sequence[float], angles_rad: Sequence[float],
                        p2p_mps2: Sequence[float], healthy_speeds_mps: Sequence[float],
                        healthy_p2p_mps2: Sequence[float], quantile: float = 0.999,
                        margin: float = 1.25) -> DipCalibration:
    """Fit ``p2p = slope(V) * angle`` per distinct speed (least squares through the origin) and
    the healthy peak-to-peak threshold per speed.

    Raises
    ------
    ValueError
        If a speed has fewer than 2 dips, or the healthy data do not cover the dip speeds.
    """
    v = np.asarray(speeds_mps, float)
    a = np.asarray(angles_rad, float)
    p = np.asarray(p2p_mps2, float)
    if not (v.shape == a.shape == p.shape):
        raise ValueError('speeds_mps, angles_rad, p2p_mps2: need equal shapes')
    hv = np.asarray(healthy_speeds_mps, float)
    hp = np.asarray(healthy_p2p_mps2, float)
    speeds = sorted(set(np.round(v, 6).tolist()))
    slopes, thresholds = [], []
    for s in speeds:
        sel = np.isclose(v, s)
        if sel.sum() < 2:
            raise ValueError(f'speed {s:g} m/s: need >= 2 dips of known angle, got {sel.sum()}')
        slopes.append(float(np.dot(a[sel], p[sel]) / np.dot(a[sel], a[sel])))
        near = np.abs(hv - s) <= 0.05 * s
        if near.sum() < 5:
            raise ValueError(f'speed {s:g} m/s: need >= 5 healthy peak-to-peak values within 5 %')
        thresholds.append(float(margin * np.quantile(hp[near], quantile)))
    return DipCalibration(tuple(speeds), tuple(slopes), tuple(thresholds))


@dataclass
class DipDecision:
    """A dipped joint or squat found at one event."""

    mileage_m: float
    p2p_mps2: float
    angle_rad: float
    level: int
    evidence: dict[str, float] = field(default_factory=dict)


def dip_level(angle_rad: float) -> int:
    """Level of a dip angle against seed 003's 0.01 and 0.014 rad."""
    lo, hi = DIP_LEVEL_THRESHOLDS_RAD
    return 1 if angle_rad < lo else 2 if angle_rad < hi else 3


def judge_dip(calibration: DipCalibration, speed_mps: float, mileage_m: float,
              p2p_mps2: float) -> DipDecision | None:
    """A dip decision when the peak-to-peak exceeds the healthy threshold at this speed."""
    threshold = calibration.threshold(speed_mps)
    if not p2p_mps2 > threshold:
        return None
    angle = p2p_mps2 / calibration.slope(speed_mps)
    return DipDecision(mileage_m, p2p_mps2, angle, dip_level(angle),
                       {'p2p_mps2': p2p_mps2, 'threshold_mps2': threshold,
                        'speed_mps': speed_mps})
