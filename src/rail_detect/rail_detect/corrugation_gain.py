"""Corrugation gain: the vehicle's axle-box acceleration per metre of corrugation depth.

A sinusoidal rail profile of depth ``d`` (peak to trough, as ``depth_mm`` of the simulator's
corrugation and of seed 000) passed at speed ``V`` excites the wheelsets at ``f = V / lambda``.
For the small depths of interest the wheel-rail system is linear (the fitted exponent of depth
is 0.99 to 1.00 on the simulated sweeps), so the measured amplitude at ``f`` (``amplitude_mps2``
of FEA1, :func:`rail_features.corrugation.amplitude_at`) is

    A_w = d * G_w(V, lambda)

for wheelset position ``w``. ``G`` is *not* a smooth function of frequency alone: the two
wheelsets of a bogie (wheelbase ``a``) excite the same rails with the phase difference
``2 pi a / lambda``, and the rail carries each one's vibration to the other, so ``G_w`` of the
leading and trailing wheelsets swings by a factor 2 to 3 whenever ``a / lambda`` changes by one
(every ~7 mm of wavelength near 130 mm for a = 2.5 m; measured on rail_sim's CRH3). A gain
learned from a sweep with a few wavelengths is therefore only right at those wavelengths.

:func:`simulate_corrugation_gain` computes ``G`` for a vehicle by its digital twin instead: short
rail_sim runs over a corrugation of known depth (no irregularity) on a grid of speeds and of
wavelengths, the wavelength grid uniform in ``1 / lambda`` with ``points_per_cycle`` points per
period of the bogie phase. No labelled measurement is needed, so a new vehicle type gets its gain
from its vehicle file. :class:`CorrugationGain` interpolates ``log G`` (cubic in speed and in
``1 / lambda``; inputs outside the grid are clamped to it) and inverts it:
``depth_estimate = A / G_w(V, lambda)``. Classifier 1 receives that estimate as one more feature
(:func:`append_depth_estimate`); H1..H9 drift with speed at one depth (their logarithms move by
2.5 between 250 and 350 km/h), the estimate does not.

The gain is stored in the stage-1 bundle's ``rules.json``.
"""
from __future__ import annotations

import math
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

import numpy as np

__all__ = ['DEPTH_ESTIMATE_NAME', 'CorrugationGain', 'wavelength_grid',
           'measure_corrugation_gain', 'simulate_corrugation_gain', 'append_depth_estimate',
           'cached_corrugation_gain', 'degree_gain_cache', 'vehicle_gains']

#: Name of the feature :func:`append_depth_estimate` adds to FEA1.
DEPTH_ESTIMATE_NAME = 'depth_estimate_mm'


def _column(names: Sequence[str], name: str) -> int:
    try:
        return list(names).index(name)
    except ValueError:
        raise ValueError(f'features: need a {name!r} column, got {list(names)}') from None


