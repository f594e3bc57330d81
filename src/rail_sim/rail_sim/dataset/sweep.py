"""Expand a dataset sweep (SWEEP.yaml) into run specifications, as seed 000 §3 sweeps.

The default sweep is the paper's: 2 vehicles (CRH3, CRH2) x 2 irregularity PSDs (Chinese
high-speed, German low-disturbance) = 4 cases; speeds 250 to 350 km/h; 28 corrugations (depth
0.04 to 0.1 mm by wavelength 0.12 to 0.15 m), 15 fastener-looseness counts and 20 CA void lengths
(0.325 m to 6.5 m). With 50 speeds and 3 irregularity seeds per speed, every defect level gets
300 runs per vehicle (150 per PSD), which is the paper's 8400 / 4500 / 6000 runs per vehicle.

Every defective run has a *healthy twin*: the same vehicle, PSD, speed and irregularity seed
without the defect (the normal-condition signals the features and stage 2 compare against). Twins
are shared by all defective runs of one (vehicle, PSD, speed, seed) combination.

All seeds derive from the sweep's ``seed`` through ``numpy.random.SeedSequence``, so the
expansion, and hence the dataset, is reproducible.

``axle_box_sides: true`` also stores the vertical acceleration of each wheelset's left and right
axle boxes (``wheelset_<i>/left/vertical``, ``wheelset_<i>/right/vertical``, after the usual
``wheelset_<i>/vertical`` and ``wheelset_<i>/lateral`` channels): one accelerometer per axle
box, which sees a defect on one rail. The default (false) keeps the sweep's hash and its runs'
manifest entries as they were.

``wheel_flats`` puts a flat wheel on the running vehicle of a seeded share of the defective
runs (a train in service may run with one while it meets a track defect; the degree models
otherwise never see its impacts)::

    wheel_flats: {fraction: 0.5, length_mm: {low: 30, high: 80}, depth_mm: {low: 0.05, high: 0.5},
                  wheelsets: [1, 2, 3, 4]}

Each defective run draws whether it has one (probability ``fraction``), the wheelset (from
``wheelsets``), the side, the length and depth (uniform in the ranges, or the single value
given) and the flat's phase on the wheel (uniform over a revolution), in the scenario format
of :class:`rail_sim.defects.WheelFlat` (``RunSpec.wheel_flat``). The healthy twins never have
one: they are the normal-condition reference of the track, as the features node's reference
bag is. Without the field the sweep's hash and its runs are what they were.
"""
from __future__ import annotations

import hashlib
import json
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Mapping

import numpy as np
import yaml

PSDS = ('chinese_hsr', 'german_low_disturbance')
#: Track coordinate of the leading wheelset when a run starts (m): far enough into the track
#: that the trailing wheelsets (about 20 m behind on a CRH car) start on it too. A run covers
#: ``[RUN_START_M, RUN_START_M + track_length_m]`` with its leading wheelset, and a defect's
#: ``start_m`` in a RunSpec is a track coordinate: ``RUN_START_M + defect_start_m``.
RUN_START_M = 30.0
DEFECT_TYPES = ('rail_corrugation', 'fastener_looseness', 'ca_mortar_disengagement')

_DEFAULT_DEFECTS: dict[str, dict[str, Any]] = {
    'rail_corrugation': {
        'depth_mm': [0.04, 0.05, 0.06, 0.07, 0.08, 0.09, 0.10],
        'wavelength_m': [0.12, 0.13, 0.14, 0.15],
        'length_m': 20.0, 'rail': 'both'},
    'fastener_looseness': {'count': list(range(1, 16)), 'rail': 'both'},
    'ca_mortar_disengagement': {
        'length_m': [round(0.325 * k, 3) for k in range(1, 21)]},
}


