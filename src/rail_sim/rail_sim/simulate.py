"""Top-level run API: configure a run, simulate it whole or stream it block by block.

>>> cfg = SimulationConfig(vehicle='CRH3', speed_kmh=300, length_m=200)        # doctest: +SKIP
>>> res = simulate(cfg)                                                           # doctest: +SKIP
>>> res.acc_vertical.shape   # (n_wheelsets, n_samples), m/s^2                     # doctest: +SKIP

Outputs (REP-103; forces in N, accelerations in m/s^2, mileage in m):

* ``acc_vertical``, ``acc_lateral`` (nw, ns): axle-box (wheelset centre) vertical (+z up) and
  lateral (+y left) accelerations, measurement noise added when ``noise_percent > 0``;
* ``normal_force`` (nw, 2, ns): wheel-rail normal force, compression positive; wheel 0 left, 1 right;
* ``lateral_force`` (nw, 2, ns): lateral force of the wheel on the rail, +y;
* ``mileage_m`` (nw, ns): track position of every wheelset at every sample;
* ``time_s`` (ns,);
* ``acc_roll`` (nw, ns): wheelset roll acceleration, rad/s^2 (right-handed about x; no noise);
* ``acc_axle_box_vertical`` (nw, 2, ns): vertical acceleration of the left (0) and right (1) axle
  boxes, ``acc_vertical +/- b * acc_roll`` at the primary springs' lateral position ``b``
  (:func:`rail_sim.vehicle.axle_box_half_distances`), m/s^2: what one accelerometer per axle box
  reads;
* ``acc_axle_box_lateral`` (nw, 2, ns): lateral acceleration of the left and right axle boxes, m/s^2.
  The boxes sit on the axle's centre line, so on a rigid wheelset both move laterally as its centre
  does (``acc_lateral``); they differ only in their measurement noise.

Measurement noise of the axle boxes is drawn for each box and direction on its own (its own
running RMS, from a stream derived from ``noise_seed``), so ``acc_vertical`` and ``acc_lateral``
keep their draws.

Signals are computed at the integration rate 1/dt and decimated with the anti-alias FIR of
:class:`rail_sim.signal_out.Decimator` to ``rate_hz``. :func:`simulate` is exactly the concatenation
of :func:`iter_blocks` (it is implemented with it). Measurement noise uses the streaming
:class:`rail_sim.signal_out.WhiteNoise` (percent of the causal running RMS of each channel) so
that both paths agree.
"""
from __future__ import annotations

import dataclasses

import time
from dataclasses import dataclass, field
from typing import Iterator, Optional

import numpy as np

from rail_msgs_py.channels import side_channels, wheelset_channels

from .defects import (CaMortarDisengagement, DippedJoint, FastenerLooseness, RailCorrugation, Squat, WheelFlat,
                      parse_defect, rail_elevation, rail_elevation_slope)
from .irregularity import PSD_NAMES, make_irregularity_field
from .segmental import ModelFactory, SegmentalSolver, SegmentSettings
from .signal_out import Decimator, WhiteNoise
from .track import LooseFastener, TrackParameters, fastener_positions
from .vehicle import available_vehicles, axle_box_half_distances, build_vehicle, load_vehicle

__all__ = ['OUTPUT_RATES_HZ', 'SimulationConfig', 'SimulationBlock', 'SimulationResult', 'simulate', 'iter_blocks']

OUTPUT_RATES_HZ = (10000.0, 5000.0, 2500.0)


