"""Stage-1 training data: labelled FEA1 / FEA2 windows per wheelset from a generated dataset.

Every run of a :mod:`rail_sim.dataset` dataset goes through the same feature code as the
``features`` node (:func:`rail_features.pipeline.extract_record`, the batch form of
:class:`~rail_features.pipeline.FeatureExtractor`, with one :class:`FeatureConfig`), and every
window of every wheelset is labelled from the run's defect span.

Measurement noise and the normal-condition reference
----------------------------------------------------
The datasets are simulated without noise. A run is measured with white noise of ``p`` % of the
RMS (``rail_sim.signal_out.add_white_noise``, seeded by the run's ``noise_seed``), and its
normal-condition reference (EIV, EIL, T1..T12 of fea2 compare against it) is the run's healthy
twin measured with noise of the same level and *another* seed: a second pass over the same
healthy track, as a reference recorded on the line would be. (At 0 % noise the twin would be
its own reference exactly and EIV of the healthy windows would be exactly zero, which no
measurement gives.) Runs get one noise level each, cycling through ``noise_levels`` by run index;
runs at the ``all_noise_speeds_kmh`` (the held-out speeds) get every level, for the noise
robustness table (seed 000 Table 9).

Labels
------
A window ``[a, b)`` of a wheelset (wheelset mileage = track mileage, each wheelset mapped through
its offset) is compared with the defect span ``[s, e]`` of the run
(:meth:`rail_sim.defects.*.span_m`): its *coverage* is ``|[a, b) & [s, e]| / min(b - a, e - s)``
(1 for a point-like span inside the window). A window with coverage >= ``min_coverage`` carries
the defect's label; one with ``0 < coverage < min_coverage`` only touches the defect and is
*excluded* (marked ``label = EXCLUDED``), because its features mix a defect's response with normal
track. A support defect (loose fasteners, a CA void) also changes the track *around* it: the
slab over a void loses support as a whole, and the rail spreads a change of support over its
decay length (about 2.3 m on CRTS II). Windows that miss the nominal span but overlap this
influence span (:func:`influence_span_m`) are excluded as well: their response is neither normal
nor the defect's, and a "normal" label there would teach the classifier that a defect's own
response is normal track (measured on the 520-run sweep: 163 of the 166 held-out "normal" windows
that the SVM called defective lay within 10 m of a defect, 3 on healthy runs). A window outside
every influence span is normal (corrugation level 0 for fea1, ``'normal'`` for fea2).
Defaults: fea1 (20 m windows, corrugation spans >= 20 m) 0.9; fea2 (5 m windows, defects of
0 to 6.5 m) 0.5.

Corrugation runs give fea1 windows (labels are levels, :func:`rail_detect.stage1.corrugation_level`
of the depth), fastener and CA runs give fea2 windows; healthy twins give both (all normal), and
their wheel revolutions and support-window peak-to-peak values are the healthy statistics of the
wheel-flat and dipped-joint rules.
"""
from __future__ import annotations

import json
import math
import os
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Iterable, Sequence

import numpy as np

from rail_detect.stage1 import SUPPORT_CLASSES, corrugation_level

__all__ = [
    'EXCLUDED', 'LABELLING_VERSION', 'rail_decay_length_m', 'influence_span_m',
    'FEA1_MIN_COVERAGE', 'FEA2_MIN_COVERAGE', 'DEFAULT_NOISE_LEVELS',
    'WindowTable', 'HealthyStatistics', 'TrainingData', 'defect_span_m', 'window_coverage',
    'label_windows', 'run_block', 'twin_reference', 'run_features', 'build_training_data',
    'group_split', 'feature_config_dict', 'simulate_dip_calibration',
]