@dataclass(frozen=True)
class CorrugationGain:
    """``G_w(V, lambda)`` on a grid, per wheelset position (see the module docstring).

    Attributes
    ----------
    vehicle : str
        Vehicle type the gain was simulated for.
    wheelsets : tuple of int
        Wheelset positions (the numbers of the ``wheelset_<i>`` channels).
    speeds_mps : tuple of float
        Speed grid (m/s), ascending, at least 4 points.
    wavelengths_m : tuple of float
        Wavelength grid (m), descending (ascending in ``1 / lambda``), at least 4 points.
    log_gain : ndarray, shape (n_wheelsets, n_speeds, n_wavelengths)
        ``log G`` with ``G`` in (m/s^2) per metre of depth.
    depth_mm : float
        Depth of the calibration runs (mm).
    """

    vehicle: str
    wheelsets: tuple[int, ...]
    speeds_mps: tuple[float, ...]
    wavelengths_m: tuple[float, ...]
    log_gain: np.ndarray = field(compare=False)
    depth_mm: float = 0.07

    def __post_init__(self) -> None:
        lg = np.asarray(self.log_gain, dtype=float)
        shape = (len(self.wheelsets), len(self.speeds_mps), len(self.wavelengths_m))
        if lg.shape != shape:
            raise ValueError(f'log_gain: shape {lg.shape}, expected {shape}')
        if len(self.speeds_mps) < 4 or len(self.wavelengths_m) < 4:
            raise ValueError('speeds_mps, wavelengths_m: need >= 4 grid points each '
                             '(cubic interpolation)')
        if np.any(np.diff(self.speeds_mps) <= 0) or np.any(np.diff(self.wavelengths_m) >= 0):
            raise ValueError('speeds_mps must ascend and wavelengths_m descend strictly')
        if not np.all(np.isfinite(lg)):
            raise ValueError('log_gain: non-finite values')
        object.__setattr__(self, 'log_gain', lg)

    def __eq__(self, other: object) -> bool:
        return (isinstance(other, CorrugationGain)
                and (self.vehicle, self.wheelsets, self.speeds_mps, self.wavelengths_m,
                     self.depth_mm) == (other.vehicle, other.wheelsets, other.speeds_mps,
                                        other.wavelengths_m, other.depth_mm)
                and np.array_equal(self.log_gain, other.log_gain))

    __hash__ = None  # type: ignore[assignment]

    def _interpolators(self) -> list[Any]:
        cached = self.__dict__.get('_interp')
        if cached is None:
            from scipy.interpolate import RegularGridInterpolator
            grid = (np.asarray(self.speeds_mps), 1.0 / np.asarray(self.wavelengths_m))
            cached = [RegularGridInterpolator(grid, lg, method='cubic') for lg in self.log_gain]
            object.__setattr__(self, '_interp', cached)
        return cached

    def gain(self, speed_mps: Any, wavelength_m: Any, wheelset: Any) -> np.ndarray:
        """``G_w(V, lambda)`` in (m/s^2) per metre of depth, shape of the broadcast inputs.

        Raises
        ------
        ValueError
            A non-positive speed or wavelength, or a wheelset position without a gain.
        """
        v, lam, w = np.broadcast_arrays(np.asarray(speed_mps, float),
                                        np.asarray(wavelength_m, float), np.asarray(wheelset))
        shape = v.shape
        v, lam, w = v.ravel(), lam.ravel(), w.ravel().astype(int)
        if np.any(~(v > 0)) or np.any(~(lam > 0)):
            raise ValueError('speed_mps and wavelength_m: must be > 0')
        unknown = sorted(set(w.tolist()) - set(self.wheelsets))
        if unknown:
            raise ValueError(f'wheelset: positions {unknown} have no corrugation gain; '
                             f'{self.vehicle} was calibrated for {list(self.wheelsets)}')
        vs = np.clip(v, self.speeds_mps[0], self.speeds_mps[-1])
        ks = np.clip(1.0 / lam, 1.0 / self.wavelengths_m[0], 1.0 / self.wavelengths_m[-1])
        out = np.empty(v.size)
        interp = self._interpolators()
        for i, k in enumerate(self.wheelsets):
            sel = w == k
            if sel.any():
                out[sel] = interp[i](np.column_stack([vs[sel], ks[sel]]))
        return np.exp(out).reshape(shape)

    def depth_mm_of(self, amplitude_mps2: Any, speed_mps: Any, wavelength_m: Any,
                    wheelset: Any) -> np.ndarray:
        """Depth estimate ``A / G`` in mm (array of the broadcast shape)."""
        return 1e3 * np.asarray(amplitude_mps2, float) / self.gain(speed_mps, wavelength_m,
                                                                   wheelset)

    def to_dict(self) -> dict[str, Any]:
        return {'vehicle': self.vehicle, 'wheelsets': list(self.wheelsets),
                'speeds_mps': list(self.speeds_mps), 'wavelengths_m': list(self.wavelengths_m),
                'depth_mm': self.depth_mm,
                'log_gain': self.log_gain.tolist()}

    @staticmethod
    def from_dict(d: dict[str, Any]) -> 'CorrugationGain':
        return CorrugationGain(str(d['vehicle']), tuple(int(k) for k in d['wheelsets']),
                               tuple(float(x) for x in d['speeds_mps']),
                               tuple(float(x) for x in d['wavelengths_m']),
                               np.asarray(d['log_gain'], dtype=float), float(d['depth_mm']))