@dataclass(frozen=True)
class SimulationConfig:
    """One simulation run.

    Attributes
    ----------
    vehicle : vehicle data name ('CRH3', 'CRH2', see ``rail_sim.vehicle.available_vehicles``).
    speed_kmh : running speed, km/h (> 0).
    length_m : distance run by the leading wheelset, m.
    start_m : mileage of the leading wheelset at t = 0, m.
    psd : irregularity spectrum: 'chinese_hsr', 'german_low_disturbance' or 'none'.
    irregularity_seed : seed of the irregularity.
    wavelength_band_m : (lambda_min, lambda_max) of the irregularity, m.
    defects : defect objects of ``rail_sim.defects`` or their scenario mappings.
    dt_s : integration step, s.
    rate_hz : output rate, Hz (10000, 5000 or 2500; any integer divisor of 1/dt is accepted).
    noise_percent, noise_seed : white measurement noise on the accelerations, % of RMS.
    run_in_s : the vehicle starts this long before t = 0 (from static equilibrium) and the outputs of
        the run-in are dropped, so that the switch-on of the creep forces (about 1 kN, decaying in
        about 30 ms) is not in the output. 0 = outputs from the static state on.
    segment : segment layout (``whole_track=True`` for the reference solution).
    track : CRTS II parameters.
    progress : show a tqdm progress bar.
    """

    vehicle: str = 'CRH3'
    speed_kmh: float = 300.0
    length_m: float = 200.0
    start_m: float = 30.0
    psd: str = 'chinese_hsr'
    irregularity_seed: int = 0
    wavelength_band_m: tuple = (1.0, 120.0)
    defects: tuple = ()
    dt_s: float = 1e-4
    rate_hz: float = 10000.0
    noise_percent: float = 0.0
    noise_seed: int = 0
    run_in_s: float = 0.05
    segment: SegmentSettings = field(default_factory=SegmentSettings)
    track: TrackParameters = field(default_factory=TrackParameters)
    progress: bool = False

    def __post_init__(self):
        if not isinstance(self.vehicle, str):
            raise TypeError(f"vehicle must be a str, got {type(self.vehicle).__name__}")
        for name in ('speed_kmh', 'length_m', 'dt_s', 'rate_hz'):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and np.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be a finite number > 0, got {v!r}")
        if not np.isfinite(self.start_m):
            raise ValueError(f"start_m must be finite, got {self.start_m!r}")
        if self.psd not in PSD_NAMES + ('none',):
            raise ValueError(f"psd must be one of {PSD_NAMES + ('none',)}, got {self.psd!r}")
        if self.dt_s > 5e-4:
            raise ValueError(f"dt_s must be <= 5e-4 s (explicit stability), got {self.dt_s!r}")
        fs = 1.0 / self.dt_s
        q = fs / self.rate_hz
        if abs(q - round(q)) > 1e-6 or round(q) < 1:
            raise ValueError(f"rate_hz must divide the integration rate 1/dt_s = {fs:g} Hz by an integer "
                             f"(e.g. {OUTPUT_RATES_HZ}), got {self.rate_hz!r}")
        if not (np.isfinite(self.run_in_s) and 0 <= self.run_in_s <= 10):
            raise ValueError(f"run_in_s must be in [0, 10] s, got {self.run_in_s!r}")
        if not (0 <= self.noise_percent <= 100):
            raise ValueError(f"noise_percent must be in [0, 100], got {self.noise_percent!r}")
        if not isinstance(self.segment, SegmentSettings):
            raise TypeError("segment must be a SegmentSettings")
        if not isinstance(self.track, TrackParameters):
            raise TypeError("track must be a TrackParameters")
        object.__setattr__(self, 'defects', tuple(
            parse_defect(d) if isinstance(d, dict) else d for d in self.defects))

    @property
    def speed_m_s(self) -> float:
        return self.speed_kmh / 3.6

    @property
    def duration_s(self) -> float:
        return self.length_m / self.speed_m_s

    @property
    def n_steps(self) -> int:
        """Integration steps of the output span (t in (0, duration])."""
        return int(round(self.duration_s / self.dt_s))

    @property
    def n_run_in_steps(self) -> int:
        return int(round(self.run_in_s / self.dt_s))


@dataclass
class SimulationBlock:
    """One block of output samples; arrays as in :class:`SimulationResult`, ``ns`` = block length."""

    time_s: np.ndarray
    acc_vertical: np.ndarray
    acc_lateral: np.ndarray
    normal_force: np.ndarray
    lateral_force: np.ndarray
    mileage_m: np.ndarray
    acc_roll: np.ndarray
    acc_axle_box_vertical: np.ndarray
    acc_axle_box_lateral: np.ndarray


