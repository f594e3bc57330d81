"""Model files with metadata, shared by the stage-1 (scikit-learn) and stage-2/3 (torch) models.

Convention (``FORMAT_VERSION = 1``)
-----------------------------------
torch models, one file (``*.pt``)
    ``torch.save`` of a dict holding only weights-only-safe content::

        {"format": "railmon-model", "format_version": 1,
         "metadata": "<JSON text of ModelMetadata>", "state_dict": {name: Tensor}}

    It is read with ``torch.load(weights_only=True)``, so loading never runs pickled code. The
    network is rebuilt from ``metadata.architecture = {"name": ..., "kwargs": {...}}``, where the
    name must be one of :data:`TORCH_ARCHITECTURES` (an allow-list, not an import path).
scikit-learn estimators, two files
    ``MODEL.joblib`` (``joblib.dump`` of the estimator) and the sidecar ``MODEL.joblib.meta.json``
    (the metadata plus ``payload_sha256``, the SHA-256 of the joblib file). The estimator file is
    only unpickled after its hash matches the sidecar. Unpickling runs code: load only model files
    you produced or trust.

Every load checks the format marker and version and, when asked, the model kind, input shape,
feature names and sampling rate, raising :class:`ModelFileError` (a ``ValueError``) that names
what differs. :func:`read_metadata` reads the metadata of either kind without loading a model.
"""

from __future__ import annotations

import dataclasses
import datetime as _dt
import hashlib
import importlib
import json
import math
import platform
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping, Sequence

__all__ = [
    "FORMAT_VERSION",
    "FORMAT_MARKER",
    "TORCH_ARCHITECTURES",
    "ModelFileError",
    "file_sha256",
    "model_version",
    "ModelMetadata",
    "library_versions",
    "manifest_hash",
    "utc_now_iso",
    "save_torch_model",
    "load_torch_model",
    "save_sklearn_model",
    "load_sklearn_model",
    "read_metadata",
    "sidecar_path",
    "degree_model_metadata",
]

FORMAT_VERSION = 1
FORMAT_MARKER = "railmon-model"

#: Architectures a torch model file may name: name -> "module:attribute".
TORCH_ARCHITECTURES: dict[str, str] = {
    "MultiWheelsetResNet1d": "rail_detect.resnet1d:MultiWheelsetResNet1d",
    "PlainCNN1d": "rail_detect.sequence_baselines:PlainCNN1d",
    "PlainResNet1d": "rail_detect.sequence_baselines:PlainResNet1d",
    "RecurrentBaseline": "rail_detect.sequence_baselines:RecurrentBaseline",
    "SeedEnsemble": "rail_detect.ensemble:SeedEnsemble",
}


class ModelFileError(ValueError):
    """A model file is missing, corrupt, of another format version, or does not fit the use."""


@dataclass
class ModelMetadata:
    """What a model file says about itself.

    Attributes
    ----------
    model_kind : str
        What the model does, e.g. ``"stage2_degree/corrugation"``, ``"stage3_degree/ca_void"``,
        ``"stage1_svm/classifier1"``. Loads can require a kind.
    class_definitions : dict
        Label meaning, e.g. ``DegreeClasses.to_dict()`` or ``{"labels": [...]}``.
    feature_names : list of str
        Input feature / channel names in order (e.g. ``degree_input.DEGREE_CHANNELS``).
    input_shape : list of int
        Shape of one input sample (e.g. ``[4, 5, 2048]`` or ``[n_features]``).
    sampling_rate_hz : float or None
        Sampling rate of the signals the model was trained on, Hz.
    span_length_m : float or None
        Length of track per input, m (stage 2/3).
    vehicle_type : str
        Vehicle type trained on (the target vehicle for an adapted stage-3 model).
    training_manifest_sha256 : str
        :func:`manifest_hash` of the training data manifest.
    trained_at : str
        ISO 8601 UTC time of training.
    metrics : dict
        Evaluation figures (e.g. ``{"val_accuracy": 0.99}``).
    architecture : dict
        torch only: ``{"name": <TORCH_ARCHITECTURES key>, "kwargs": {...}}``.
    library_versions : dict
        Versions of python, numpy, torch, scikit-learn ... at training time.
    extra : dict
        Anything else (alignment mode, source vehicle of a transfer, loss weights ...).
    format_version : int
    """

    model_kind: str
    class_definitions: dict[str, Any]
    feature_names: list[str]
    input_shape: list[int]
    sampling_rate_hz: float | None = None
    span_length_m: float | None = None
    vehicle_type: str = ""
    training_manifest_sha256: str = ""
    trained_at: str = ""
    metrics: dict[str, Any] = field(default_factory=dict)
    architecture: dict[str, Any] = field(default_factory=dict)
    library_versions: dict[str, str] = field(default_factory=dict)
    extra: dict[str, Any] = field(default_factory=dict)
    format_version: int = FORMAT_VERSION

    def __post_init__(self) -> None:
        if not isinstance(self.model_kind, str) or not self.model_kind:
            raise ValueError("model_kind must be a non-empty string")
        self.feature_names = [str(f) for f in self.feature_names]
        self.input_shape = [int(s) for s in self.input_shape]
        if any(s < 1 for s in self.input_shape):
            raise ValueError(f"input_shape entries must be >= 1; got {self.input_shape}")
        if not self.trained_at:
            self.trained_at = utc_now_iso()
        if not self.library_versions:
            self.library_versions = library_versions()

    def to_json(self) -> str:
        """Canonical JSON text (sorted keys); fails on values JSON cannot hold."""
        return json.dumps(dataclasses.asdict(self), sort_keys=True, indent=1, allow_nan=True,
                          default=_json_default)

    @classmethod
    def from_json(cls, text: str | Mapping[str, Any]) -> "ModelMetadata":
        """Parse metadata; ModelFileError when fields are missing or unknown."""
        try:
            d = json.loads(text) if isinstance(text, str) else dict(text)
        except json.JSONDecodeError as exc:
            raise ModelFileError(f"model metadata is not valid JSON: {exc}") from None
        names = {f.name for f in dataclasses.fields(cls)}
        missing = [f.name for f in dataclasses.fields(cls)
                   if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING
                   and f.name not in d]
        unknown = sorted(set(d) - names)
        if missing or unknown:
            raise ModelFileError(f"model metadata has missing fields {missing} / unknown fields {unknown}")
        return cls(**d)