@dataclass(frozen=True)
class RunSpec:
    """One simulation run of the sweep.

    ``defect`` is ``None`` for a healthy run; otherwise a scenario-format defect mapping
    (``{'type': 'rail_corrugation', 'start_m': ..., ...}``). ``twin`` names the healthy twin's
    run id. ``label`` is the class label (defect type, or ``'normal'``) and ``degree`` the
    sweep value that sets the defect's degree (depth mm, count, void length m; None if healthy).
    """

    run_id: str
    vehicle: str
    psd: str
    speed_kmh: float
    irregularity_seed: int
    noise_seed: int
    track_length_m: float
    sampling_hz: float
    noise_percent: float
    label: str
    degree: float | None
    degree_unit: str
    defect: Mapping[str, Any] | None = None
    twin: str | None = None
    axle_box_sides: bool = False
    #: A flat wheel of the running vehicle (scenario-format ``wheel_flat`` mapping), or None.
    wheel_flat: Mapping[str, Any] | None = None

    def to_dict(self) -> dict[str, Any]:
        """Return a JSON-serialisable dict."""
        d = asdict(self)
        d['defect'] = dict(self.defect) if self.defect is not None else None
        if not self.axle_box_sides:
            del d['axle_box_sides']   # the manifest entries of a sweep without them stay as they were
        if self.wheel_flat is None:
            del d['wheel_flat']
        else:
            d['wheel_flat'] = dict(self.wheel_flat)
        return d

    def simulation_defects(self) -> tuple[Mapping[str, Any], ...]:
        """The scenario-format defects the run simulates: its track defect and its wheel flat."""
        return tuple(d for d in (self.defect, self.wheel_flat) if d is not None)

    @staticmethod
    def from_dict(d: Mapping[str, Any]) -> 'RunSpec':
        """Inverse of :meth:`to_dict`."""
        return RunSpec(**dict(d))