@dataclass
class SimulationResult:
    """A whole run (see the module docstring for shapes, units and signs)."""

    config: SimulationConfig
    rate_hz: float
    time_s: np.ndarray
    acc_vertical: np.ndarray
    acc_lateral: np.ndarray
    normal_force: np.ndarray
    lateral_force: np.ndarray
    mileage_m: np.ndarray
    static_wheel_loads_N: np.ndarray
    wall_time_s: float
    n_segments: int
    acc_roll: np.ndarray
    acc_axle_box_vertical: np.ndarray
    acc_axle_box_lateral: np.ndarray

    @property
    def n_wheelsets(self) -> int:
        return self.acc_vertical.shape[0]

    @property
    def channel_names(self) -> list:
        """Names of the rows of :meth:`channels`: 'wheelset_1/vertical', 'wheelset_1/lateral', ...,
        then 'wheelset_1/left/normal_force', ..., 'wheelset_1/left/lateral_force', ..."""
        return _channel_names(self.n_wheelsets)

    def channels(self) -> np.ndarray:
        """All signals stacked (n_channels, ns) in :attr:`channel_names` order."""
        return _stack(self.acc_vertical, self.acc_lateral, self.normal_force, self.lateral_force)

    @property
    def real_time_factor(self) -> float:
        """Simulated seconds per wall-clock second."""
        return self.config.duration_s / self.wall_time_s


def _channel_names(nw: int) -> list:
    names = list(wheelset_channels(nw))
    for q in ('normal_force', 'lateral_force'):
        names += side_channels(nw, (q,))
    return names


def _stack(av, al, N, Q):
    nw = av.shape[0]
    acc = np.empty((2 * nw, av.shape[1]))
    acc[0::2] = av
    acc[1::2] = al
    return np.concatenate([acc, N.reshape(2 * nw, -1), Q.reshape(2 * nw, -1)])


def _resolve_vehicle(name: str):
    names = available_vehicles()
    if name not in names:
        raise ValueError(f"vehicle must be one of {names}, got {name!r}")
    return build_vehicle(load_vehicle(name))