EXCLUDED = 'excluded'
FEA1_MIN_COVERAGE = 0.9
FEA2_MIN_COVERAGE = 0.5
DEFAULT_NOISE_LEVELS = (1.0, 3.0, 5.0)
FEA1_INDEX_NAMES = ('DCI',)
#: Version of the labelling rules (a features cache of another version is rebuilt):
#: 1 nominal spans only; 2 windows in a support defect's influence span are excluded.
LABELLING_VERSION = 2
FEA2_INDEX_NAMES = ('VDI', 'LDI', 'ptp_vertical_mps2')


# --------------------------------------------------------------------------------------------
# labels

def defect_span_m(defect: dict[str, Any] | None) -> tuple[float, float] | None:
    """Track span ``(start, end)`` in m of a scenario-format defect mapping (None if healthy)."""
    if defect is None:
        return None
    from rail_sim.defects import parse_defect
    span = parse_defect(dict(defect)).span_m()
    if span is None:
        return None
    return float(span[0]), float(span[1])


def rail_decay_length_m(track: Any = None) -> float:
    """Distance over which a change of rail support is felt: ``pi / beta`` of the rail as a
    beam on the fasteners' elastic foundation (``beta = (k / 4EI)^(1/4)``, ``k`` the fastener
    stiffness per metre), the larger of vertical and lateral bending (m).

    With the default CRTS II parameters (CHN60, WJ-8 at 0.65 m): 2.30 m vertical, 1.74 m lateral.
    """
    from rail_sim.track import TrackParameters
    p = track or TrackParameters()
    out = []
    for ei, k in ((p.rail.EI_vertical, p.fastener.k_vertical),
                  (p.rail.EI_lateral, p.fastener.k_lateral)):
        beta = (k / p.fastener.spacing_m / (4.0 * ei)) ** 0.25
        out.append(math.pi / beta)
    return float(max(out))


def influence_span_m(defect: dict[str, Any] | None, track: Any = None
                     ) -> tuple[float, float] | None:
    """Track span whose axle-box response a defect changes, beyond its nominal span (m).

    A defect of the *support* changes the track around it, not only above it:

    * CA mortar disengagement: the slab(s) over the void lose support as a whole, so the span
      runs over every slab the void touches (slabs at ``k * pitch``, ``length`` long), plus the
      rail decay length (:func:`rail_decay_length_m`) each side;
    * fastener looseness: the loose seats, plus the rail decay length each side.

    Rail-surface defects (corrugation, dips, squats) excite the wheel only where they are; their
    influence span is the nominal span. None for a healthy run or a wheel defect.
    """
    span = defect_span_m(defect)
    if span is None:
        return None
    kind = dict(defect or {}).get('type')
    if kind not in ('ca_mortar_disengagement', 'fastener_looseness'):
        return span
    from rail_sim.track import TrackParameters
    p = track or TrackParameters()
    s, e = span
    if kind == 'ca_mortar_disengagement':
        pitch = p.slab.pitch_m
        s = math.floor(s / pitch) * pitch
        e = math.floor(e / pitch) * pitch + p.slab.length_m
    d = rail_decay_length_m(p)
    return s - d, e + d


def window_coverage(start_m: np.ndarray, end_m: np.ndarray,
                    span: tuple[float, float] | None) -> np.ndarray:
    """Coverage of windows ``[start, end)`` by a defect span (see the module docstring).

    Returns
    -------
    ndarray, shape like ``start_m``, values in [0, 1].
    """
    a = np.asarray(start_m, dtype=float)
    b = np.asarray(end_m, dtype=float)
    if span is None:
        return np.zeros_like(a)
    s, e = span
    if e < s:
        raise ValueError(f'span: end {e} < start {s}')
    if e - s <= 1e-9:  # a point-like defect (one loose fastener)
        return ((a <= s) & (s < b)).astype(float)
    overlap = np.clip(np.minimum(b, e) - np.maximum(a, s), 0.0, None)
    return np.clip(overlap / np.minimum(b - a, e - s), 0.0, 1.0)