def wavelength_grid(shortest_m: float, longest_m: float, wheelbase_m: float,
                    points_per_cycle: int = 10) -> np.ndarray:
    """Wavelengths (m, descending) uniform in ``1 / lambda`` with ``points_per_cycle`` points per
    period of the bogie phase ``2 pi a / lambda`` (and at least 4).

    Raises
    ------
    ValueError
        ``0 < shortest < longest`` and ``wheelbase > 0`` and ``points_per_cycle >= 2`` violated.
    """
    if not (0 < shortest_m < longest_m) or not wheelbase_m > 0 or points_per_cycle < 2:
        raise ValueError('wavelength_grid: need 0 < shortest_m < longest_m, wheelbase_m > 0, '
                         f'points_per_cycle >= 2 (got {shortest_m}, {longest_m}, {wheelbase_m}, '
                         f'{points_per_cycle})')
    span = 1.0 / shortest_m - 1.0 / longest_m
    n = max(4, int(math.ceil(span * wheelbase_m * points_per_cycle)) + 1)
    return 1.0 / np.linspace(1.0 / longest_m, 1.0 / shortest_m, n)


def _wheelset_offsets(vehicle: str) -> np.ndarray:
    from rail_sim.vehicle import build_vehicle
    from rail_sim.vehicle_data import load_vehicle
    return np.sort(np.asarray(build_vehicle(load_vehicle(vehicle)).ws_offset_m, dtype=float))


def measure_corrugation_gain(vehicle: str, speed_kmh: float, wavelength_m: float,
                             depth_mm: float = 0.07, window_length_m: float = 20.0,
                             sampling_hz: float = 10_000.0, rear_offset_m: float | None = None
                             ) -> tuple[tuple[int, ...], np.ndarray]:
    """One calibration run: ``G_w`` of every wheelset at one speed and wavelength.

    The corrugation starts 5 m into the track (no irregularity); each wheelset's amplitude at
    ``V / lambda`` is measured over the window that starts 10 m into the corrugation (the
    transient of entering it has decayed), in the way the features do. The track is long enough
    for the last wheelset (``rear_offset_m`` behind the first; from the vehicle when None) to
    cover the window.

    Returns
    -------
    (wheelset numbers, G of each in (m/s^2) per metre of depth)
    """
    from rail_features.corrugation import amplitude_at
    from rail_sim.dataset.sweep import RUN_START_M
    from rail_sim.simulate import SimulationConfig, simulate

    rear = float(_wheelset_offsets(vehicle)[-1]) if rear_offset_m is None else rear_offset_m
    length = window_length_m + 15.0 + rear + 1.0
    cfg = SimulationConfig(
        vehicle=vehicle, speed_kmh=float(speed_kmh), length_m=length, start_m=RUN_START_M,
        psd='none', rate_hz=sampling_hz,
        defects=({'type': 'rail_corrugation', 'start_m': RUN_START_M + 5.0,
                  'length_m': length - 5.0, 'wavelength_m': float(wavelength_m),
                  'depth_mm': float(depth_mm), 'rail': 'both'},))
    res = simulate(cfg)
    v = cfg.speed_m_s
    lo = RUN_START_M + 15.0
    gains = []
    for w in range(res.n_wheelsets):
        m = res.mileage_m[w]
        sel = (m >= lo) & (m < lo + window_length_m)
        if sel.sum() < 64:
            raise ValueError(f'calibration run too short for wheelset {w + 1}')
        gains.append(amplitude_at(res.acc_vertical[w, sel], res.rate_hz, v / wavelength_m)
                     / (1e-3 * depth_mm))
    return tuple(range(1, res.n_wheelsets + 1)), np.asarray(gains)