def _json_default(obj: Any) -> Any:
    # numpy scalars and arrays (metrics, shapes) -> plain Python
    if hasattr(obj, "tolist"):
        return obj.tolist()
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(f"metadata value {obj!r} of type {type(obj).__name__} is not JSON-serialisable")


def utc_now_iso() -> str:
    """Current UTC time, ISO 8601 with seconds, e.g. ``2026-12-12T18:00:00+00:00``."""
    return _dt.datetime.now(_dt.timezone.utc).replace(microsecond=0).isoformat()


def library_versions() -> dict[str, str]:
    """Versions of python and of the installed scientific distributions (missing ones omitted).

    Read from the installed package metadata, so nothing (e.g. torch) is imported.
    """
    from importlib import metadata as _md

    out = {"python": platform.python_version()}
    for dist in ("numpy", "scipy", "scikit-learn", "torch", "joblib", "rail_detect"):
        try:
            out[dist] = _md.version(dist)
        except _md.PackageNotFoundError:
            continue
    return out


def manifest_hash(manifest: Mapping[str, Any] | Sequence[Any] | str | Path | bytes) -> str:
    """SHA-256 (hex) of a training data manifest.

    A mapping or sequence is hashed as canonical JSON (sorted keys, no whitespace); a path to an
    existing file is hashed by its bytes; bytes are hashed as they are.
    """
    if isinstance(manifest, bytes):
        data = manifest
    elif isinstance(manifest, (str, Path)) and Path(manifest).is_file():
        data = Path(manifest).read_bytes()
    elif isinstance(manifest, (Mapping, list, tuple)):
        data = json.dumps(manifest, sort_keys=True, separators=(",", ":"), default=str).encode()
    else:
        raise TypeError("manifest must be a mapping, a sequence, bytes or the path of an existing file")
    return hashlib.sha256(data).hexdigest()


def _check_expectations(meta: ModelMetadata, path: Path, expected_kind: str | None,
                        expected_input_shape: Sequence[int] | None,
                        expected_feature_names: Sequence[str] | None,
                        expected_sampling_rate_hz: float | None) -> None:
    if meta.format_version != FORMAT_VERSION:
        raise ModelFileError(f"{path}: format_version {meta.format_version} is not supported "
                             f"(this code reads {FORMAT_VERSION}); retrain or convert the model")
    if expected_kind is not None and meta.model_kind != expected_kind:
        raise ModelFileError(f"{path}: model_kind is {meta.model_kind!r}, expected {expected_kind!r}")
    if expected_input_shape is not None and list(meta.input_shape) != [int(s) for s in expected_input_shape]:
        raise ModelFileError(f"{path}: input_shape is {meta.input_shape}, expected {list(expected_input_shape)}")
    if expected_feature_names is not None and meta.feature_names != list(expected_feature_names):
        raise ModelFileError(f"{path}: feature_names {meta.feature_names} differ from the expected "
                             f"{list(expected_feature_names)}")
    if expected_sampling_rate_hz is not None and (
            meta.sampling_rate_hz is None
            or not math.isclose(meta.sampling_rate_hz, expected_sampling_rate_hz, rel_tol=1e-9)):
        raise ModelFileError(f"{path}: sampling_rate_hz is {meta.sampling_rate_hz}, expected "
                             f"{expected_sampling_rate_hz}")