def label_windows(coverage: np.ndarray, defect_label: Any, normal_label: Any,
                  min_coverage: float, near: np.ndarray | None = None) -> np.ndarray:
    """Labels from coverages: the defect's, :data:`EXCLUDED`, or normal (object array).

    ``near`` (bool, same shape) marks windows that overlap the defect's influence span
    (:func:`influence_span_m`); those below ``min_coverage`` are excluded too.
    """
    if not 0 < min_coverage <= 1:
        raise ValueError(f'min_coverage: must be in (0, 1], got {min_coverage}')
    c = np.asarray(coverage, dtype=float)
    out = np.empty(c.shape, dtype=object)
    out[:] = normal_label
    if near is not None:
        out[np.asarray(near, dtype=bool) & (c < min_coverage)] = EXCLUDED
    out[(c > 0) & (c < min_coverage)] = EXCLUDED
    out[c >= min_coverage] = defect_label
    return out


# --------------------------------------------------------------------------------------------
# tables

_COLUMNS = ('label', 'degree', 'run_index', 'wheelset', 'mileage_start_m', 'mileage_end_m',
            'speed_mps', 'speed_kmh', 'irregularity_seed', 'noise_percent', 'coverage')


@dataclass
class WindowTable:
    """Labelled feature windows of one feature set.

    Attributes
    ----------
    feature_set : {'fea1', 'fea2'}
    names : tuple of str
        Feature names (columns of ``X``).
    X : ndarray, shape (n, n_features)
    label : ndarray (n,), object
        fea1: corrugation level 0..3 (int); fea2: a :data:`SUPPORT_CLASSES` name; or EXCLUDED.
    degree : ndarray (n,)
        The run's defect degree (depth mm, count, void length m); NaN for healthy runs.
    run_index, wheelset : ndarray (n,), int
        Run index in the dataset; wheelset number (1-based).
    mileage_start_m, mileage_end_m, speed_mps, speed_kmh, noise_percent, coverage : ndarray (n,)
    irregularity_seed : ndarray (n,), int
    indices : dict of name -> ndarray (n,)
        Plotted indices of the same windows (fea1: DCI; fea2: VDI, LDI, peak-to-peak).
    """

    feature_set: str
    names: tuple[str, ...]
    X: np.ndarray
    label: np.ndarray
    degree: np.ndarray
    run_index: np.ndarray
    wheelset: np.ndarray
    mileage_start_m: np.ndarray
    mileage_end_m: np.ndarray
    speed_mps: np.ndarray
    speed_kmh: np.ndarray
    irregularity_seed: np.ndarray
    noise_percent: np.ndarray
    coverage: np.ndarray
    indices: dict[str, np.ndarray] = field(default_factory=dict)

    def __len__(self) -> int:
        return int(self.X.shape[0])

    @staticmethod
    def empty(feature_set: str, names: Sequence[str], index_names: Sequence[str]
              ) -> 'WindowTable':
        z = np.zeros(0)
        return WindowTable(feature_set, tuple(names), np.zeros((0, len(names))),
                           np.zeros(0, dtype=object), z, z.astype(int), z.astype(int), z, z, z,
                           z, z.astype(np.int64), z, z, {k: z for k in index_names})

    def subset(self, mask: np.ndarray) -> 'WindowTable':
        """Rows where ``mask`` (bool or index array)."""
        return WindowTable(self.feature_set, self.names, self.X[mask],
                           **{c: getattr(self, c)[mask] for c in _COLUMNS},
                           indices={k: v[mask] for k, v in self.indices.items()})

    @staticmethod
    def concatenate(tables: Sequence['WindowTable']) -> 'WindowTable':
        """Stack tables of the same feature set and names."""
        if not tables:
            raise ValueError('tables: need at least one')
        t0 = tables[0]
        for t in tables[1:]:
            if t.names != t0.names or t.feature_set != t0.feature_set:
                raise ValueError('tables: feature sets or names differ')
        return WindowTable(
            t0.feature_set, t0.names, np.concatenate([t.X for t in tables]),
            **{c: np.concatenate([getattr(t, c) for t in tables]) for c in _COLUMNS},
            indices={k: np.concatenate([t.indices[k] for t in tables]) for k in t0.indices})

    @property
    def trainable(self) -> np.ndarray:
        """Mask of rows with a label (not EXCLUDED) and finite features."""
        return (self.label != EXCLUDED) & np.all(np.isfinite(self.X), axis=1)

    @property
    def groups(self) -> np.ndarray:
        """``'<speed_kmh>|<irregularity_seed>'`` of every row: the split unit."""
        return np.array([f'{v:g}|{s}' for v, s in zip(self.speed_kmh, self.irregularity_seed)],
                        dtype=object)

    def to_arrays(self, prefix: str) -> dict[str, np.ndarray]:
        out = {f'{prefix}X': self.X, f'{prefix}names': np.array(self.names, dtype=str)}
        for c in _COLUMNS:
            v = getattr(self, c)
            out[f'{prefix}{c}'] = v.astype(str) if c == 'label' else v
        for k, v in self.indices.items():
            out[f'{prefix}index:{k}'] = v
        return out

    @staticmethod
    def from_arrays(d: dict[str, np.ndarray], prefix: str, feature_set: str) -> 'WindowTable':
        cols = {c: d[f'{prefix}{c}'] for c in _COLUMNS}
        lab = cols['label'].astype(object)
        if feature_set == 'fea1':
            lab = np.array([x if x == EXCLUDED else int(x) for x in lab], dtype=object)
        cols['label'] = lab
        idx = {k[len(prefix) + 6:]: v for k, v in d.items() if k.startswith(f'{prefix}index:')}
        return WindowTable(feature_set, tuple(str(n) for n in d[f'{prefix}names']),
                           d[f'{prefix}X'], **cols, indices=idx)


