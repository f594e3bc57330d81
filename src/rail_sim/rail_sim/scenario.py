"""Scenario files: a described line, train and defects, validated with errors that say what is
allowed.

A scenario (YAML)::

    name: demo
    vehicle: CRH3                 # a vehicle data file name (CRH3, CRH2, ...) or a path
    speed_kmh: 300                # constant speed
    sampling_hz: 10000            # 10000 | 5000 | 2500
    seed: 1                       # measurement-noise seed
    track:
      type: crts2_slab
      length_m: 2000
      start_mileage_m: 123400     # mileage of the track start (reports show K123+400)
      irregularity: {psd: chinese_hsr, seed: 7}   # chinese_hsr | german_low_disturbance | none
    noise: {white_percent: 3}
    axle_box_sides: false         # true: one sensor per axle box (left / right channels)
    defects:
      - {type: rail_corrugation, start_m: 400, length_m: 50, wavelength_m: 0.13, depth_mm: 0.08, rail: both}
      - {type: wheel_flat, wheelset: 2, side: left, length_mm: 60, depth_mm: 0.08}

``start_m`` of a track defect is measured from the start of the track; its mileage is
``start_mileage_m + start_m``. Every error names the field (``track.irregularity.psd``,
``defects[2].depth_mm``), the value and what is allowed.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import yaml

TRACK_TYPES = ('crts2_slab',)
PSDS = ('chinese_hsr', 'german_low_disturbance', 'none')
SAMPLING_RATES_HZ = (10_000.0, 5_000.0, 2_500.0)
_TOP_KEYS = ('name', 'vehicle', 'speed_kmh', 'sampling_hz', 'seed', 'track', 'noise',
             'defects', 'description', 'vehicle_id', 'axle_box_sides')
_TRACK_KEYS = ('type', 'length_m', 'start_mileage_m', 'irregularity')
_IRR_KEYS = ('psd', 'seed', 'wavelength_band_m')


class ScenarioError(ValueError):
    """A scenario file that cannot be used; the message names the field."""


@dataclass(frozen=True)
class Irregularity:
    """Random track irregularity of a scenario."""

    psd: str = 'chinese_hsr'
    seed: int = 0
    wavelength_band_m: tuple[float, float] | None = None


@dataclass(frozen=True)
class Scenario:
    """A validated scenario (see the module docstring for the meaning of each field)."""

    name: str
    vehicle: str
    speed_kmh: float
    length_m: float
    start_mileage_m: float = 0.0
    sampling_hz: float = 10_000.0
    seed: int = 0
    track_type: str = 'crts2_slab'
    irregularity: Irregularity = field(default_factory=Irregularity)
    noise_white_percent: float = 0.0
    defects: tuple[Any, ...] = ()
    defect_specs: tuple[Mapping[str, Any], ...] = ()
    vehicle_id: str = ''
    description: str = ''
    source: str = ''
    axle_box_sides: bool = False

    @property
    def speed_mps(self) -> float:
        """Speed in m/s."""
        return self.speed_kmh / 3.6

    @property
    def duration_s(self) -> float:
        """Time for the vehicle reference point to run the whole track (s)."""
        return self.length_m / self.speed_mps

    def with_overrides(self, *, vehicle: str | None = None,
                       speed_kmh: float | None = None) -> 'Scenario':
        """Return the scenario with another vehicle and/or speed (validated)."""
        data = self.to_mapping()
        if vehicle:
            data['vehicle'] = vehicle
        if speed_kmh:
            data['speed_kmh'] = speed_kmh
        return parse_scenario(data, source=self.source)

    def to_mapping(self) -> dict[str, Any]:
        """Return the scenario as a plain mapping in the file format."""
        irr: dict[str, Any] = {'psd': self.irregularity.psd, 'seed': self.irregularity.seed}
        if self.irregularity.wavelength_band_m is not None:
            irr['wavelength_band_m'] = list(self.irregularity.wavelength_band_m)
        return {'name': self.name, 'vehicle': self.vehicle, 'vehicle_id': self.vehicle_id,
                'speed_kmh': self.speed_kmh, 'sampling_hz': self.sampling_hz, 'seed': self.seed,
                'description': self.description,
                'track': {'type': self.track_type, 'length_m': self.length_m,
                          'start_mileage_m': self.start_mileage_m, 'irregularity': irr},
                'noise': {'white_percent': self.noise_white_percent},
                'defects': [dict(d) for d in self.defect_specs],
                **({'axle_box_sides': True} if self.axle_box_sides else {})}


def _fail(where: str, value: Any, allowed: str) -> ScenarioError:
    return ScenarioError(f'{where}: {value!r} is not allowed; {allowed}')


def _mapping(value: Any, where: str, keys: tuple[str, ...]) -> Mapping[str, Any]:
    if not isinstance(value, Mapping):
        raise _fail(where, value, 'expected a mapping')
    unknown = sorted(set(value) - set(keys))
    if unknown:
        raise ScenarioError(f'{where}: unknown field(s) {unknown}; allowed: {sorted(keys)}')
    return value


def _number(m: Mapping[str, Any], key: str, where: str, *, default: Any = None,
            lo: float | None = None, hi: float | None = None, lo_open: bool = False) -> float:
    if key not in m:
        if default is None:
            raise ScenarioError(f'{where}{key}: required field is missing')
        return float(default)
    value = m[key]
    if isinstance(value, bool) or not isinstance(value, (int, float)) or \
            not math.isfinite(value):
        raise _fail(f'{where}{key}', value, 'expected a finite number')
    bad_lo = lo is not None and (value <= lo if lo_open else value < lo)
    bad_hi = hi is not None and value > hi
    if bad_lo or bad_hi:
        lo_txt = '' if lo is None else (f'> {lo}' if lo_open else f'>= {lo}')
        hi_txt = '' if hi is None else f'<= {hi}'
        raise _fail(f'{where}{key}', value,
                    'expected a value ' + ' and '.join(t for t in (lo_txt, hi_txt) if t))
    return float(value)


def _integer(m: Mapping[str, Any], key: str, where: str, default: int) -> int:
    value = m.get(key, default)
    if isinstance(value, bool) or not isinstance(value, int) or value < 0:
        raise _fail(f'{where}{key}', value, 'expected an integer >= 0')
    return int(value)


def _choice(m: Mapping[str, Any], key: str, where: str, allowed: tuple[Any, ...],
            default: Any) -> Any:
    value = m.get(key, default)
    if value not in allowed:
        raise _fail(f'{where}{key}', value, f'allowed: {", ".join(map(str, allowed))}')
    return value


def parse_scenario(data: Mapping[str, Any], source: str = '') -> Scenario:
    """Validate a parsed scenario mapping.

    Raises
    ------
    ScenarioError
        With the field path, the offending value and what is allowed.
    """
    from rail_sim.defects import parse_defect
    from rail_sim.vehicle import available_vehicles

    m = _mapping(data, 'scenario', _TOP_KEYS)
    name = str(m.get('name', Path(source).stem if source else 'scenario'))
    if 'vehicle' not in m:
        raise ScenarioError('vehicle: required field is missing; allowed: '
                            f'{", ".join(available_vehicles())} or a path to a vehicle YAML')
    vehicle = str(m['vehicle'])
    if vehicle not in available_vehicles() and not Path(vehicle).is_file():
        raise _fail('vehicle', vehicle, f'allowed: {", ".join(available_vehicles())} '
                                        'or a path to a vehicle YAML file')
    speed_kmh = _number(m, 'speed_kmh', '', lo=0.0, hi=400.0, lo_open=True)
    sampling_hz = _number(m, 'sampling_hz', '', default=10_000.0)
    if sampling_hz not in SAMPLING_RATES_HZ:
        raise _fail('sampling_hz', m.get('sampling_hz'), 'allowed: 10000, 5000, 2500')
    seed = _integer(m, 'seed', '', 0)

    track = _mapping(m.get('track', {}), 'track', _TRACK_KEYS)
    track_type = _choice(track, 'type', 'track.', TRACK_TYPES, 'crts2_slab')
    length_m = _number(track, 'length_m', 'track.', lo=0.0, lo_open=True)
    start_mileage_m = _number(track, 'start_mileage_m', 'track.', default=0.0)
    irr_map = _mapping(track.get('irregularity', {'psd': 'none'}), 'track.irregularity',
                       _IRR_KEYS)
    psd = _choice(irr_map, 'psd', 'track.irregularity.', PSDS, 'chinese_hsr')
    band = irr_map.get('wavelength_band_m')
    if band is not None:
        if not (isinstance(band, (list, tuple)) and len(band) == 2 and
                all(isinstance(b, (int, float)) for b in band) and 0 < band[0] < band[1]):
            raise _fail('track.irregularity.wavelength_band_m', band,
                        'expected [shortest, longest] wavelengths in m, 0 < shortest < longest')
        band = (float(band[0]), float(band[1]))
    irregularity = Irregularity(psd=psd, seed=_integer(irr_map, 'seed', 'track.irregularity.', 0),
                                wavelength_band_m=band)

    noise = _mapping(m.get('noise', {}), 'noise', ('white_percent',))
    noise_pct = _number(noise, 'white_percent', 'noise.', default=0.0, lo=0.0, hi=50.0)

    raw_defects = m.get('defects', []) or []
    if not isinstance(raw_defects, list):
        raise _fail('defects', raw_defects, 'expected a list of defect mappings')
    defects, specs = [], []
    for i, d in enumerate(raw_defects):
        where = f'defects[{i}]'
        if not isinstance(d, Mapping):
            raise _fail(where, d, 'expected a mapping with a type field')
        try:
            defect = parse_defect(d)
        except (ValueError, TypeError, KeyError) as exc:
            raise ScenarioError(f'{where}: {exc}') from None
        start = d.get('start_m')
        if start is not None:
            end = float(start) + float(d.get('length_m', 0.0))
            if float(start) < 0 or end > length_m:
                raise ScenarioError(f'{where}.start_m: {start!r} is not allowed; the defect '
                                    f'must lie on the track [0, {length_m}] m')
        defects.append(defect)
        specs.append(dict(d))
    sides = m.get('axle_box_sides', False)
    if not isinstance(sides, bool):
        raise _fail('axle_box_sides', sides, 'allowed: true (one sensor per axle box), false (one per wheelset)')
    return Scenario(name=name, vehicle=vehicle, speed_kmh=speed_kmh, length_m=length_m,
                    start_mileage_m=start_mileage_m, sampling_hz=sampling_hz, seed=seed,
                    track_type=track_type, irregularity=irregularity,
                    noise_white_percent=noise_pct, defects=tuple(defects),
                    defect_specs=tuple(specs), vehicle_id=str(m.get('vehicle_id', '')),
                    description=str(m.get('description', '')), source=source, axle_box_sides=sides)


def load_scenario(path: str | Path) -> Scenario:
    """Load and validate a scenario YAML file.

    Raises
    ------
    FileNotFoundError
        If the file does not exist.
    ScenarioError
        If it is not valid YAML or not a valid scenario; the message starts with the path.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f'scenario file not found: {path}')
    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        raise ScenarioError(f'{path}: not valid YAML: {exc}') from None
    try:
        return parse_scenario(data or {}, source=str(path))
    except ScenarioError as exc:
        raise ScenarioError(f'{path}: {exc}') from None