def _architecture_class(name: str) -> Any:
    if name not in TORCH_ARCHITECTURES:
        raise ModelFileError(f"architecture {name!r} is not one of {sorted(TORCH_ARCHITECTURES)}")
    mod, attr = TORCH_ARCHITECTURES[name].split(":")
    return getattr(importlib.import_module(mod), attr)


def save_torch_model(path: str | Path, model: Any, metadata: ModelMetadata) -> Path:
    """Write a torch model and its metadata to one file (see module notes).

    ``metadata.architecture`` is filled from the model when empty (class name + ``model.config``).
    """
    import torch

    p = Path(path)
    if not metadata.architecture:
        name = type(model).__name__
        if name not in TORCH_ARCHITECTURES or not hasattr(model, "config"):
            raise ValueError(f"model class {name} is not in TORCH_ARCHITECTURES or has no .config")
        metadata = dataclasses.replace(metadata, architecture={"name": name, "kwargs": dict(model.config)})
    payload = {
        "format": FORMAT_MARKER,
        "format_version": FORMAT_VERSION,
        "metadata": metadata.to_json(),
        "state_dict": {k: v.detach().cpu() for k, v in model.state_dict().items()},
    }
    p.parent.mkdir(parents=True, exist_ok=True)
    tmp = p.with_name(p.name + ".tmp")
    torch.save(payload, tmp)
    tmp.replace(p)
    return p


def _load_torch_payload(p: Path) -> dict[str, Any]:
    import torch

    if not p.is_file():
        raise ModelFileError(f"model file {p} does not exist")
    try:
        payload = torch.load(p, map_location="cpu", weights_only=True)
    except Exception as exc:  # corrupt file, pickle with code, not a torch file
        raise ModelFileError(f"{p} is not a railmon torch model file: {exc}") from None
    if not isinstance(payload, dict) or payload.get("format") != FORMAT_MARKER:
        raise ModelFileError(f"{p} is not a railmon model file (no '{FORMAT_MARKER}' marker)")
    if payload.get("format_version") != FORMAT_VERSION:
        raise ModelFileError(f"{p}: format_version {payload.get('format_version')} is not supported "
                             f"(this code reads {FORMAT_VERSION})")
    return payload


def load_torch_model(
    path: str | Path,
    expected_kind: str | None = None,
    expected_input_shape: Sequence[int] | None = None,
    expected_feature_names: Sequence[str] | None = None,
    expected_sampling_rate_hz: float | None = None,
) -> tuple[Any, ModelMetadata]:
    """Rebuild a torch model from a file; returns ``(model in eval mode on the CPU, metadata)``.

    Raises
    ------
    ModelFileError
        Missing or corrupt file, foreign format or version, unknown architecture, weights that
        do not fit the architecture, or a mismatch with one of the ``expected_*`` arguments.
    """
    p = Path(path)
    payload = _load_torch_payload(p)
    meta = ModelMetadata.from_json(payload["metadata"])
    _check_expectations(meta, p, expected_kind, expected_input_shape, expected_feature_names,
                        expected_sampling_rate_hz)
    arch = meta.architecture or {}
    cls = _architecture_class(str(arch.get("name")))
    try:
        model = cls(**arch.get("kwargs", {}))
        model.load_state_dict(payload["state_dict"], strict=True)
    except (TypeError, RuntimeError, ValueError) as exc:
        raise ModelFileError(f"{p}: weights do not fit architecture {arch.get('name')}: {exc}") from None
    return model.eval(), meta


def sidecar_path(path: str | Path) -> Path:
    """Metadata sidecar of a scikit-learn model file: ``<path>.meta.json``."""
    p = Path(path)
    return p.with_name(p.name + ".meta.json")