@dataclass
class HealthyStatistics:
    """Healthy-track and healthy-wheel values for the rules (from the healthy twins).

    ``rev_*``: one entry per wheel revolution; ``ptp_*``: one per support window and wheelset.
    """

    rev_speed_mps: np.ndarray
    rev_crest_factor: np.ndarray
    rev_wfi_mps2: np.ndarray
    ptp_speed_mps: np.ndarray
    ptp_vertical_mps2: np.ndarray

    @staticmethod
    def empty() -> 'HealthyStatistics':
        z = np.zeros(0)
        return HealthyStatistics(z, z, z, z, z)

    @staticmethod
    def concatenate(items: Sequence['HealthyStatistics']) -> 'HealthyStatistics':
        return HealthyStatistics(*[np.concatenate([getattr(h, f) for h in items])
                                   for f in HealthyStatistics.__dataclass_fields__])


@dataclass
class TrainingData:
    """Everything stage 1 is trained from, with the provenance the models record."""

    fea1: WindowTable
    fea2: WindowTable
    healthy: HealthyStatistics
    manifest_sha256: str
    dataset: str
    feature_config: dict[str, Any]
    noise_levels: tuple[float, ...]
    labelling: int = LABELLING_VERSION

    def save(self, path: str | Path) -> Path:
        """Write a compressed ``.npz`` (features cache)."""
        p = Path(path)
        p.parent.mkdir(parents=True, exist_ok=True)
        arrays = {**self.fea1.to_arrays('fea1/'), **self.fea2.to_arrays('fea2/'),
                  **{f'healthy/{k}': v for k, v in asdict(self.healthy).items()}}
        arrays['meta'] = np.array(json.dumps({
            'manifest_sha256': self.manifest_sha256, 'dataset': self.dataset,
            'feature_config': self.feature_config, 'noise_levels': list(self.noise_levels),
            'labelling': self.labelling}))
        np.savez_compressed(p, **arrays)
        return p

    @staticmethod
    def load(path: str | Path) -> 'TrainingData':
        with np.load(path, allow_pickle=False) as z:
            d = {k: z[k] for k in z.files}
        meta = json.loads(str(d['meta']))
        healthy = HealthyStatistics(**{k[8:]: v for k, v in d.items()
                                       if k.startswith('healthy/')})
        return TrainingData(WindowTable.from_arrays(d, 'fea1/', 'fea1'),
                            WindowTable.from_arrays(d, 'fea2/', 'fea2'), healthy,
                            meta['manifest_sha256'], meta['dataset'], meta['feature_config'],
                            tuple(meta['noise_levels']), int(meta.get('labelling', 1)))


