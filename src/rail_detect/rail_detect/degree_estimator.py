"""Degree of a stage-1 defect span from the buffered acceleration stream (detector node helper).

After stage 1 reports a defect type over a span of track, :class:`DegreeEstimator`:

1. picks the model: the stage-2 model of that defect type trained on the running vehicle type
   (``stage="resnet"``); if there is none, the stage-3 model adapted *to* that vehicle type
   (``stage="transfer"``); failing both, a stage-2 model of another vehicle (``stage="resnet"``,
   ``vehicle_mismatch=True``). On a vehicle with a wheelset judged flat, a model trained on runs
   with wheel flats is preferred within each of those steps, and used nowhere else (below);
2. cuts the model's span (``span_length_m`` of its metadata, starting ``span_before_m`` ahead of
   the defect start, with the margins its training inputs were built with) from the buffered
   :class:`~rail_msgs_py.codecs.AccelerationBlock` records of every wheelset in passage order,
   decimating when the stream is faster than the model;
3. builds the 5-channel input with the normal-condition reference of the same span
   (arrays, or a :class:`rail_features.reference.TrackReference`) and, for corrugation, the
   wavelength estimated from the measured vertical accelerations (or the one stage 1 gives);
4. optionally, for a model trained for an uncertain start, reads the span from a few starts
   shifted by tenths of a metre (``start_shifts_m``; default :data:`DEFAULT_START_SHIFTS_M`:
   one read) and averages the class probabilities;
5. returns a :class:`DegreeEstimate`: degree, unit, confidence (softmax probability of the
   class), stage and model version.

A flat wheel on the running vehicle
-----------------------------------
A wheel flat's impacts recur every wheel revolution on its wheelset wherever it runs, so that
wheelset's measured-minus-reference input carries them over every span, and no degree model saw
them in training (the demo's 60 mm flat on wheelset 2 put the fastener degree at p 0.23, and a
retrained candidate read 5 loose fasteners as 12). Given the wheelsets the detector has judged
flat (``flat_wheelsets``), the estimator can read each one's rows (reference and measured, and
its corrugation wavelength) from the nearest healthy wheelset instead, that of the same bogie
first (:func:`flat_substitutes`): the rows are cut in track coordinates, so the stand-in ran
over the same span. The estimate lists the substitutions it made, or the flat wheelsets it read
as they are. The stand-in is off by default (``flat_stand_in``): with the shipped models it read
fewer fastener and CA degrees of runs with a flat than reading the flat wheelset as it is (20
against 23 exact of 48, README_degree "A flat wheel on the running vehicle").

What does help is a model that learnt from runs with a flat wheel (metadata
``extra.wheel_flat_runs`` > 0, :func:`~rail_detect.degree_data.wheel_flat_runs`; the shipped
``*_wheel_flat.pt`` files). Such a model is chosen only when ``flat_wheelsets`` is not empty
(``flat_models``, default True), and it reads the flat wheelset as it is, as it was trained (no
stand-in). A vehicle without a flat wheelset gets the same model as if those files were absent,
because a flat-trained model reads clean runs worse (README_degree).

No rclpy here; the node passes blocks and gets a dataclass back.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

import numpy as np
import torch

from rail_msgs_py.channels import stream_channels

from .degree_classes import DegreeClasses
from .degree_data import (DEFECT_OF_LABEL, DegreeSpanConfig, decimate_record, estimate_wavelength_m,
                          normalise_reference_rms, transform_input, wheelset_span_records)
from .degree_input import build_degree_input
from .model_store import ModelFileError, ModelMetadata, file_sha256, load_torch_model, model_version

__all__ = ["DEFAULT_START_SHIFTS_M", "DegreeEstimate", "DegreeModel", "DegreeEstimator", "concatenate_blocks",
           "default_model_dir", "flat_substitutes", "has_axle_box_sides", "shift_samples", "source_model_of",
           "wheelset_records_of"]

#: Start shifts (m) whose readings are averaged by default, per degree key, for models trained
#: for an uncertain start: none, every model reads its span once. Five reads within +-0.5 m
#: were tried on the fastener models (README_degree, "Start-shift averaging"): they gained where
#: every read stayed within the trained start range, but the node's own path (stream cases,
#: demo) lost, because near the edges of the stage-1 window its shifted reads leave that range.
DEFAULT_START_SHIFTS_M: dict[str, tuple[float, ...]] = {}


def default_model_dir() -> Path:
    """Directory of the shipped models (``src/rail_detect/models``)."""
    return Path(__file__).resolve().parent.parent / "models"


@dataclass(frozen=True)
class DegreeEstimate:
    """Degree of one defect span.

    Attributes
    ----------
    defect : str
        Degree model key (``corrugation``, ``fastener_looseness``, ``ca_void``).
    degree : float
        In ``unit`` (mm depth, count of loose fasteners, m of void).
    unit, quantity : str
    label : int
    confidence : float
        Softmax probability of the chosen class, in (0, 1].
    stage : {"resnet", "transfer"}
    model_version : str
        ``<file stem>@<first 12 hex of the training manifest hash>.<first 8 hex of the model
        file's SHA-256>``: the data it learnt from, and which weights (models trained on the
        same data, e.g. for more epochs, differ in the second part).
    model_vehicle_type : str
        Vehicle the model was trained / adapted for.
    vehicle_mismatch : bool
        True when no model for the running vehicle type exists and another's was used.
    span_start_m, span_length_m : float
        Track span the estimate is for, m.
    start_shifts_m : tuple of float
        Shifts of the span start (m) whose class probabilities were averaged; ``(0.0,)``: one read.
    substituted_wheelsets : tuple of (int, int)
        ``(flat, stand_in)`` wheelset numbers (1-based): the flat wheelset's rows were read from the
        stand-in's (module notes, "A flat wheel on the running vehicle").
    unreplaced_flat_wheelsets : tuple of int
        Flat wheelsets (1-based) read as they are: the stand-in is off, the model was trained with
        wheel flats, or no healthy wheelset was left.
    flat_model : bool
        The model was trained on runs with wheel flats (chosen because a wheelset was judged flat).
    transfer_declined_by : str
        Version of the running vehicle's stage-3 model whose recorded adapt-or-not choice
        (``extra.transfer_choice``, deep embedded validation without target labels) preferred its
        source model: the degree is that source model's (``stage`` "resnet", ``vehicle_mismatch``).
        Empty otherwise.
    """

    defect: str
    degree: float
    unit: str
    quantity: str
    label: int
    confidence: float
    stage: str
    model_version: str
    model_vehicle_type: str
    vehicle_mismatch: bool
    span_start_m: float
    span_length_m: float
    start_shifts_m: tuple[float, ...] = (0.0,)
    substituted_wheelsets: tuple[tuple[int, int], ...] = ()
    unreplaced_flat_wheelsets: tuple[int, ...] = ()
    flat_model: bool = False
    transfer_declined_by: str = ""


@dataclass
class DegreeModel:
    """A loaded degree model with its metadata."""

    model: torch.nn.Module
    metadata: ModelMetadata
    path: Path
    file_sha256: str = ""
    _inference: Any = field(default=None, init=False, repr=False, compare=False)

    @property
    def inference(self) -> Any:
        """The network for the node's forward passes (:class:`~rail_detect.inference.InferenceModel`:
        BatchNorm folded, native convolutions; the same outputs to float rounding), built on first use."""
        if self._inference is None:
            from .inference import InferenceModel

            self._inference = InferenceModel(self.model)
        return self._inference

    @property
    def stage(self) -> int:
        return int(self.metadata.model_kind.split("_", 1)[0].removeprefix("stage"))

    @property
    def defect(self) -> str:
        return self.metadata.model_kind.split("/", 1)[1]

    @property
    def trained_with_wheel_flats(self) -> bool:
        """The training runs included runs with a flat wheel (metadata ``extra.wheel_flat_runs`` > 0)."""
        return int(self.metadata.extra.get("wheel_flat_runs", 0) or 0) > 0

    @property
    def version(self) -> str:
        return model_version(self.path, self.metadata.training_manifest_sha256, self.file_sha256)


def concatenate_blocks(blocks: Sequence[Any]) -> tuple[np.ndarray, tuple[str, ...], float, float, float, np.ndarray]:
    """Join consecutive AccelerationBlocks: ``(data (C, n), channels, fs_hz, start_mileage_m, speed_mps, offsets)``.

    The speed is the sample-weighted mean of the blocks'; the first block's mileage anchors the
    record. Raises ValueError on no blocks, differing layouts or rates, or a gap in mileage of
    more than two samples between blocks.
    """
    if not blocks:
        raise ValueError("blocks must hold at least one AccelerationBlock")
    b0 = blocks[0]
    fs = float(b0.sample_rate_hz)
    for prev, b in zip(blocks, blocks[1:]):
        if tuple(b.channels) != tuple(b0.channels) or not math.isclose(b.sample_rate_hz, fs):
            raise ValueError("blocks must share channels and sample_rate_hz")
        expected = prev.mileage_m + prev.speed_mps * prev.samples / fs
        if abs(b.mileage_m - expected) > 2 * max(prev.speed_mps, 1e-9) / fs + 1e-6:
            raise ValueError(f"blocks are not contiguous: block {b.sequence} starts at {b.mileage_m:.3f} m, "
                             f"expected {expected:.3f} m")
    data = np.concatenate([np.asarray(b.data, dtype=np.float64) for b in blocks], axis=1)
    n = np.array([b.samples for b in blocks], dtype=float)
    speed = float(np.sum(n * np.array([b.speed_mps for b in blocks])) / n.sum())
    return data, tuple(b0.channels), fs, float(b0.mileage_m), speed, np.asarray(b0.wheelset_offsets_m, float)


def has_axle_box_sides(channels: Sequence[str]) -> bool:
    """True when channel names are one sensor per axle box (``wheelset_<i>/<left|right>/...``)."""
    return any(c.split("/")[1:2] in (["left"], ["right"]) for c in channels)


def wheelset_records_of(data: np.ndarray, channels: Sequence[str], n_wheelsets: int, side_channels: bool,
                        model_name: str = "the model") -> np.ndarray:
    """Rows of a stream record as stage 2 reads them, per wheelset in order.

    Parameters
    ----------
    data : ndarray, shape (C, n)
        The blocks' data, m/s^2.
    channels : sequence of str
        Its channel names: ``wheelset_<i>/vertical, wheelset_<i>/lateral`` (one sensor per
        wheelset), or ``wheelset_<i>/<left|right>/<vertical|lateral>`` (one per axle box, left
        first, vertical first).
    n_wheelsets : int
    side_channels : bool
        The model reads the side half-difference too.

    Returns
    -------
    ndarray, shape (2 * n_wheelsets, n), or (3 * n_wheelsets, n) with ``side_channels``
        Per wheelset vertical, lateral (the mean of the two axle boxes when sided) and the
        half difference ``(left - right) / 2`` of the vertical.

    Raises
    ------
    ValueError
        Other channel names, or a side-channel model on a stream with one sensor per wheelset.
    """
    nw = int(n_wheelsets)
    unsided = stream_channels(nw)
    sided = stream_channels(nw, axle_box_sides=True)
    channels = tuple(channels)
    if channels == unsided:
        if side_channels:
            raise ValueError(f"{model_name} reads the axle boxes' side channels; the stream has one sensor per "
                             f"wheelset ({unsided[:2]}...), not one per axle box ({sided[:4]}...)")
        return np.asarray(data, dtype=np.float64)
    if channels != sided:
        raise ValueError(f"block channels must be {unsided} or {sided}; got {channels}")
    x = np.asarray(data, dtype=np.float64).reshape(nw, 2, 2, -1)   # wheelset, side, direction, sample
    centre = x.mean(axis=1)                                         # (nw, 2: vertical, lateral, n)
    rows = [centre[:, 0], centre[:, 1]]
    if side_channels:
        rows.append(0.5 * (x[:, 0, 0] - x[:, 1, 0]))
    return np.stack(rows, axis=1).reshape(len(rows) * nw, -1)


def flat_substitutes(flat_wheelsets: Iterable[int], n_wheelsets: int,
                     wheelsets_per_bogie: int = 2) -> dict[int, int]:
    """Stand-in for each flat wheelset: the nearest healthy one, of the same bogie first.

    Parameters
    ----------
    flat_wheelsets : iterable of int
        Wheelset numbers judged flat, 1-based as in the reports; numbers beyond ``n_wheelsets``
        are ignored (wheelsets the model does not read).
    n_wheelsets : int
        Wheelsets the model reads (1..n_wheelsets).
    wheelsets_per_bogie : int, default 2
        Bogie size: wheelsets ``1-2``, ``3-4``, ... share a bogie.

    Returns
    -------
    dict
        ``{flat: stand_in}`` (1-based); a flat wheelset with no healthy one left is absent.
        Ties in distance go to the same bogie, then to the wheelset ahead.

    Examples
    --------
    >>> flat_substitutes({2}, 4)
    {2: 1}
    >>> flat_substitutes({3, 4}, 4)
    {3: 2, 4: 2}
    """
    nw = int(n_wheelsets)
    if nw < 1:
        raise ValueError(f"n_wheelsets must be >= 1; got {n_wheelsets!r}")
    if int(wheelsets_per_bogie) < 1:
        raise ValueError(f"wheelsets_per_bogie must be >= 1; got {wheelsets_per_bogie!r}")
    flat = {int(w) for w in flat_wheelsets}
    if any(w < 1 for w in flat):
        raise ValueError(f"flat_wheelsets are 1-based wheelset numbers (>= 1); got {sorted(flat)}")
    healthy = [w for w in range(1, nw + 1) if w not in flat]
    bogie = lambda w: (w - 1) // int(wheelsets_per_bogie)  # noqa: E731
    out: dict[int, int] = {}
    for w in sorted(f for f in flat if f <= nw):
        if healthy:
            out[w] = min(healthy, key=lambda h: (bogie(h) != bogie(w), abs(h - w), h > w))
    return out


def shift_samples(shifts_m: Sequence[float], config: DegreeSpanConfig) -> np.ndarray:
    """Start shifts (m) as whole samples of the span grid of ``config`` (int array)."""
    return np.rint(np.asarray(shifts_m, dtype=float) * config.samples / config.span_length_m).astype(int)


def source_model_of(model: DegreeModel, candidates: Sequence[DegreeModel]) -> tuple[DegreeModel | None, str]:
    """The stage-2 model among ``candidates`` that the stage-3 ``model`` was adapted from, and how it was found.

    By the source file's version the stage-3 metadata records (``extra.source_model_version``), else (older
    files) by defect, source vehicle and training manifest (``extra.source_training_manifest_sha256``): a
    stage-2 model trained on the same runs, not necessarily the same weights. Returns ``(None, reason)``
    when none matches.
    """
    ex = model.metadata.extra
    stage2 = [c for c in candidates if c.stage == 2 and c.defect == model.defect
              and c.metadata.vehicle_type == ex.get("source_vehicle_type")]
    version = ex.get("source_model_version")
    if version:
        hit = next((c for c in stage2 if c.version == version), None)
        return (hit, "version") if hit else (None, f"no stage-2 model of version {version} beside it")
    manifest = ex.get("source_training_manifest_sha256")
    hits = [c for c in stage2 if manifest and c.metadata.training_manifest_sha256 == manifest]
    if len(hits) == 1:
        return hits[0], "training manifest"
    return None, (f"{len(hits)} stage-2 {ex.get('source_vehicle_type')} models share its source's training "
                  f"manifest" if hits else f"no stage-2 {ex.get('source_vehicle_type')} model of its source's "
                  f"training manifest {str(manifest)[:12]} beside it")


class DegreeEstimator:
    """Stage-2 / stage-3 model selection and inference for stage-1 spans.

    Parameters
    ----------
    model_paths : iterable of path
        ``stage2_*.pt`` / ``stage3_*.pt`` model files (model_store convention).
    span_before_m : float, optional
        Track ahead of the defect start in the span, m; default: each model's training value
        (metadata ``extra.span.span_before_m``).
    stage2_vehicles : iterable of str, optional
        Vehicle types whose stage-2 models may be used (the vehicles with labelled data); stage-2
        models of other vehicles are ignored, so those vehicles get their stage-3 model. Default:
        all. ``stage2_vehicles=["CRH3"]`` is the paper's case: labels for CRH3 only, CRH2 by MFMM.
    start_shifts_m : mapping of degree key to sequence of float, or sequence of float, optional
        Shifts of the span start (m) whose readings are averaged by a model trained for an
        uncertain start (``start_jitter_m`` > 0; each shift at most that): per degree key, or one
        sequence for every such model. Default :data:`DEFAULT_START_SHIFTS_M`; ``[0]`` reads once.
        Models trained on exact starts always read once.
    flat_stand_in : bool, default False
        Read the wheelsets given as flat from a healthy stand-in (module notes); False reads them
        as they are (the estimate still lists them, ``unreplaced_flat_wheelsets``). Never applied
        to a model trained with wheel flats.
    flat_models : bool, default True
        On a vehicle with a wheelset given as flat, prefer a model trained with wheel flats
        (module notes). False: such models are never used.
    transfer_choices : bool, default True
        Honour a stage-3 model's recorded adapt-or-not choice (``extra.transfer_choice``, written
        by ``railmon train stage3``): where it chose "not transfer", its vehicle is read by the
        source stage-2 model it was adapted from (when that file is among the models). False:
        a vehicle without a stage-2 model of its own always gets its stage-3 model.
    """

    def __init__(self, model_paths: Iterable[str | Path], span_before_m: float | None = None,
                 stage2_vehicles: Iterable[str] | None = None,
                 start_shifts_m: Mapping[str, Sequence[float]] | Sequence[float] | None = None,
                 flat_stand_in: bool = False, flat_models: bool = True, transfer_choices: bool = True) -> None:
        self.models: list[DegreeModel] = []
        for p in model_paths:
            model, meta = load_torch_model(p)
            if not meta.model_kind.startswith(("stage2_degree/", "stage3_degree/")):
                raise ModelFileError(f"{p}: model_kind {meta.model_kind!r} is not a degree model")
            self.models.append(DegreeModel(model, meta, Path(p), file_sha256(Path(p))))
        if not self.models:
            raise ValueError("model_paths must name at least one degree model file")
        self.span_before_m = None if span_before_m is None else float(span_before_m)
        self.flat_stand_in = bool(flat_stand_in)
        self.flat_models = bool(flat_models)
        self.transfer_choices = bool(transfer_choices)
        self._gains: dict[Path, Any] = {}  # model path -> CorrugationGain, parsed on first use
        self.start_shifts_m = self._shift_table(start_shifts_m)
        if stage2_vehicles is not None:
            allowed = {str(v) for v in stage2_vehicles}
            self.models = [m for m in self.models if m.stage != 2 or m.metadata.vehicle_type in allowed]
            if not self.models:
                raise ValueError(f"no model left for stage2_vehicles {sorted(allowed)}")

    @staticmethod
    def _shift_table(shifts: Mapping[str, Sequence[float]] | Sequence[float] | None) -> dict[str, tuple[float, ...]]:
        if shifts is None:
            return {k: tuple(v) for k, v in DEFAULT_START_SHIFTS_M.items()}
        keys = sorted(set(DEFECT_OF_LABEL.values()))
        table = dict(shifts) if isinstance(shifts, Mapping) else {k: shifts for k in keys}
        out: dict[str, tuple[float, ...]] = {}
        for key, values in table.items():
            if key not in keys:
                raise ValueError(f"start_shifts_m: unknown degree key {key!r}; allowed {keys}")
            vals = tuple(float(v) for v in values)
            if not vals or not all(math.isfinite(v) for v in vals):
                raise ValueError(f"start_shifts_m[{key!r}] must be one or more finite shifts in m; got {values!r}")
            out[key] = vals
        return out

    def shifts_of(self, m: DegreeModel) -> tuple[float, ...]:
        """Start shifts (m) whose readings model ``m`` averages: ``(0.0,)`` for a model trained on
        exact starts or a degree key without shifts. ValueError if a shift exceeds the model's
        ``start_jitter_m`` (its inputs have no margin for it)."""
        cfg = self.span_config(m)
        shifts = self.start_shifts_m.get(m.defect, (0.0,)) if cfg.margin_samples else (0.0,)
        if max(abs(s) for s in shifts) > cfg.start_jitter_m + 1e-9:
            raise ValueError(f"start_shifts_m[{m.defect!r}] = {list(shifts)} m: every shift must be within "
                             f"+-{cfg.start_jitter_m:g} m, the start uncertainty {m.path.name} was trained for")
        return shifts

    def stand_ins(self, flat_wheelsets: Iterable[int], n_wheelsets: int,
                  model: DegreeModel | None = None) -> dict[int, int]:
        """``{flat: stand_in}`` (1-based) this estimator reads (:func:`flat_substitutes`; none when
        ``flat_stand_in`` is off or ``model`` was trained with wheel flats)."""
        if not self.flat_stand_in or (model is not None and model.trained_with_wheel_flats):
            return {}
        return flat_substitutes(flat_wheelsets, n_wheelsets)

    @classmethod
    def from_directory(cls, directory: str | Path | None = None, **kwargs: Any) -> "DegreeEstimator":
        """All ``stage2_*.pt`` and ``stage3_*.pt`` of a directory (default: the shipped models)."""
        d = Path(directory) if directory is not None else default_model_dir()
        paths = sorted(d.glob("stage2_*.pt")) + sorted(d.glob("stage3_*.pt"))
        if not paths:
            raise ValueError(f"{d} holds no stage2_*.pt / stage3_*.pt model files")
        return cls(paths, **kwargs)

    @staticmethod
    def defect_key(defect: str) -> str:
        """Degree model key of a stage-1 label or a degree key."""
        key = DEFECT_OF_LABEL.get(defect, defect)
        if key not in DEFECT_OF_LABEL.values():
            raise ValueError(f"defect must be one of {sorted(DEFECT_OF_LABEL) + sorted(DEFECT_OF_LABEL.values())}; "
                             f"got {defect!r}")
        return key

    @staticmethod
    def reads_axle_box_sides(m: DegreeModel) -> bool:
        """True for a model whose inputs carry the axle boxes' side channels (``span.side_channels``)."""
        return bool(m.metadata.extra.get("span", {}).get("side_channels", False))

    def select(self, defect: str, vehicle_type: str, axle_box_sides: bool = False,
               wheel_flat: bool = False) -> tuple[DegreeModel, str, bool]:
        """``(model, stage name, vehicle_mismatch)`` for a defect type on a vehicle type.

        ``axle_box_sides``: the stream has one sensor per axle box. Then a model that reads the side
        channels is preferred over one that does not (within the same stage and vehicle); without
        sides such models are not used. ``wheel_flat``: a wheelset of the running vehicle is judged
        flat. Then a model trained with wheel flats is preferred (within the same stage and
        vehicle, ``flat_models``); otherwise such models are used only where no other is left.
        """
        key = self.defect_key(defect)
        of_type = [m for m in self.models if m.defect == key]
        if not of_type:
            raise ValueError(f"no degree model for defect {key!r}; models: {[m.path.name for m in self.models]}")
        of_type = [m for m in of_type if axle_box_sides or not self.reads_axle_box_sides(m)]
        if not of_type:
            raise ValueError(f"the degree models of {key!r} read the axle boxes' side channels; the stream has "
                             f"one sensor per wheelset")
        use_flat = wheel_flat and self.flat_models
        if not use_flat:
            clean = [m for m in of_type if not m.trained_with_wheel_flats]
            of_type = clean or of_type
        # stable: side models first, then (on a vehicle with a flat) the flat-trained ones
        of_type.sort(key=lambda m: (not self.reads_axle_box_sides(m), not (use_flat and m.trained_with_wheel_flats)))
        for stage, name in ((2, "resnet"), (3, "transfer")):
            for m in of_type:
                if m.stage == stage and m.metadata.vehicle_type == vehicle_type:
                    source = self._declined_for(m, of_type)
                    return (source, "resnet", True) if source is not None else (m, name, False)
        fallback = [m for m in of_type if m.stage == 2] or of_type
        return fallback[0], ("resnet" if fallback[0].stage == 2 else "transfer"), True

    @staticmethod
    def declines_transfer(m: DegreeModel) -> bool:
        """True for a stage-3 model whose recorded adapt-or-not choice is "not transfer"."""
        return m.stage == 3 and (m.metadata.extra.get("transfer_choice") or {}).get("chosen") == "not transfer"

    def _declined_for(self, m: DegreeModel, candidates: Sequence[DegreeModel]) -> DegreeModel | None:
        """The source model to read instead of stage-3 model ``m`` (``transfer_choices``), or None."""
        if not (self.transfer_choices and self.declines_transfer(m)):
            return None
        return source_model_of(m, candidates)[0]

    def transfer_declined_by(self, chosen: DegreeModel, vehicle_type: str) -> str:
        """Version of the stage-3 model of ``vehicle_type`` that handed its reading to ``chosen``, or ""."""
        if chosen.stage != 2 or chosen.metadata.vehicle_type == vehicle_type:
            return ""
        for m in self.models:
            if (m.stage == 3 and m.defect == chosen.defect and m.metadata.vehicle_type == vehicle_type
                    and self._declined_for(m, self.models) is chosen):
                return m.version
        return ""

    @staticmethod
    def _vehicle_of(vehicle_type: str | None, blocks: Sequence[Any]) -> str:
        """The running vehicle type: ``vehicle_type``, else the blocks'."""
        return vehicle_type if vehicle_type is not None else str(getattr(blocks[0], "vehicle_type", ""))

    def choose(self, defect: str, vehicle_type: str, axle_box_sides: bool = False,
               flat_wheelsets: Iterable[int] = ()) -> tuple[DegreeModel, str, bool]:
        """:meth:`select` for a vehicle whose wheelsets ``flat_wheelsets`` (1-based) are judged flat:
        a flat wheelset counts only if the model reads it (its input's first wheelsets)."""
        flat = {int(w) for w in flat_wheelsets}
        if flat:
            m, stage, mismatch = self.select(defect, vehicle_type, axle_box_sides, wheel_flat=True)
            if min(flat) <= int(m.metadata.input_shape[0]):
                return m, stage, mismatch
        return self.select(defect, vehicle_type, axle_box_sides)

    def span_of(self, defect: str, defect_start_m: float, vehicle_type: str,
                axle_box_sides: bool = False, flat_wheelsets: Iterable[int] = ()) -> tuple[float, float]:
        """Track ``(start_m, end_m)`` the chosen model's input is built over; the buffer must cover
        it for all wheelsets. For a model trained for an uncertain start (``start_jitter_m`` > 0)
        this is its span with the margins its training inputs were built with (see :meth:`input_of`)."""
        m, _, _ = self.choose(defect, vehicle_type, axle_box_sides, flat_wheelsets)
        build = self.span_config(m).with_margin()
        start = float(defect_start_m) - build.span_before_m
        return start, start + build.span_length_m

    def span_config(self, m: DegreeModel) -> DegreeSpanConfig:
        """The span configuration model ``m`` was trained with (metadata ``extra.span``), with
        this estimator's ``span_before_m`` when one is given."""
        meta = m.metadata
        cfg = DegreeSpanConfig(**{"span_length_m": float(meta.span_length_m), "samples": int(meta.input_shape[2]),
                                  **meta.extra.get("span", {})})
        if int(cfg.samples) != int(m.metadata.input_shape[2]) or \
                not math.isclose(cfg.span_length_m, float(m.metadata.span_length_m)):
            raise ModelFileError(f"{m.path.name}: span settings ({cfg.samples} samples over {cfg.span_length_m} m) "
                                 f"do not match the input shape {tuple(m.metadata.input_shape)} / span_length_m "
                                 f"{m.metadata.span_length_m}")
        return cfg if self.span_before_m is None else replace(cfg, span_before_m=self.span_before_m)

    def start_jitter_of(self, defect: str, vehicle_type: str, axle_box_sides: bool = False,
                        flat_wheelsets: Iterable[int] = ()) -> float:
        """Start uncertainty (m) the chosen model was trained for (its span's ``start_jitter_m``)."""
        m, _, _ = self.choose(defect, vehicle_type, axle_box_sides, flat_wheelsets)
        return float(m.metadata.extra.get("span", {}).get("start_jitter_m", 0.0))

    def estimate(self, defect: str, defect_start_m: float, blocks: Sequence[Any], reference: Any,
                 reference_speed_mps: float | None = None, vehicle_type: str | None = None,
                 wavelength_m: float | Sequence[float] | None = None,
                 corrugation_length_m: float | None = None,
                 flat_wheelsets: Iterable[int] = ()) -> DegreeEstimate:
        """Degree of the defect that starts at ``defect_start_m`` (track coordinate, m).

        Parameters
        ----------
        defect : str
            Stage-1 defect type (``rail_corrugation`` / ``fastener_looseness`` /
            ``ca_mortar_disengagement``, or the degree keys).
        defect_start_m : float
            Track coordinate of the defect start (stage-1 span start), m.
        blocks : sequence of AccelerationBlock
            Consecutive blocks covering :meth:`span_of` for every wheelset.
        reference : ndarray (n_wheelsets, 2, n_ref) or TrackReference
            Normal-condition vertical / lateral accelerations over :meth:`span_of` (from its
            start), m/s^2, at the stream's rate; with an array give ``reference_speed_mps``.
        vehicle_type : str, optional
            Running vehicle type (default: the blocks' ``vehicle_type``).
        wavelength_m : optional
            Corrugation wavelength from stage 1 (m); estimated from the stream when None.
        corrugation_length_m : float, optional
            Corrugated length used for the wavelength estimate (default: the span after the start).
        flat_wheelsets : iterable of int, optional
            Wheelsets (1-based) judged flat: a model trained with wheel flats is chosen where there
            is one (``flat_models``); otherwise they are read from a healthy stand-in with
            ``flat_stand_in`` (:func:`flat_substitutes`), else as they are. The estimate lists
            them either way.

        Raises
        ------
        ValueError
            Blocks that do not cover the span, a reference of the wrong shape, or a rate the
            model cannot be fed.
        """
        flat = tuple(sorted({int(w) for w in flat_wheelsets}))
        xs, chosen, stage, mismatch, shifts = self.inputs_of(defect, defect_start_m, blocks, reference,
                                                             reference_speed_mps, vehicle_type, wavelength_m,
                                                             corrugation_length_m, flat)
        nw_model = int(chosen.metadata.input_shape[0])
        subs = self.stand_ins(flat, nw_model, chosen)
        meta = chosen.metadata
        prob = torch.softmax(chosen.inference(torch.as_tensor(xs)), dim=1).mean(dim=0).numpy()
        label = int(prob.argmax())
        classes = DegreeClasses.from_dict(meta.class_definitions)
        cfg = self.span_config(chosen)
        return DegreeEstimate(defect=chosen.defect, degree=float(classes.value_of(label)), unit=classes.unit,
                              quantity=classes.quantity, label=label, confidence=float(prob[label]),
                              stage=stage, model_version=chosen.version, model_vehicle_type=meta.vehicle_type,
                              vehicle_mismatch=mismatch, span_start_m=float(defect_start_m) - cfg.span_before_m,
                              span_length_m=float(cfg.span_length_m), start_shifts_m=shifts,
                              substituted_wheelsets=tuple(sorted(subs.items())),
                              unreplaced_flat_wheelsets=tuple(w for w in flat if w <= nw_model and w not in subs),
                              flat_model=chosen.trained_with_wheel_flats,
                              transfer_declined_by=self.transfer_declined_by(chosen, self._vehicle_of(vehicle_type, blocks)))

    def input_of(self, defect: str, defect_start_m: float, blocks: Sequence[Any], reference: Any,
                 reference_speed_mps: float | None = None, vehicle_type: str | None = None,
                 wavelength_m: float | Sequence[float] | None = None,
                 corrugation_length_m: float | None = None,
                 flat_wheelsets: Iterable[int] = ()) -> tuple[np.ndarray, DegreeModel, str, bool]:
        """The input the chosen model reads from the start it is given: ``(x, model, stage name,
        vehicle_mismatch)``, ``x`` of shape ``(n_wheelsets, 5, L)`` float32 (parameters as :meth:`estimate`).

        The input is built exactly as the model's training inputs were. A model trained for an
        uncertain start (``start_jitter_m`` > 0) learnt from inputs built over its span plus
        margins of ``start_jitter_m`` on each side and then cut to the span
        (:class:`~rail_detect.degree_data.DegreeData`); the band-limited resampling to the
        distance grid depends on the length of the record it resamples, so the span is built
        with the same margins and cut at its centre here too (the buffer must hold the margins,
        :meth:`span_of`).
        """
        x, chosen, stage, mismatch, cfg = self._built_input(defect, defect_start_m, blocks, reference,
                                                            reference_speed_mps, vehicle_type, wavelength_m,
                                                            corrugation_length_m, flat_wheelsets)
        return self._cut(x, cfg, [0])[0], chosen, stage, mismatch

    def inputs_of(self, defect: str, defect_start_m: float, blocks: Sequence[Any], reference: Any,
                  reference_speed_mps: float | None = None, vehicle_type: str | None = None,
                  wavelength_m: float | Sequence[float] | None = None, corrugation_length_m: float | None = None,
                  flat_wheelsets: Iterable[int] = ()) -> tuple[np.ndarray, DegreeModel, str, bool, tuple[float, ...]]:
        """The inputs whose readings :meth:`estimate` averages: ``(xs, model, stage name,
        vehicle_mismatch, shifts)``, ``xs`` of shape ``(len(shifts), n_wheelsets, 5, L)``, one
        input per start shift (m, :meth:`shifts_of`), each cut from the one build of :meth:`input_of`
        (the shifts lie within its margins) and normalised as a training crop is."""
        x, chosen, stage, mismatch, cfg = self._built_input(defect, defect_start_m, blocks, reference,
                                                            reference_speed_mps, vehicle_type, wavelength_m,
                                                            corrugation_length_m, flat_wheelsets)
        shifts = self.shifts_of(chosen)
        return self._cut(x, cfg, shift_samples(shifts, cfg)), chosen, stage, mismatch, shifts

    @staticmethod
    def _cut(x: np.ndarray, cfg: DegreeSpanConfig, shifts: Any) -> np.ndarray:
        """Crops ``(len(shifts), nw, 5, samples)`` of an input built with ``cfg``'s margins, each
        starting ``shifts`` samples after the centred one (as ``DegreeData.crops``)."""
        margin, n = cfg.margin_samples, int(cfg.samples)
        if not margin:
            return np.ascontiguousarray(x[None], dtype=np.float32)
        xs = np.stack([x[..., margin + k:margin + k + n] for k in np.asarray(shifts, dtype=int)])
        xs = np.ascontiguousarray(xs, dtype=np.float32)
        if cfg.reference_rms_normalise:
            normalise_reference_rms(xs)  # as DegreeData.crops: each cut by its own reference RMS
        return xs

    def _built_input(self, defect: str, defect_start_m: float, blocks: Sequence[Any], reference: Any,
                     reference_speed_mps: float | None, vehicle_type: str | None,
                     wavelength_m: float | Sequence[float] | None, corrugation_length_m: float | None,
                     flat_wheelsets: Iterable[int] = ()) -> tuple[np.ndarray, DegreeModel, str, bool, DegreeSpanConfig]:
        """The chosen model's input over its span and margins, transformed as in training."""
        vt = self._vehicle_of(vehicle_type, blocks)
        flat_wheelsets = tuple(flat_wheelsets)
        chosen, stage, mismatch = self.choose(defect, vt, has_axle_box_sides(blocks[0].channels), flat_wheelsets)
        meta = chosen.metadata
        cfg = self.span_config(chosen)
        build = cfg.with_margin()
        span_len = float(build.span_length_m)
        start = float(defect_start_m) - build.span_before_m
        nw_model = int(meta.input_shape[0])
        data, channels, fs, mil0, speed, offsets = concatenate_blocks(
            self._blocks_for(blocks, start, span_len, nw_model))
        nw = offsets.size
        if nw < nw_model:
            raise ValueError(f"the stream has {nw} wheelsets; model {chosen.path.name} needs {nw_model}")
        data = wheelset_records_of(data, channels, nw, cfg.side_channels, chosen.path.name)
        end_needed = start + span_len + offsets[nw_model - 1]
        covered = mil0 + speed * data.shape[1] / fs
        if start + offsets[0] < mil0 - 1e-9 or covered < end_needed - 1e-6:
            raise ValueError(f"blocks cover reference-point mileage {mil0:.2f}..{covered:.2f} m; the span "
                             f"{start:.2f}..{start + span_len:.2f} m needs {start + offsets[0]:.2f}..{end_needed:.2f} m")
        model_fs = float(meta.sampling_rate_hz)
        meas, fs_used = decimate_record(data, fs, model_fs)
        rec = wheelset_span_records(meas, fs_used, speed, mil0, offsets, start, span_len)[:nw_model]
        ref, v_ref = self._reference(reference, reference_speed_mps, start, span_len, fs, model_fs, nw_model,
                                     cfg.side_channels)
        lam: Any = None
        if chosen.defect == "corrugation":
            if wavelength_m is not None:
                lam = wavelength_m
            else:
                after = span_len - build.span_before_m
                length = min(corrugation_length_m or after, after)
                corr = wheelset_span_records(meas, fs_used, speed, mil0, offsets, float(defect_start_m), length)
                lam = np.array([estimate_wavelength_m(corr[w, 0], fs_used, speed, cfg.wavelength_trials,
                                                      method=cfg.wavelength_method) for w in range(nw_model)])
        subs = self.stand_ins(flat_wheelsets, nw_model, chosen)
        if subs:  # module notes, "A flat wheel on the running vehicle"
            rec, ref = rec.copy(), ref.copy()
            if lam is not None:
                lam = np.broadcast_to(np.asarray(lam, dtype=float), (nw_model,)).copy()
            for flat, stand_in in subs.items():
                rec[flat - 1], ref[flat - 1] = rec[stand_in - 1], ref[stand_in - 1]
                if lam is not None:
                    lam[flat - 1] = lam[stand_in - 1]
        x = build_degree_input(rec, ref, fs_used, speed, lam, span_len, int(build.samples),
                               cfg.alignment, reference_speed_mps=v_ref)
        gain = self.gain_of(chosen) if cfg.gain_normalise else None
        x = transform_input(x, build, gain=gain, speed_mps=speed,
                            wavelength_m=None if lam is None else np.broadcast_to(np.asarray(lam, float), (nw_model,)))
        return x, chosen, stage, mismatch, cfg

    def corrugation_gains(self) -> dict[str, Any]:
        """Vehicle type -> CorrugationGain carried by the corrugation models (stage 2 first, then
        the target vehicles of stage 3); the stage-1 detector reads depth with these."""
        out: dict[str, Any] = {}
        for stage in (2, 3):
            for m in self.models:
                if (m.stage == stage and m.defect == "corrugation" and m.metadata.vehicle_type not in out
                        and "corrugation_gain" in m.metadata.extra):
                    out[m.metadata.vehicle_type] = self.gain_of(m)
        return out

    def gain_of(self, m: DegreeModel) -> Any:
        """The corrugation gain a gain-normalised model's inputs need (parsed once per model)."""
        if m.path not in self._gains:
            from .corrugation_gain import CorrugationGain

            if "corrugation_gain" not in m.metadata.extra:
                raise ModelFileError(f"{m.path.name}: gain-normalised model without extra.corrugation_gain")
            self._gains[m.path] = CorrugationGain.from_dict(m.metadata.extra["corrugation_gain"])
        return self._gains[m.path]

    @staticmethod
    def _blocks_for(blocks: Sequence[Any], start: float, span_len: float, nw: int,
                    margin_m: float = 2.0) -> Sequence[Any]:
        """The consecutive blocks that hold the span for the first ``nw`` wheelsets, plus a margin.

        A long stream buffer (the node keeps ~1.5 km) is not concatenated and filtered as a whole.
        """
        if len(blocks) < 2:
            return blocks
        offsets = np.asarray(blocks[0].wheelset_offsets_m, dtype=float)
        lo = start + offsets[0] - margin_m
        hi = start + span_len + offsets[min(nw, offsets.size) - 1] + margin_m
        ends = [b.mileage_m + b.speed_mps * b.samples / b.sample_rate_hz for b in blocks]
        first = next((k for k, e in enumerate(ends) if e > lo), len(blocks) - 1)
        first = max(0, first - 1)
        last = next((k for k, e in enumerate(ends) if e >= hi), len(blocks) - 1)
        last = min(len(blocks) - 1, last + 1)
        return list(blocks)[first:last + 1]

    @staticmethod
    def _reference(reference: Any, reference_speed_mps: float | None, start: float, span_len: float,
                   fs: float, model_fs: float, nw: int, sides: bool = False) -> tuple[np.ndarray, float]:
        c = 3 if sides else 2
        if hasattr(reference, "signals") and hasattr(reference, "fs_hz"):
            if sides and not getattr(reference, "has_side_difference", False):
                raise ValueError("the model reads the axle boxes' side channels; the reference has none (build it "
                                 "from a reference run with one sensor per axle box)")
            segs = [np.vstack(reference.signals(w, start, start + span_len)
                              + ((reference.side_difference(w, start, start + span_len),) if sides else ()))
                    for w in range(nw)]
            n = min(s.shape[1] for s in segs)
            if n < 2:
                raise ValueError(f"the reference does not cover the span {start:.2f}..{start + span_len:.2f} m")
            ref = np.stack([s[:, :n] for s in segs])
            ref_fs = float(reference.fs_hz)
            v_ref = reference_speed_mps or span_len * ref_fs / n
        else:
            ref = np.asarray(reference, dtype=np.float64)
            if ref.ndim != 3 or ref.shape[0] < nw or ref.shape[1] != c:
                raise ValueError(f"reference must have shape (n_wheelsets>={nw}, {c}, n_samples)"
                                 + (" (vertical, lateral, side half-difference)" if sides else "")
                                 + f"; got {ref.shape}")
            if reference_speed_mps is None:
                raise ValueError("reference_speed_mps is required with a reference array")
            ref, ref_fs, v_ref = ref[:nw], fs, float(reference_speed_mps)
        ref, _ = decimate_record(ref, ref_fs, model_fs)
        return ref, float(v_ref)