def file_sha256(p: Path) -> str:
    """SHA-256 of a file's bytes, hex (read in 1 MiB chunks)."""
    h = hashlib.sha256()
    with p.open("rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def model_version(path: str | Path, training_manifest_sha256: str, sha256: str | None = None) -> str:
    """A model file's version as reports and DefectReports name it: ``<stem>@<manifest[:12]>.<file[:8]>``.

    ``sha256``: the file's :func:`file_sha256` (read from ``path`` when not given).
    """
    p = Path(path)
    digest = sha256 if sha256 is not None else file_sha256(p)
    return f"{p.stem}@{training_manifest_sha256[:12]}.{digest[:8]}"


def save_sklearn_model(path: str | Path, estimator: Any, metadata: ModelMetadata) -> Path:
    """Write a scikit-learn estimator (joblib) and its JSON metadata sidecar; returns the model path."""
    import joblib

    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    joblib.dump(estimator, p)
    side = json.loads(metadata.to_json())
    side.update(format=FORMAT_MARKER, payload_sha256=file_sha256(p),
                estimator_class=f"{type(estimator).__module__}.{type(estimator).__qualname__}")
    sidecar_path(p).write_text(json.dumps(side, sort_keys=True, indent=1))
    return p


def _read_sidecar(p: Path) -> tuple[ModelMetadata, dict[str, Any]]:
    sp = sidecar_path(p)
    if not sp.is_file():
        raise ModelFileError(f"metadata sidecar {sp} of model {p} does not exist")
    try:
        side = json.loads(sp.read_text())
    except json.JSONDecodeError as exc:
        raise ModelFileError(f"{sp} is not valid JSON: {exc}") from None
    if side.get("format") != FORMAT_MARKER:
        raise ModelFileError(f"{sp} is not a railmon model sidecar (no '{FORMAT_MARKER}' marker)")
    if side.get("format_version") != FORMAT_VERSION:
        raise ModelFileError(f"{sp}: format_version {side.get('format_version')} is not supported "
                             f"(this code reads {FORMAT_VERSION})")
    extra = {k: side.pop(k) for k in ("format", "payload_sha256", "estimator_class") if k in side}
    return ModelMetadata.from_json(side), extra


def load_sklearn_model(
    path: str | Path,
    expected_kind: str | None = None,
    expected_input_shape: Sequence[int] | None = None,
    expected_feature_names: Sequence[str] | None = None,
    expected_sampling_rate_hz: float | None = None,
) -> tuple[Any, ModelMetadata]:
    """Load a scikit-learn model written by :func:`save_sklearn_model`; returns ``(estimator, metadata)``.

    The joblib file is unpickled only after its SHA-256 matches the sidecar's ``payload_sha256``.
    """
    import joblib

    p = Path(path)
    if not p.is_file():
        raise ModelFileError(f"model file {p} does not exist")
    meta, extra = _read_sidecar(p)
    _check_expectations(meta, p, expected_kind, expected_input_shape, expected_feature_names,
                        expected_sampling_rate_hz)
    if extra.get("payload_sha256") != file_sha256(p):
        raise ModelFileError(f"{p} does not match its metadata sidecar (SHA-256 differs): "
                             "the model file was replaced or corrupted")
    return joblib.load(p), meta


def read_metadata(path: str | Path) -> ModelMetadata:
    """Metadata of a torch model file or of a scikit-learn model (via its sidecar)."""
    p = Path(path)
    if sidecar_path(p).is_file():
        return _read_sidecar(p)[0]
    return ModelMetadata.from_json(_load_torch_payload(p)["metadata"])


def degree_model_metadata(
    defect: str,
    *,
    stage: int,
    input_shape: Sequence[int],
    sampling_rate_hz: float,
    span_length_m: float,
    vehicle_type: str,
    manifest: Mapping[str, Any] | Sequence[Any] | str | Path | bytes,
    metrics: Mapping[str, Any] | None = None,
    extra: Mapping[str, Any] | None = None,
) -> ModelMetadata:
    """Metadata of a stage-2 (``stage=2``) or stage-3 adapted (``stage=3``) degree model.

    ``model_kind`` is ``"stage{stage}_degree/{defect}"``; the class table comes from
    :mod:`rail_detect.degree_classes` and the channel names from ``degree_input.DEGREE_CHANNELS``.
    For a stage-3 model ``vehicle_type`` is the target vehicle; put the source vehicle and the
    loss weights in ``extra`` (e.g. ``{"source_vehicle_type": "CRH3", "k": [1, 1, 1]}``).
    """
    from .degree_classes import degree_classes
    from .degree_input import DEGREE_CHANNELS, SIDE_DEGREE_CHANNELS

    if stage not in (2, 3):
        raise ValueError(f"stage must be 2 or 3; got {stage!r}")
    shape = [int(s) for s in input_shape]
    allowed = (len(DEGREE_CHANNELS), len(SIDE_DEGREE_CHANNELS))
    if len(shape) != 3 or shape[1] not in allowed:
        raise ValueError(f"input_shape must be (n_wheelsets, C, L) with C in {allowed} (without / with "
                         f"axle-box side channels); got {tuple(shape)}")
    channels = SIDE_DEGREE_CHANNELS if shape[1] == len(SIDE_DEGREE_CHANNELS) else DEGREE_CHANNELS
    return ModelMetadata(
        model_kind=f"stage{stage}_degree/{defect}",
        class_definitions=degree_classes(defect).to_dict(),
        feature_names=list(channels),
        input_shape=shape,
        sampling_rate_hz=float(sampling_rate_hz),
        span_length_m=float(span_length_m),
        vehicle_type=str(vehicle_type),
        training_manifest_sha256=manifest_hash(manifest),
        metrics=dict(metrics or {}),
        extra=dict(extra or {}),
    )