# --------------------------------------------------------------------------------------------
# features of one run

def feature_config_dict(config: Any) -> dict[str, Any]:
    """A JSON-able description of a :class:`FeatureConfig` (stored with the models)."""
    d = asdict(config)
    return json.loads(json.dumps(d, default=str))


def run_block(data: Any, noise_percent: float = 0.0, noise_seed: int = 0,
              vehicle_type: str = '') -> Any:
    """The whole run as one :class:`~rail_msgs_py.codecs.AccelerationBlock`, noise added.

    Parameters
    ----------
    data : rail_sim.dataset.store.RunData
        A run of a sweep with ``axle_box_sides`` gives its wheelset channels only (the stage-1
        features read the wheelset's track signal, the mean of its two boxes).
    noise_percent : float
        White noise std in % of each channel's RMS (0: none).
    noise_seed : int
    """
    from rail_msgs_py.codecs import AccelerationBlock
    n = 2 * len(data.wheelset_offsets_m)
    x = np.asarray(data.accel[:n], dtype=np.float64)
    if noise_percent > 0:
        from rail_sim.signal_out import add_white_noise
        x = add_white_noise(x, noise_percent, int(noise_seed) % (2**63))
    return AccelerationBlock(data=x, channels=tuple(data.channels[:n]),
                             sample_rate_hz=float(data.sample_rate_hz),
                             mileage_m=float(data.start_mileage_m), speed_mps=float(data.speed_mps),
                             wheelset_offsets_m=np.asarray(data.wheelset_offsets_m, dtype=float),
                             vehicle_type=vehicle_type)


def _reference_seed(noise_seed: int) -> int:
    return int(np.random.SeedSequence([int(noise_seed) % (2**63), 7]).generate_state(1)[0])


def twin_reference(twin_data: Any, noise_percent: float, twin_noise_seed: int) -> Any:
    """Normal-condition reference: the healthy twin measured with its own noise draw."""
    from rail_features.reference import TrackReference
    return TrackReference.from_blocks([run_block(twin_data, noise_percent,
                                                 _reference_seed(twin_noise_seed))])