class _Excitation:
    """Rail profile (irregularity + surface defects) on any stretch, and defect-derived track data."""

    PIECE_M = 200.0

    def __init__(self, cfg: SimulationConfig):
        self.cfg = cfg
        self.field = None if cfg.psd == 'none' else make_irregularity_field(
            cfg.psd, cfg.irregularity_seed, tuple(cfg.wavelength_band_m))
        self.defects = list(cfg.defects)
        self._piece = None

    def profile_dx_m(self) -> float:
        """Grid of the rail-profile table (cubic Hermite on exact slopes): 40 points over the shortest
        wavelength or dip length present, between 1 mm and 25 mm."""
        shortest = [self.cfg.wavelength_band_m[0]] if self.field is not None else []
        for d in self.defects:
            if isinstance(d, RailCorrugation):
                shortest.append(d.wavelength_m)
            elif isinstance(d, (DippedJoint, Squat)):
                shortest.append(d.length_m)
        return float(np.clip(min(shortest, default=1.0) / 40.0, 1e-3, 25e-3))

    def profile(self, x: np.ndarray) -> np.ndarray:
        """(8, n): rail-top elevation left/right, lateral left/right (m), then their exact d/dx."""
        out = np.zeros((8, x.size))
        if self.field is not None:
            lo, hi = float(x[0]), float(x[-1])
            p = self._piece
            if p is None or lo < p.valid_range_m[0] or hi > p.valid_range_m[1]:
                # one irregularity piece of PIECE_M ahead is kept: bit-identical to the whole track
                # (global grid), memory independent of the track length
                p = self._piece = self.field.profiles(lo, max(hi, lo + self.PIECE_M))
            out[:4] = p.at(x)
            out[4:] = p.slope_at(x)
        if self.defects:
            out[0] += rail_elevation(self.defects, x, 'left')
            out[1] += rail_elevation(self.defects, x, 'right')
            out[4] += rail_elevation_slope(self.defects, x, 'left')
            out[5] += rail_elevation_slope(self.defects, x, 'right')
        return out

    def loose_fasteners(self, track: TrackParameters, x_end_m: float) -> list:
        res = []
        pos = fastener_positions(track, max(x_end_m, 1.0))
        for d in self.defects:
            if isinstance(d, FastenerLooseness):
                for r, rail in enumerate(('left', 'right')):
                    for i in d.loose_indices(pos, rail):
                        res.append(LooseFastener(int(i), r, float(d.clamping_loss)))
        return res

    def support_weight_fn(self):
        voids = [d for d in self.defects if isinstance(d, CaMortarDisengagement)]
        if not voids:
            return None

        def fn(x, y):
            w = np.ones(np.shape(x))
            for d in voids:
                m = np.asarray(d.void_mask(x, y), bool)
                w = np.where(m, np.minimum(w, d.residual_stiffness), w)
            return w
        return fn

    def flat_tables(self, vehicle, n_theta: int = 8192) -> Optional[np.ndarray]:
        flats = [d for d in self.defects if isinstance(d, WheelFlat)]
        if not flats:
            return None
        nw = vehicle.n_wheelsets
        tab = np.zeros((nw, 2, n_theta))
        th = np.arange(n_theta) * 2 * np.pi / n_theta
        for d in flats:
            if d.wheelset > nw:
                raise ValueError(f"WheelFlat.wheelset must be in 1..{nw} for this vehicle, got {d.wheelset}")
            w = d.wheelset - 1
            r0 = vehicle.ws_geom[w, 1]
            # the flat's angular extent follows from this vehicle's wheel radius
            d = dataclasses.replace(d, wheel_radius_m=float(r0))
            # the kernel's wheel angle is x / R0 (+ spin perturbation); flat centre at x = phase_m
            tab[w, 0 if d.side == 'left' else 1] += d.radius_deviation(th - d.phase_m / r0)
        return tab


def _setup(cfg: SimulationConfig):
    veh = _resolve_vehicle(cfg.vehicle)
    exc = _Excitation(cfg)
    x_end = cfg.start_m + cfg.length_m
    x0 = cfg.start_m - cfg.speed_m_s * cfg.n_run_in_steps * cfg.dt_s
    fac = ModelFactory(veh, cfg.track, exc.profile, cfg.speed_m_s, x0, cfg.segment.window_m,
                       loose=exc.loose_fasteners(cfg.track, x_end + 10.0),
                       void_mask_fn=exc.support_weight_fn(), flat_tables=exc.flat_tables(veh),
                       profile_dx_m=exc.profile_dx_m())
    solver = SegmentalSolver(fac, cfg.segment, cfg.dt_s, cfg.n_steps + cfg.n_run_in_steps)
    return veh, solver