@dataclass(frozen=True)
class SweepConfig:
    """A validated sweep definition (see the module docstring and ``from_mapping``)."""

    name: str = 'seed000'
    seed: int = 2024
    vehicles: tuple[str, ...] = ('CRH3', 'CRH2')
    psds: tuple[str, ...] = PSDS
    speeds_kmh: tuple[float, ...] = tuple(np.linspace(250.0, 350.0, 50).round(3))
    seeds_per_speed: int = 3
    sampling_hz: float = 10_000.0
    track_length_m: float = 100.0
    defect_start_m: float = 40.0
    #: ``(low, high)``, m: each defective run starts its defect at a seeded uniform draw in this
    #: range instead of at ``defect_start_m`` (= ``low``), so that a CA void or a fastener group
    #: lies at other places against the slabs and fasteners (``track.defect_start_m: {low, high}``).
    defect_start_range_m: tuple[float, float] | None = None
    noise_percent: float = 0.0
    healthy_twins: bool = True
    axle_box_sides: bool = False
    defects: Mapping[str, Mapping[str, Any]] = field(
        default_factory=lambda: {k: dict(v) for k, v in _DEFAULT_DEFECTS.items()})
    #: Flat wheels on a share of the defective runs (module notes; :func:`_wheel_flats`), or None.
    wheel_flats: Mapping[str, Any] | None = None

    def __post_init__(self) -> None:
        # Fill every defect type's unspecified parameters from the paper's defaults.
        merged = {}
        for kind, params in self.defects.items():
            if kind not in DEFECT_TYPES:
                raise ValueError(f'defects: {kind!r} is not one of {list(DEFECT_TYPES)}')
            merged[kind] = {**_DEFAULT_DEFECTS[kind], **dict(params or {})}
            if 'rail' in merged[kind]:
                _rails(merged[kind]['rail'], f'defects.{kind}.rail')
        object.__setattr__(self, 'defects', merged)

    @staticmethod
    def from_mapping(m: Mapping[str, Any]) -> 'SweepConfig':
        """Build from a parsed SWEEP.yaml; errors name the field and the allowed values."""
        allowed = {'name', 'seed', 'vehicles', 'psds', 'speeds_kmh', 'seeds_per_speed',
                   'sampling_hz', 'track', 'noise', 'healthy_twins', 'axle_box_sides', 'defects',
                   'wheel_flats'}
        unknown = sorted(set(m) - allowed)
        if unknown:
            raise ValueError(f'sweep: unknown field(s) {unknown}; allowed: {sorted(allowed)}')
        kw: dict[str, Any] = {}
        if 'name' in m:
            kw['name'] = str(m['name'])
        if 'seed' in m:
            kw['seed'] = _int(m['seed'], 'seed', minimum=0)
        if 'vehicles' in m:
            kw['vehicles'] = tuple(str(v) for v in _list(m['vehicles'], 'vehicles'))
        if 'psds' in m:
            psds = tuple(str(p) for p in _list(m['psds'], 'psds'))
            for p in psds:
                if p not in PSDS:
                    raise ValueError(f'psds: {p!r} is not one of {list(PSDS)}')
            kw['psds'] = psds
        if 'speeds_kmh' in m:
            kw['speeds_kmh'] = _speeds(m['speeds_kmh'])
        if 'seeds_per_speed' in m:
            kw['seeds_per_speed'] = _int(m['seeds_per_speed'], 'seeds_per_speed', minimum=1)
        if 'sampling_hz' in m:
            fs = float(m['sampling_hz'])
            if fs not in (10_000.0, 5_000.0, 2_500.0):
                raise ValueError(f'sampling_hz: {fs} is not one of [10000, 5000, 2500]')
            kw['sampling_hz'] = fs
        if 'track' in m:
            track = dict(m['track'])
            bad = sorted(set(track) - {'length_m', 'defect_start_m'})
            if bad:
                raise ValueError(f'track: unknown field(s) {bad}; allowed: '
                                 "['defect_start_m', 'length_m']")
            kw['track_length_m'] = _positive(track.get('length_m', 100.0), 'track.length_m')
            start = track.get('defect_start_m', 40.0)
            if isinstance(start, Mapping):
                bad = sorted(set(start) - {'low', 'high'})
                if bad or not {'low', 'high'} <= set(start):
                    raise ValueError("track.defect_start_m: a range needs exactly the fields "
                                     f"['high', 'low']; got {sorted(start)}")
                low = _positive(start['low'], 'track.defect_start_m.low')
                high = _positive(start['high'], 'track.defect_start_m.high')
                if not high > low:
                    raise ValueError(f'track.defect_start_m: high ({high}) must be > low ({low}) m')
                kw['defect_start_m'] = low
                kw['defect_start_range_m'] = (low, high)
            else:
                kw['defect_start_m'] = _positive(start, 'track.defect_start_m')
        if 'noise' in m:
            noise = dict(m['noise'])
            kw['noise_percent'] = float(noise.get('white_percent', 0.0))
            if not 0 <= kw['noise_percent'] <= 50:
                raise ValueError('noise.white_percent: must be in [0, 50], got '
                                 f'{kw["noise_percent"]}')
        if 'healthy_twins' in m:
            kw['healthy_twins'] = bool(m['healthy_twins'])
        if 'axle_box_sides' in m:
            if not isinstance(m['axle_box_sides'], bool):
                raise ValueError(f"axle_box_sides: must be true or false, got {m['axle_box_sides']!r}")
            kw['axle_box_sides'] = m['axle_box_sides']
        if 'defects' in m:
            defects = dict(m['defects'])
            for k in defects:
                if k not in DEFECT_TYPES:
                    raise ValueError(f'defects: {k!r} is not one of {list(DEFECT_TYPES)}')
            kw['defects'] = {k: dict(v or {}) for k, v in defects.items()}
        if m.get('wheel_flats') is not None:
            kw['wheel_flats'] = _wheel_flats(m['wheel_flats'])
        cfg = SweepConfig(**kw)
        last = cfg.defect_start_range_m[1] if cfg.defect_start_range_m else cfg.defect_start_m
        if last >= cfg.track_length_m:
            raise ValueError(f'track.defect_start_m ({last}) must be inside the '
                             f'track (length_m {cfg.track_length_m})')
        return cfg

    @staticmethod
    def from_file(path: str | Path) -> 'SweepConfig':
        """Load and validate a SWEEP.yaml."""
        with open(path) as f:
            data = yaml.safe_load(f) or {}
        if not isinstance(data, Mapping):
            raise ValueError(f'{path}: a sweep file must be a YAML mapping')
        return SweepConfig.from_mapping(data)

    def to_dict(self) -> dict[str, Any]:
        """Return a JSON-serialisable dict (stored in the dataset manifest)."""
        d = asdict(self)
        d['defects'] = {k: dict(v) for k, v in self.defects.items()}
        if not self.axle_box_sides:
            del d['axle_box_sides']        # the hash of a sweep without them stays what it was
        if self.defect_start_range_m is None:
            del d['defect_start_range_m']  # the hash of a sweep with one start stays what it was
        else:
            d['defect_start_range_m'] = list(self.defect_start_range_m)
        if self.wheel_flats is None:
            del d['wheel_flats']           # the hash of a sweep without flats stays what it was
        else:
            d['wheel_flats'] = {k: list(v) if isinstance(v, tuple) else v for k, v in self.wheel_flats.items()}
        return d

    def config_hash(self) -> str:
        """SHA-256 of the canonical JSON form: identifies the dataset a sweep produces."""
        text = json.dumps(self.to_dict(), sort_keys=True, separators=(',', ':'))
        return hashlib.sha256(text.encode()).hexdigest()