def run_features(dataset_dir: str | Path, index: int, noise_percent: float,
                 config: Any = None) -> tuple[WindowTable | None, WindowTable | None,
                                              HealthyStatistics | None]:
    """Labelled fea1 / fea2 windows (and healthy statistics for a twin) of one run.

    Returns
    -------
    (fea1 table or None, fea2 table or None, healthy statistics or None)
    """
    from rail_features.corrugation import FEA1_NAMES
    from rail_features.pipeline import FeatureConfig, extract_record
    from rail_features.support_indices import FEA2_NAMES
    from rail_sim.dataset.store import Dataset

    cfg = FeatureConfig() if config is None else config
    with Dataset(dataset_dir) as ds:
        spec = ds.specs[index]
        data = ds.load(index)
        twin_i = ds.twin_of(index)
        if spec.defect is None:
            twin_data, twin_seed = data, spec.noise_seed
        elif twin_i is not None:
            twin_data, twin_seed = ds.load(twin_i), ds.specs[twin_i].noise_seed
        else:
            twin_data = None
    block = run_block(data, noise_percent, spec.noise_seed, spec.vehicle)
    healthy = spec.label == 'normal'
    wants_fea1 = healthy or spec.label == 'rail_corrugation'
    wants_fea2 = healthy or spec.label in SUPPORT_CLASSES
    sets = ['indices'] + (['fea1'] if wants_fea1 else []) + (['fea2'] if wants_fea2 else []) + \
        (['wheel'] if healthy else [])
    reference = None
    if wants_fea2 and twin_data is not None and noise_percent > 0:
        reference = twin_reference(twin_data, noise_percent, twin_seed)
    from dataclasses import replace
    records = extract_record(block, replace(cfg, feature_sets=tuple(sets)), reference)
    span = defect_span_m(spec.defect)
    zone = influence_span_m(spec.defect)
    degree = math.nan if spec.degree is None else float(spec.degree)

    def table(feature_set: str, names: Sequence[str], index_names: Sequence[str],
              index_of: dict, defect_label: Any, normal_label: Any, min_cov: float
              ) -> WindowTable | None:
        recs = [r for r in records if getattr(r, 'feature_set', '') == feature_set]
        if not recs:
            return None
        start = np.array([r.mileage_start_m for r in recs])
        end = np.array([r.mileage_end_m for r in recs])
        cov = window_coverage(start, end, span)
        near = window_coverage(start, end, zone) > 0
        n = len(recs)
        idx = {k: np.array([index_of.get((r.wheelset, r.mileage_start_m), {}).get(k, math.nan)
                            for r in recs]) for k in index_names}
        return WindowTable(
            feature_set, tuple(names), np.vstack([r.values for r in recs]),
            label_windows(cov, defect_label, normal_label, min_cov, near), np.full(n, degree),
            np.full(n, index), np.array([r.wheelset for r in recs]), start, end,
            np.array([r.speed_mps for r in recs]), np.full(n, spec.speed_kmh),
            np.full(n, spec.irregularity_seed, dtype=np.int64), np.full(n, noise_percent), cov,
            idx)

    corr_idx, supp_idx = {}, {}
    for r in records:
        if getattr(r, 'feature_set', '') == 'indices':
            d = dict(zip(r.names, r.values))
            if 'DCI' in d:
                corr_idx[(r.wheelset, r.mileage_start_m)] = d
            else:
                supp_idx[(r.wheelset, r.mileage_start_m)] = {
                    'VDI': d['VDI'], 'LDI': d['LDI'], 'ptp_vertical_mps2': d['ptp_vertical_mps2']}
    fea1 = fea2 = None
    if wants_fea1:
        level = corrugation_level(spec.degree) if spec.label == 'rail_corrugation' else 0
        fea1 = table('fea1', FEA1_NAMES, FEA1_INDEX_NAMES, corr_idx, level, 0, FEA1_MIN_COVERAGE)
    if wants_fea2:
        fea2 = table('fea2', FEA2_NAMES, FEA2_INDEX_NAMES, supp_idx,
                     spec.label if not healthy else 'normal', 'normal', FEA2_MIN_COVERAGE)
    stats = None
    if healthy:
        revs = [r for r in records if not hasattr(r, 'feature_set')]
        v = np.concatenate([np.full(r.rms.size, spec.speed_kmh / 3.6) for r in revs]) \
            if revs else np.zeros(0)
        ptp = [(r.speed_mps, dict(zip(r.names, r.values))['ptp_vertical_mps2'])
               for r in records if getattr(r, 'feature_set', '') == 'indices'
               and 'ptp_vertical_mps2' in r.names]
        stats = HealthyStatistics(
            v, np.concatenate([r.crest_factor for r in revs]) if revs else np.zeros(0),
            np.concatenate([r.wfi for r in revs]) if revs else np.zeros(0),
            np.array([p[0] for p in ptp]), np.array([p[1] for p in ptp]))
    return fea1, fea2, stats


def _job(args: tuple) -> tuple:
    return run_features(*args)