def _speed_row(args: tuple) -> np.ndarray:
    vehicle, v_kmh, lams, depth_mm, window_m, rear = args
    return np.stack([measure_corrugation_gain(vehicle, v_kmh, lam, depth_mm, window_m,
                                              rear_offset_m=rear)[1]
                     for lam in lams], axis=-1)  # (n_wheelsets, n_wavelengths)


def simulate_corrugation_gain(vehicle: str = 'CRH3',
                              speeds_kmh: Sequence[float] = (200, 240, 280, 320, 360, 400),
                              wavelength_range_m: tuple[float, float] = (0.06, 0.20),
                              points_per_cycle: int = 10, depth_mm: float = 0.07,
                              window_length_m: float = 20.0, workers: int = 1,
                              progress: bool = True) -> CorrugationGain:
    """The corrugation gain of a vehicle by simulation (module docstring).

    The bogie wheelbase for the wavelength grid is the smallest spacing of the vehicle's
    wheelsets. Cost: one ~0.3 s run per grid point (6 speeds x 300 wavelengths by default,
    about 5 min on 2 cores).
    """
    from tqdm.auto import tqdm

    offsets = _wheelset_offsets(vehicle)
    wheelbase = float(np.min(np.diff(offsets)))
    lams = wavelength_grid(*wavelength_range_m, wheelbase, points_per_cycle)
    speeds = sorted(float(v) for v in speeds_kmh)
    jobs = [(vehicle, v, lams, depth_mm, window_length_m, float(offsets[-1])) for v in speeds]
    bar = tqdm(total=len(jobs), desc=f'corrugation gain ({vehicle}, {len(lams)} wavelengths)',
               unit='speed', disable=not progress)
    rows = []
    if workers > 1:
        with ProcessPoolExecutor(workers) as pool:
            for row in pool.map(_speed_row, jobs):
                rows.append(row)
                bar.update()
    else:
        for job in jobs:
            rows.append(_speed_row(job))
            bar.update()
    bar.close()
    g = np.stack(rows, axis=1)  # (n_wheelsets, n_speeds, n_wavelengths)
    if np.any(~(g > 0)):
        raise ValueError('simulated corrugation gain has non-positive values')
    return CorrugationGain(vehicle, tuple(range(1, g.shape[0] + 1)),
                           tuple(v / 3.6 for v in speeds), tuple(float(x) for x in lams),
                           np.log(g), float(depth_mm))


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
    depth = gain.depth_mm_of(X[:, ia], X[:, iv], X[:, il], w)
    return np.column_stack([X, depth]), tuple(names) + (DEPTH_ESTIMATE_NAME,)


def cached_corrugation_gain(path: str | Path, vehicle: str, workers: int = 1,
                            progress: bool = True) -> CorrugationGain:
    """The simulated gain of ``vehicle``, read from the JSON file ``path`` or simulated (default
    grid, :func:`simulate_corrugation_gain`) and written there. A file of another vehicle or
    an unreadable one is replaced."""
    import json

    path = Path(path)
    if path.is_file():
        try:
            gain = CorrugationGain.from_dict(json.loads(path.read_text()))
            if gain.vehicle == vehicle:
                if progress:
                    print(f'corrugation gain: reusing {path}')
                return gain
        except (KeyError, TypeError, ValueError, json.JSONDecodeError):
            pass
    gain = simulate_corrugation_gain(vehicle, workers=workers, progress=progress)
    try:
        path.write_text(json.dumps(gain.to_dict()))
    except OSError:
        pass
    return gain


def degree_gain_cache(dataset_dir: str | Path, vehicle: str) -> Path:
    """Where the degree tools cache a vehicle's gain: ``DATASET/corrugation_gain_<vehicle>.json``."""
    return Path(dataset_dir) / f'corrugation_gain_{vehicle}.json'


def vehicle_gains(dataset_dir: str | Path, vehicles: Sequence[str], workers: int = 1,
                  progress: bool = True) -> dict[str, CorrugationGain]:
    """``{vehicle: gain}`` for the degree tools, each cached at :func:`degree_gain_cache`."""
    return {v: cached_corrugation_gain(degree_gain_cache(dataset_dir, v), v, workers=max(1, workers),
                                       progress=progress) for v in vehicles}