def _list(value: Any, name: str) -> list[Any]:
    if isinstance(value, (str, bytes)) or not hasattr(value, '__iter__'):
        raise ValueError(f'{name}: expected a list, got {value!r}')
    out = list(value)
    if not out:
        raise ValueError(f'{name}: must not be empty')
    return out


def _int(value: Any, name: str, minimum: int) -> int:
    if isinstance(value, bool) or int(value) != value or value < minimum:
        raise ValueError(f'{name}: expected an integer >= {minimum}, got {value!r}')
    return int(value)


def _positive(value: Any, name: str) -> float:
    v = float(value)
    if not v > 0:
        raise ValueError(f'{name}: must be > 0, got {value!r}')
    return v


def _speeds(value: Any) -> tuple[float, ...]:
    if isinstance(value, Mapping):
        bad = sorted(set(value) - {'start', 'stop', 'count'})
        if bad:
            raise ValueError(f"speeds_kmh: unknown field(s) {bad}; allowed: "
                             "['count', 'start', 'stop']")
        speeds = np.linspace(float(value['start']), float(value['stop']),
                             _int(value['count'], 'speeds_kmh.count', 1)).round(3)
    else:
        speeds = np.asarray(_list(value, 'speeds_kmh'), dtype=float)
    if np.any(speeds < 30) or np.any(speeds > 400):
        raise ValueError(f'speeds_kmh: values must lie in [30, 400] km/h, got {speeds.tolist()}')
    return tuple(float(s) for s in speeds)


def _range(value: Any, name: str, low: float, high: float) -> tuple[float, float]:
    """``{low, high}`` or one number, within ``(low, high]``: returned as ``(lo, hi)``."""
    if isinstance(value, Mapping):
        bad = sorted(set(value) - {'low', 'high'})
        if bad or not {'low', 'high'} <= set(value):
            raise ValueError(f"{name}: a range needs exactly the fields ['high', 'low']; got {sorted(value)}")
        lo, hi = float(value['low']), float(value['high'])
    else:
        lo = hi = float(value)
    if not (low < lo <= hi <= high):
        raise ValueError(f'{name}: must lie in ({low}, {high}] with low <= high; got {value!r}')
    return lo, hi


def _wheel_flats(value: Any) -> dict[str, Any]:
    """Validate a sweep's ``wheel_flats`` (module notes); defaults fill what is not given."""
    if not isinstance(value, Mapping):
        raise ValueError(f'wheel_flats: expected a mapping, got {value!r}')
    allowed = {'fraction', 'length_mm', 'depth_mm', 'wheelsets'}
    bad = sorted(set(value) - allowed)
    if bad:
        raise ValueError(f'wheel_flats: unknown field(s) {bad}; allowed: {sorted(allowed)}')
    fraction = float(value.get('fraction', 0.5))
    if not 0 < fraction <= 1:
        raise ValueError(f"wheel_flats.fraction: must be in (0, 1], got {value.get('fraction')!r}")
    wheelsets = [_int(w, 'wheel_flats.wheelsets', minimum=1)
                 for w in _list(value.get('wheelsets', [1, 2, 3, 4]), 'wheel_flats.wheelsets')]
    return {'fraction': fraction,
            'length_mm': _range(value.get('length_mm', {'low': 30.0, 'high': 80.0}), 'wheel_flats.length_mm', 0.0, 200.0),
            'depth_mm': _range(value.get('depth_mm', {'low': 0.05, 'high': 0.5}), 'wheel_flats.depth_mm', 0.0, 10.0),
            'wheelsets': tuple(sorted(set(wheelsets)))}