def noise_plan(specs: Sequence[Any], indices: Sequence[int], noise_levels: Sequence[float],
               all_noise_speeds_kmh: Iterable[float] = ()) -> list[tuple[int, float]]:
    """``(run index, noise %)`` jobs: one cycled level per run, every level at the given speeds."""
    every = {round(float(v), 3) for v in all_noise_speeds_kmh}
    jobs = []
    for k, i in enumerate(indices):
        if round(specs[i].speed_kmh, 3) in every:
            jobs += [(i, float(p)) for p in noise_levels]
        else:
            jobs.append((i, float(noise_levels[k % len(noise_levels)])))
    return jobs


def build_training_data(dataset_dir: str | Path, *, noise_levels: Sequence[float] =
                        DEFAULT_NOISE_LEVELS, all_noise_speeds_kmh: Iterable[float] = (),
                        config: Any = None, workers: int = 1, progress: bool = True,
                        runs: Sequence[int] | None = None) -> TrainingData:
    """Features and labels of every available run of a dataset (see the module docstring).

    Parameters
    ----------
    dataset_dir : path
        A dataset written by ``railmon dataset generate``.
    noise_levels : sequence of float
        Measurement noise levels, % of RMS (each > 0).
    all_noise_speeds_kmh : iterable of float
        Speeds whose runs are featured at every noise level (the held-out speeds).
    config : rail_features.pipeline.FeatureConfig, optional
        Must be the one the detector's features node uses (default config).
    workers : int
        Processes (1: in this process).
    runs : sequence of int, optional
        Run indices (default: every available run).
    """
    from tqdm.auto import tqdm

    from rail_detect.model_store import manifest_hash
    from rail_features.corrugation import FEA1_NAMES
    from rail_features.pipeline import FeatureConfig
    from rail_features.support_indices import FEA2_NAMES
    from rail_sim.dataset.store import Dataset

    levels = tuple(float(p) for p in noise_levels)
    if not levels or any(not p > 0 for p in levels):
        raise ValueError(f'noise_levels: need values > 0 %, got {list(noise_levels)}')
    cfg = FeatureConfig() if config is None else config
    root = Path(dataset_dir)
    with Dataset(root) as ds:
        specs = ds.specs
        available = ds.available if runs is None else list(runs)
        manifest_path = root / 'manifest.json'
    if not available:
        raise ValueError(f'{root}: no generated run (is the generation still running?)')
    jobs = noise_plan(specs, available, levels, all_noise_speeds_kmh)
    fea1, fea2, healthy = [], [], []
    args = [(str(root), i, p, cfg) for i, p in jobs]
    bar = tqdm(total=len(args), desc='stage-1 features', unit='run', disable=not progress)
    if workers <= 1:
        results = (_job(a) for a in args)
        pool = None
    else:
        pool = ProcessPoolExecutor(max_workers=workers)
        results = pool.map(_job, args)
    try:
        for f1, f2, h in results:
            fea1 += [f1] if f1 is not None else []
            fea2 += [f2] if f2 is not None else []
            healthy += [h] if h is not None else []
            bar.update(1)
    finally:
        bar.close()
        if pool is not None:
            pool.shutdown()
    with open(manifest_path) as f:
        manifest = json.load(f)
    # the hash identifies the data: the sweep and the run list (not which shards are done yet)
    digest = manifest_hash({'config_hash': manifest['config_hash'],
                            'runs': [specs[i].run_id for i in sorted(set(available))]})
    return TrainingData(
        WindowTable.concatenate(fea1) if fea1 else WindowTable.empty('fea1', FEA1_NAMES,
                                                                     FEA1_INDEX_NAMES),
        WindowTable.concatenate(fea2) if fea2 else WindowTable.empty('fea2', FEA2_NAMES,
                                                                     FEA2_INDEX_NAMES),
        HealthyStatistics.concatenate(healthy) if healthy else HealthyStatistics.empty(),
        digest, str(root), feature_config_dict(cfg), levels)