def iter_blocks(config: SimulationConfig, block_s: float = 0.1, _solver_out: Optional[list] = None
                ) -> Iterator[SimulationBlock]:
    """Yield the run block by block as it is computed (about ``block_s`` seconds of output each).

    The concatenation of all blocks equals :func:`simulate` exactly.
    """
    if not block_s > 0:
        raise ValueError(f"block_s must be > 0, got {block_s!r}")
    cfg = config
    veh, solver = _setup(cfg)
    if _solver_out is not None:
        _solver_out.append(solver)
    nw = veh.n_wheelsets
    fs = 1.0 / cfg.dt_s
    dec = Decimator(fs, cfg.rate_hz)
    noise = WhiteNoise(cfg.noise_percent, cfg.noise_seed) if cfg.noise_percent > 0 else None
    side_noise = (WhiteNoise(cfg.noise_percent, _axle_box_noise_seed(cfg.noise_seed))
                  if cfg.noise_percent > 0 else None)
    arm = axle_box_half_distances(veh)[:, None, None] * np.array([1.0, -1.0])[None, :, None]
    chunk = max(1, int(round(block_s / cfg.dt_s)))
    offs = np.asarray(veh.ws_offset_m, float)
    step0 = -cfg.n_run_in_steps          # output step index of the next sample (t = (step0 + 1) dt)
    bar = None
    if cfg.progress:
        from tqdm import tqdm
        bar = tqdm(total=cfg.n_steps + cfg.n_run_in_steps, unit='step', desc='rail_sim', mininterval=1.0)

    def emit(y, aux):
        n = y.shape[-1]
        av = y[0:nw]
        al = y[nw:2 * nw]
        N = y[2 * nw:4 * nw].reshape(nw, 2, n)
        Q = y[4 * nw:6 * nw].reshape(nw, 2, n)
        roll = y[6 * nw:7 * nw]
        boxes = np.stack([av[:, None, :] + arm * roll[:, None, :], np.repeat(al[:, None, :], 2, axis=1)])
        t = aux[0]
        if noise is not None:
            acc = noise.process(np.concatenate([av, al]))
            av, al = acc[:nw], acc[nw:]
            boxes = side_noise.process(boxes)
        mil = cfg.start_m + cfg.speed_m_s * t[None, :] - offs[:, None]
        return SimulationBlock(time_s=t, acc_vertical=np.ascontiguousarray(av), acc_lateral=np.ascontiguousarray(al),
                               normal_force=np.ascontiguousarray(N), lateral_force=np.ascontiguousarray(Q),
                               mileage_m=mil, acc_roll=np.ascontiguousarray(roll),
                               acc_axle_box_vertical=np.ascontiguousarray(boxes[0]),
                               acc_axle_box_lateral=np.ascontiguousarray(boxes[1]))

    for acc_v, acc_l, N, Q, acc_r in solver.run(chunk):
        n = acc_v.shape[0]
        skip = min(max(-step0, 0), n)            # drop the run-in samples
        step0 += skip
        acc_v, acc_l, N, Q, acc_r = acc_v[skip:], acc_l[skip:], N[skip:], Q[skip:], acc_r[skip:]
        n -= skip
        if bar is not None:
            bar.update(skip)
        if n == 0:
            continue
        t = (step0 + 1 + np.arange(n)) * cfg.dt_s
        step0 += n
        x = np.concatenate([acc_v.T, acc_l.T, N.reshape(n, -1).T, Q.reshape(n, -1).T, acc_r.T])
        y, aux = dec.process(x, aux=t[None, :])
        if bar is not None:
            bar.update(n)
        if y.shape[-1]:
            yield emit(y, aux)
    y, aux = dec.flush()
    if bar is not None:
        bar.close()
    if y.shape[-1]:
        yield emit(y, aux)


def simulate(config: SimulationConfig) -> SimulationResult:
    """Run the whole simulation and return all outputs (concatenated :func:`iter_blocks`)."""
    t0 = time.perf_counter()
    holder: list = []
    blocks = list(iter_blocks(config, _solver_out=holder))
    wall = time.perf_counter() - t0
    solver = holder[0]
    cat = lambda name, axis: np.concatenate([getattr(b, name) for b in blocks], axis=axis)
    return SimulationResult(config=config, rate_hz=float(config.rate_hz), time_s=cat('time_s', 0),
                            acc_vertical=cat('acc_vertical', 1), acc_lateral=cat('acc_lateral', 1),
                            normal_force=cat('normal_force', 2), lateral_force=cat('lateral_force', 2),
                            mileage_m=cat('mileage_m', 1), static_wheel_loads_N=solver.static_wheel_loads,
                            wall_time_s=wall, n_segments=solver.n_segments_built,
                            acc_roll=cat('acc_roll', 1), acc_axle_box_vertical=cat('acc_axle_box_vertical', 2),
                            acc_axle_box_lateral=cat('acc_axle_box_lateral', 2))


def _axle_box_noise_seed(noise_seed: int) -> int:
    """Seed of the axle boxes' own measurement noise, derived from the run's ``noise_seed``."""
    return int(np.random.SeedSequence([int(noise_seed), 1]).generate_state(1)[0])