#: Circumference over which a flat's phase is drawn, m (2 pi times the largest rolling radius
#: the simulator accepts, 0.7 m: the phase recurs every revolution, so any wheel is covered).
_FLAT_PHASE_RANGE_M = 2 * np.pi * 0.7


def _draw_wheel_flat(rng: np.random.Generator, p: Mapping[str, Any]) -> dict[str, Any] | None:
    """One defective run's flat wheel (scenario format), or None (probability ``1 - fraction``).

    Every value is drawn either way, so whether one run has a flat never shifts the next run's draws."""
    has, wheelset, side, length, depth, phase = (rng.random(), rng.integers(len(p['wheelsets'])), rng.random(),
                                                 rng.uniform(*p['length_mm']), rng.uniform(*p['depth_mm']),
                                                 rng.uniform(0.0, _FLAT_PHASE_RANGE_M))
    if has >= p['fraction']:
        return None
    return {'type': 'wheel_flat', 'wheelset': int(p['wheelsets'][wheelset]), 'side': 'left' if side < 0.5 else 'right',
            'length_mm': round(float(length), 2), 'depth_mm': round(float(depth), 4), 'phase_m': round(float(phase), 4)}


#: Rails a corrugation or fastener defect of a sweep can be on.
RAILS = ('both', 'left', 'right')


def _rails(value: Any, name: str) -> list[str]:
    """A defect's ``rail``: one of :data:`RAILS`, or a list of them (a defect case per rail)."""
    rails = [value] if isinstance(value, str) else _list(value, name)
    for r in rails:
        if r not in RAILS:
            raise ValueError(f'{name}: {r!r} is not one of {list(RAILS)}')
    if len(set(rails)) != len(rails):
        raise ValueError(f'{name}: {rails} names a rail twice')
    return rails


def _run_id(payload: Mapping[str, Any]) -> str:
    text = json.dumps(payload, sort_keys=True, separators=(',', ':'))
    return hashlib.sha1(text.encode()).hexdigest()[:16]


def _defect_runs(cfg: SweepConfig) -> list[tuple[str, float, str, dict[str, Any]]]:
    """(label, degree, degree_unit, defect mapping) for every defect level of the sweep."""
    out = []
    start = RUN_START_M + cfg.defect_start_m
    for kind in DEFECT_TYPES:  # canonical order: the plan must not depend on mapping order
        if kind not in cfg.defects:
            continue
        p = cfg.defects[kind]
        rails = _rails(p['rail'], f'defects.{kind}.rail') if 'rail' in p else []
        if kind == 'rail_corrugation':
            for depth in p['depth_mm']:
                for wl in p['wavelength_m']:
                    for rail in rails:
                        out.append((kind, float(depth), 'mm', {
                            'type': kind, 'start_m': start, 'length_m': float(p['length_m']),
                            'wavelength_m': float(wl), 'depth_mm': float(depth), 'rail': rail}))
        elif kind == 'fastener_looseness':
            for count in p['count']:
                for rail in rails:
                    out.append((kind, float(count), 'count', {
                        'type': kind, 'start_m': start, 'count': int(count), 'rail': rail}))
        else:
            for length in p['length_m']:
                out.append((kind, float(length), 'm', {
                    'type': kind, 'start_m': start, 'length_m': float(length)}))
    return out