def group_split(speed_kmh: np.ndarray, test_speeds_kmh: Iterable[float]) -> np.ndarray:
    """Mask of the test rows: every row at a held-out speed (all its irregularity seeds).

    Splitting by (speed, seed) group, never by window, keeps windows of one run (and of its
    twin) on one side: the test speeds and their irregularity seeds are unseen in training.
    """
    test = np.array(sorted({round(float(v), 3) for v in test_speeds_kmh}))
    if test.size == 0:
        raise ValueError('test_speeds_kmh: need at least one speed')
    v = np.round(np.asarray(speed_kmh, dtype=float), 3)
    present = set(v.tolist())
    missing = [t for t in test.tolist() if t not in present]
    if missing:
        raise ValueError(f'test_speeds_kmh: {missing} not in the data (speeds: '
                         f'{sorted(present)})')
    return np.isin(v, test)


# --------------------------------------------------------------------------------------------
# dipped-joint calibration runs

def simulate_dip_calibration(speeds_kmh: Sequence[float], angles_rad: Sequence[float] =
                             (0.005, 0.01, 0.014), *, vehicle: str = 'CRH3',
                             psd: str = 'chinese_hsr', length_m: float = 40.0,
                             dip_length_m: float = 1.0, rail: str = 'right',
                             noise_percent: float = 3.0,
                             seed: int = 0, config: Any = None, progress: bool = True
                             ) -> dict[str, np.ndarray]:
    """Simulate short runs over a dipped joint of known angle; peak-to-peak per wheelset.

    The dip lies 20 m after the run start (track coordinate), inside one 5 m support window;
    the peak-to-peak is the ``ptp_vertical_mps2`` support index of that window (the value the
    detector judges), one entry per wheelset.

    Returns
    -------
    dict with ``speed_mps``, ``angle_rad``, ``p2p_mps2`` arrays.
    """
    from dataclasses import replace

    from tqdm.auto import tqdm

    from rail_features.pipeline import FeatureConfig, extract_record
    from rail_sim.dataset.runner import simulate_run
    from rail_sim.dataset.sweep import RUN_START_M, RunSpec

    cfg = FeatureConfig() if config is None else config
    cfg = replace(cfg, feature_sets=('indices',))
    start = RUN_START_M + 22.0
    out = {'speed_mps': [], 'angle_rad': [], 'p2p_mps2': []}
    todo = [(v, a) for v in speeds_kmh for a in angles_rad]
    rng = np.random.SeedSequence(seed)
    for k, (v, a) in enumerate(tqdm(todo, desc='dip calibration', disable=not progress)):
        child = rng.spawn(1)[0].generate_state(2)
        spec = RunSpec(run_id=f'dip{k}', vehicle=vehicle, psd=psd, speed_kmh=float(v),
                       irregularity_seed=int(child[0]), noise_seed=int(child[1]),
                       track_length_m=length_m, sampling_hz=10_000.0, noise_percent=0.0,
                       label='dipped_joint', degree=float(a), degree_unit='rad',
                       defect={'type': 'dipped_joint', 'start_m': start,
                               'length_m': dip_length_m, 'angle_rad': float(a),
                               'rail': rail})
        data = simulate_run(spec)
        recs = extract_record(run_block(data, noise_percent, int(child[1])), cfg)
        centre = start + 0.5 * dip_length_m
        for r in recs:
            if 'ptp_vertical_mps2' in r.names and r.mileage_start_m <= centre < r.mileage_end_m:
                out['speed_mps'].append(float(v) / 3.6)
                out['angle_rad'].append(float(a))
                out['p2p_mps2'].append(float(dict(zip(r.names, r.values))['ptp_vertical_mps2']))
    return {k: np.asarray(v) for k, v in out.items()}


def default_workers() -> int:
    """Usable cores (at least 1)."""
    return max(1, len(os.sched_getaffinity(0)))