def expand(cfg: SweepConfig) -> list[RunSpec]:
    """Return every run of the sweep, healthy twins first within each combination.

    The order is deterministic. Seeds: one ``SeedSequence(cfg.seed)`` child per (vehicle, PSD,
    speed, repeat) combination gives the irregularity seed shared by the twin and its defective
    runs; the measurement-noise seed is drawn per run.
    """
    levels = _defect_runs(cfg)
    n_combos = len(cfg.vehicles) * len(cfg.psds) * len(cfg.speeds_kmh) * cfg.seeds_per_speed
    children = np.random.SeedSequence(cfg.seed).spawn(n_combos)
    runs: list[RunSpec] = []
    k = 0
    for vehicle in cfg.vehicles:
        for psd in cfg.psds:
            for speed in cfg.speeds_kmh:
                for _ in range(cfg.seeds_per_speed):
                    child = children[k]
                    k += 1
                    irr_seed = int(child.generate_state(1)[0])
                    noise_seeds = child.spawn(len(levels) + 1)
                    starts = None
                    if cfg.defect_start_range_m is not None:
                        lo, hi = cfg.defect_start_range_m
                        starts = np.random.default_rng(child.spawn(1)[0]).uniform(lo, hi, len(levels))
                    flat_rng = (np.random.default_rng(child.spawn(1)[0]) if cfg.wheel_flats is not None
                                else None)  # spawned last: the draws above stay what they were
                    common = dict(vehicle=vehicle, psd=psd, speed_kmh=float(speed),
                                  irregularity_seed=irr_seed,
                                  track_length_m=cfg.track_length_m,
                                  sampling_hz=cfg.sampling_hz,
                                  noise_percent=cfg.noise_percent)
                    twin_id = None
                    sides = dict(axle_box_sides=True) if cfg.axle_box_sides else {}
                    if cfg.healthy_twins:
                        twin_id = _run_id({**common, 'defect': None})
                        runs.append(RunSpec(
                            run_id=twin_id, label='normal', degree=None,
                            degree_unit='', noise_seed=int(noise_seeds[0].generate_state(1)[0]),
                            **common, **sides))
                    for j, (label, degree, unit, defect) in enumerate(levels):
                        if starts is not None:
                            defect = {**defect, 'start_m': round(RUN_START_M + float(starts[j]), 3)}
                        flat = {}
                        if flat_rng is not None:
                            drawn = _draw_wheel_flat(flat_rng, cfg.wheel_flats)
                            flat = {'wheel_flat': drawn} if drawn is not None else {}
                        runs.append(RunSpec(
                            run_id=_run_id({**common, 'defect': defect, **flat}), label=label,
                            degree=degree, degree_unit=unit, defect=defect, twin=twin_id,
                            noise_seed=int(noise_seeds[j + 1].generate_state(1)[0]), **common, **sides,
                            **flat))
    return runs


def subset(runs: list[RunSpec], *, limit: int | None = None, fraction: float | None = None,
           seed: int = 0) -> list[RunSpec]:
    """Pick a small, seeded subset of the defective runs, with the healthy twins they need.

    The defective runs are shuffled with ``seed`` and the first ``limit`` (or
    ``round(fraction * n)``) kept, so even a handful covers several defect types and levels.
    The result keeps the sweep's order.
    """
    if limit is not None and fraction is not None:
        raise ValueError('give either limit or fraction, not both')
    defective = [r for r in runs if r.defect is not None]
    if limit is None and fraction is None:
        return list(runs)
    if fraction is not None:
        if not 0 < fraction <= 1:
            raise ValueError(f'fraction: must be in (0, 1], got {fraction}')
        limit = max(1, round(fraction * len(defective)))
    if limit is None or limit < 1:
        raise ValueError(f'limit: must be >= 1, got {limit}')
    order = np.random.default_rng(seed).permutation(len(defective))[:limit]
    keep = {defective[i].run_id for i in order}
    keep |= {defective[i].twin for i in order if defective[i].twin is not None}
    healthy_only = [r for r in runs if r.defect is None]
    if not defective:  # a sweep of healthy runs only
        keep = {r.run_id for r in healthy_only[:limit]}
    return [r for r in runs if r.run_id in keep]
