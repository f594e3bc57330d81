"""Stage-2 / stage-3 training and the evaluation experiments of seed 000 Tables 11-14, Fig. 14.

Building blocks
---------------
* :class:`DegreeTrainSettings` - network size and schedule (the shipped models: width 16).
* :func:`train_degree` - stage 2 on :class:`~rail_detect.degree_data.DegreeData` (the proposed
  network, a Table-13 baseline, or the one-wheelset ablation), with early stopping on a
  stratified validation split of the training runs and checkpoints.
* :func:`transfer_degree` - stage 3 (Table 14 methods ``none``, ``mmd``, ``coral``, ``mom``,
  ``mfmm``) from a labelled source to an unlabelled target vehicle.
* :func:`classification_metrics` - accuracy, confusion matrix, macro / micro precision and recall.
* :func:`stage2_metadata`, :func:`stage3_metadata` - model-file metadata (model_store convention).
* :func:`svm_degree_baseline` - the feature-vector SVM row of Table 11 (FEA1 for corrugation,
  FEA2 for the support defects, computed on wheelset 1's time record of the span).

Experiments
-----------
:func:`run_degree_experiments` runs what the report needs on a dataset with both vehicles, with
a held-out test set of whole speeds (and so their irregularity seeds): nothing of the test runs
is used for training, validation, early stopping or choosing settings. Transfer uses the
target vehicle's *training* runs without labels for adaptation and its held-out runs for the
accuracy.
"""

from __future__ import annotations

import math
import os
import time
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any, Iterable, Iterator, Sequence

import numpy as np
import torch
from torch import nn

from .degree_classes import degree_classes
from .degree_input import N_DEGREE_CHANNELS
from .degree_data import (LABEL_OF_DEFECT, DegreeData, DegreeSpanConfig, build_degree_data, dataset_dirs,
                          defect_place_targets, held_out_split, runs_of, wheel_flat_runs)
from .degree_training import (adapt_batchnorm, adaptation_features, fit_degree_model, fit_transfer, predict_labels,
                              pseudo_labels)
from .ensemble import SeedEnsemble, ensemble_members
from .model_store import ModelMetadata, degree_model_metadata
from .resnet1d import MultiWheelsetResNet1d
from .sequence_baselines import make_baseline

__all__ = [
    "ARCHITECTURES",
    "TRANSFER_METHODS",
    "DegreeTrainSettings",
    "classification_metrics",
    "build_model",
    "train_degree",
    "evaluate_degree",
    "transfer_degree",
    "transfer_choice",
    "ensemble_history",
    "best_epoch_and_val_accuracy",
    "stage2_metadata",
    "stage3_metadata",
    "with_wheel_flat_runs",
    "svm_features",
    "svm_degree_baseline",
    "merge_results",
    "run_degree_experiments",
]

#: Fewest labelled source runs and unlabelled target runs :func:`transfer_choice` estimates from by
#: default: on 10 source runs of a generated pair it preferred, at C = 1, the model that read the
#: target worse (tests/rail_detect/test_degree_pipeline.py); the shipped pairs have 160-252.
MIN_CHOICE_RUNS = 50
#: Regularisations of the domain classifier :func:`transfer_choice` reads at (scikit-learn's ``C``).
CHOICE_C = (0.1, 1.0, 10.0)
#: Table-13 models: the proposed network and the four comparison models.
ARCHITECTURES = ("proposed", "cnn", "resnet", "rnn", "lstm")
#: Table-14 methods -> (k1 MMD, k2 CORAL, k3 MOM); "none" evaluates the source model as is.
TRANSFER_METHODS: dict[str, tuple[float, float, float] | None] = {
    "none": None,
    "mmd": (1.0, 0.0, 0.0),
    "coral": (0.0, 1.0, 0.0),
    "mom": (0.0, 0.0, 1.0),
    "mfmm": (1.0, 1.0, 1.0),
}


@dataclass(frozen=True)
class DegreeTrainSettings:
    """Network size and training schedule of stage 2 and stage 3.

    Attributes
    ----------
    width, layers, fc_dims, dropout, feature_activation : network (MultiWheelsetResNet1d / baselines)
    head_positions : int
        Positions kept by the final pool of the convolutional networks (1: global average
        pooling). A count or a length needs where along the span the response lies: with 16,
        the CRH3 fastener model went from 68 to 98 % held out.
    epochs, batch_size, lr, weight_decay, patience, val_fraction : stage-2 schedule
    select_on : {"val_loss", "val_accuracy"}
        What picks the best epoch of stage 2 (:func:`~rail_detect.degree_training.fit_degree_model`).
    offset_weight : float, default 0.0
        Stage 2 on inputs with start-jitter margins: weight of the auxiliary start-shift
        regression (:func:`~rail_detect.degree_training.fit_degree_model`); the model is the
        classifier alone either way. 0: cross-entropy only.
    place_weight : float, default 0.0
        Stage 2: weight of the auxiliary regression of where each defect starts against the slab
        joints and fasteners (:func:`~rail_detect.degree_data.defect_place_targets`, read from the
        training runs); the model is the classifier alone either way. 0: none.
    ordinal_sigma : float, default 0.0
        Stage 2: train on soft ordinal labels of this width in classes
        (:func:`~rail_detect.degree_training.ordinal_soft_labels`); 0: one-hot labels. Stage 3's
        source cross-entropy stays one-hot.
    transfer_epochs, transfer_lr : stage-3 schedule
    k_scale : tuple of 3 floats
        Multipliers applied to a method's (k1, k2, k3) (MFMM weights = k_scale).
    target_batchnorm : bool
        Stage 3: re-estimate BatchNorm statistics on the unlabelled target runs after training.
    transfer_redraw : bool, default False
        Stage 3 on inputs with start-jitter margins: cut every source and target run at a start
        drawn afresh every step, as stage 2 trains (``fit_transfer(crop_length=...)``). False:
        each run is cut once, at a start drawn before training.
    pseudo_threshold : float or None, default None
        Stage 3 self-training: a teacher (:func:`transfer_degree`'s ``teacher``, else the source
        model) reads every unlabelled target run at its exact start, and the runs whose top class
        probability is at least this get that class as a pseudo-label, learnt with weight
        ``pseudo_weight`` beside the Eq.-26 objective (``fit_transfer(yt_pseudo=...)``). None: off.
    pseudo_weight : float, default 1.0
    seed : int
    ensemble : int, default 1
        Members of a seed ensemble (:class:`~rail_detect.ensemble.SeedEnsemble`): stage 2 trains
        ``ensemble`` networks with seeds ``seed, seed + 1, ...`` (each its own initial weights,
        validation split and batch order) and averages their class probabilities; stage 3 adapts
        each member. 1: one network.
    num_threads : int or None, default 1
        torch CPU threads (None: the caller's setting). One thread is the default: on a shared,
        loaded machine two threads were measured 20-60x slower per sample than one.
    jobs : int, default 1
        Processes that train (stage 2) or adapt (stage 3) the members of an ensemble side by
        side, each with ``num_threads`` threads. The members are the same as with one process
        (each is seeded on its own); only the wall time changes.
    """

    width: int = 16
    layers: tuple[int, ...] = (1, 1, 1, 1)
    fc_dims: tuple[int, int] = (64, 32)
    dropout: float = 0.2
    feature_activation: str = "sigmoid"
    head_positions: int = 1
    epochs: int = 60
    batch_size: int = 16
    lr: float = 2e-3
    weight_decay: float = 1e-4
    patience: int = 12
    select_on: str = "val_loss"
    offset_weight: float = 0.0
    place_weight: float = 0.0
    ordinal_sigma: float = 0.0
    val_fraction: float = 0.2
    transfer_epochs: int = 15
    transfer_lr: float = 5e-4
    k_scale: tuple[float, float, float] = (1.0, 1.0, 1.0)
    target_batchnorm: bool = True
    transfer_redraw: bool = False
    pseudo_threshold: float | None = None
    pseudo_weight: float = 1.0
    seed: int = 0
    ensemble: int = 1
    num_threads: int | None = 1
    jobs: int = 1

    def __post_init__(self) -> None:
        if not isinstance(self.ensemble, int) or self.ensemble < 1:
            raise ValueError(f"ensemble must be an integer >= 1 (members of a seed ensemble); got {self.ensemble!r}")
        if not isinstance(self.jobs, int) or self.jobs < 1:
            raise ValueError(f"jobs must be an integer >= 1 (processes for ensemble members); got {self.jobs!r}")
        if not self.offset_weight >= 0:
            raise ValueError(f"offset_weight must be >= 0 (0: no start-shift target); got {self.offset_weight!r}")
        if self.pseudo_threshold is not None and not 0 < self.pseudo_threshold <= 1:
            raise ValueError(f"pseudo_threshold must be in (0, 1] (a probability) or None (off); "
                             f"got {self.pseudo_threshold!r}")
        if not self.pseudo_weight > 0:
            raise ValueError(f"pseudo_weight must be > 0; got {self.pseudo_weight!r}")
        if not self.place_weight >= 0:
            raise ValueError(f"place_weight must be >= 0 (0: no slab-place target); got {self.place_weight!r}")
        if not (math.isfinite(self.ordinal_sigma) and self.ordinal_sigma >= 0):
            raise ValueError(f"ordinal_sigma must be a finite number >= 0 (classes; 0: one-hot labels); "
                             f"got {self.ordinal_sigma!r}")

    def model_kwargs(self) -> dict[str, Any]:
        """Keyword arguments of the network constructors."""
        return dict(width=self.width, layers=tuple(self.layers), fc_dims=tuple(self.fc_dims),
                    dropout=self.dropout, feature_activation=self.feature_activation,
                    head_positions=self.head_positions)

    def to_dict(self) -> dict[str, Any]:
        """JSON form (metadata)."""
        d = asdict(self)
        del d["jobs"]  # how many processes ran the members changes no model
        d["layers"], d["fc_dims"], d["k_scale"] = list(self.layers), list(self.fc_dims), list(self.k_scale)
        return d


def classification_metrics(y_true: Any, y_pred: Any, num_classes: int) -> dict[str, Any]:
    """Accuracy, confusion matrix (rows true, columns predicted) and macro / micro precision, recall.

    Macro averages run over the classes present in ``y_true`` or ``y_pred`` (a class never
    predicted has precision 0 when it occurs). Micro precision and recall equal the accuracy for
    single-label classification (as Fig. 14's figures show).
    """
    yt, yp = np.asarray(y_true, dtype=int), np.asarray(y_pred, dtype=int)
    if yt.shape != yp.shape or yt.ndim != 1 or yt.size == 0:
        raise ValueError(f"y_true and y_pred must be equal-length 1-D label arrays; got {yt.shape}, {yp.shape}")
    if yt.min() < 0 or yp.min() < 0 or max(yt.max(), yp.max()) >= num_classes:
        raise ValueError(f"labels must lie in 0..{num_classes - 1}")
    cm = np.zeros((num_classes, num_classes), dtype=int)
    np.add.at(cm, (yt, yp), 1)
    tp = np.diag(cm).astype(float)
    pred_n, true_n = cm.sum(0).astype(float), cm.sum(1).astype(float)
    present = (pred_n + true_n) > 0
    prec = np.divide(tp, pred_n, out=np.zeros_like(tp), where=pred_n > 0)
    rec = np.divide(tp, true_n, out=np.zeros_like(tp), where=true_n > 0)
    micro = float(tp.sum() / cm.sum())
    return {
        "n": int(yt.size),
        "accuracy": float((yt == yp).mean()),
        "macro_precision": float(prec[present].mean()),
        "macro_recall": float(rec[true_n > 0].mean()),
        "micro_precision": micro,
        "micro_recall": micro,
        "confusion": cm.tolist(),
    }


def build_model(architecture: str, defect: str, n_wheelsets: int, settings: DegreeTrainSettings,
                in_channels: int = N_DEGREE_CHANNELS) -> nn.Module:
    """An untrained network of one Table-13 architecture for one defect type (``in_channels`` per
    wheelset: 5, or 7 with the axle boxes' side channels)."""
    n_cls = degree_classes(defect).num_classes
    if architecture == "proposed":
        return MultiWheelsetResNet1d(n_cls, n_wheelsets=n_wheelsets, in_channels=in_channels,
                                     **settings.model_kwargs())
    if architecture not in ARCHITECTURES:
        raise ValueError(f"architecture must be one of {list(ARCHITECTURES)}; got {architecture!r}")
    kw = settings.model_kwargs()
    if architecture in ("rnn", "lstm"):
        kw = dict(hidden=4 * settings.width, num_layers=len(settings.layers), fc_dims=tuple(settings.fc_dims),
                  dropout=settings.dropout, feature_activation=settings.feature_activation)
    return make_baseline(architecture, n_cls, n_wheelsets=n_wheelsets, in_channels=in_channels, **kw)


def _inputs(data: DegreeData, n_wheelsets: int) -> np.ndarray:
    """The first ``n_wheelsets`` of the inputs proper (the centred crop of inputs with margins)."""
    if not 1 <= n_wheelsets <= data.X.shape[1]:
        raise ValueError(f"n_wheelsets must be in 1..{data.X.shape[1]}; got {n_wheelsets}")
    return data.centred().X[:, :n_wheelsets]


def train_degree(train: DegreeData, *, architecture: str = "proposed", n_wheelsets: int | None = None,
                 settings: DegreeTrainSettings | None = None, checkpoint_dir: str | Path | None = None,
                 progress: bool = False, device: str | None = None,
                 resume: bool = False, init_model: nn.Module | None = None) -> tuple[nn.Module, dict[str, Any]]:
    """Train a stage-2 network on labelled spans (first ``n_wheelsets`` wheelsets, default all).

    ``resume``: go on from the checkpoints in ``checkpoint_dir`` (each member's ``last.pt``),
    see :func:`fit_degree_model`. ``init_model``: start from these weights instead of a fresh
    initialisation (warm start; a fresh optimizer and schedule at ``settings.lr``); a seed
    ensemble gives member ``i`` to member ``i``, so it must have ``settings.ensemble`` members
    of the architecture the settings build. A checkpoint resumed from takes precedence.
    Returns the model (CPU, eval mode) and the history of :func:`fit_degree_model`.
    """
    st = settings or DegreeTrainSettings()
    inits = _warm_members(init_model, st.ensemble)
    if st.ensemble > 1:
        members, hists = _per_member(st, st.ensemble, checkpoint_dir, lambda i, st_i, ck: train_degree(
            train, architecture=architecture, n_wheelsets=n_wheelsets, settings=st_i, checkpoint_dir=ck,
            progress=progress, device=device, resume=resume, init_model=inits[i]))
        return SeedEnsemble.from_models(members).eval(), ensemble_history(hists)
    nw = train.X.shape[1] if n_wheelsets is None else int(n_wheelsets)
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(st.seed)
        model = build_model(architecture, train.defect, nw, st, in_channels=train.X.shape[2])
    if inits[0] is not None:
        cfg = getattr(model, "config", None)
        if type(inits[0]) is not type(model) or getattr(inits[0], "config", None) != cfg:
            raise ValueError(f"init_model is a {type(inits[0]).__name__} with config "
                             f"{getattr(inits[0], 'config', None)}; these settings build a "
                             f"{type(model).__name__} with config {cfg}")
        model.load_state_dict(inits[0].state_dict())
    return fit_degree_model(
        train.X[:, :nw], train.y, num_classes=degree_classes(train.defect).num_classes, model=model,
        crop_length=train.X.shape[-1] - 2 * train.margin, crop_rms_normalise=train.config.reference_rms_normalise,
        val_fraction=st.val_fraction, epochs=st.epochs, batch_size=st.batch_size, lr=st.lr,
        weight_decay=st.weight_decay, patience=st.patience, select_on=st.select_on, seed=st.seed,
        offset_weight=st.offset_weight, place_weight=st.place_weight, ordinal_sigma=st.ordinal_sigma,
        place_targets=defect_place_targets(train) if st.place_weight > 0 else None,
        checkpoint_dir=checkpoint_dir, resume=resume,
        progress=progress, device=device, num_threads=st.num_threads)


def _warm_members(init_model: nn.Module | None, k: int) -> list[nn.Module | None]:
    """The network each of ``k`` ensemble members (one network: ``k`` <= 1) starts from:
    ``init_model``'s members in order, or None each without one."""
    if init_model is None:
        return [None] * max(k, 1)
    members = ensemble_members(init_model)
    if len(members) != max(k, 1):
        raise ValueError(f"init_model has {len(members)} member network(s); settings.ensemble is {k}")
    return list(members)


def load_warm_start(path: str | Path, defect: str, vehicle: str, data: DegreeData) -> tuple[nn.Module, str]:
    """The stage-2 model file at ``path`` to warm-start :func:`train_degree` on ``data``, and its
    version (``DegreeModel.version``: file stem, training manifest and file hashes).

    Raises ValueError naming what does not fit: a missing or foreign file, the defect, the
    vehicle, the input shape, the sampling rate or the span settings the inputs are built with.
    """
    from .degree_estimator import DegreeModel
    from .model_store import ModelFileError, file_sha256, load_torch_model

    p = Path(path)
    shape = (data.X.shape[1], data.X.shape[2], data.X.shape[3] - 2 * data.margin)
    try:
        model, meta = load_torch_model(p, expected_kind=f"stage2_degree/{defect}", expected_input_shape=shape,
                                       expected_sampling_rate_hz=data.fs_hz)
    except ModelFileError as exc:
        raise ValueError(f"init model: {exc}") from None
    if meta.vehicle_type != vehicle:
        raise ValueError(f"init model {p} was trained on vehicle {meta.vehicle_type!r}; this run trains "
                         f"{vehicle!r} (use that vehicle's model, or stage 3 to adapt across vehicles)")
    theirs, ours = dict((meta.extra or {}).get("span", {})), data.config.to_dict()
    diff = sorted(k for k in set(theirs) | set(ours) if theirs.get(k) != ours.get(k))
    if diff:
        raise ValueError(f"init model {p} was trained on inputs built with other span settings: "
                         + ", ".join(f"{k} {theirs.get(k)!r} (here {ours.get(k)!r})" for k in diff))
    return model, DegreeModel(model, meta, p, file_sha256(p)).version


def _member_tasks(st: DegreeTrainSettings, k: int, checkpoint_dir: str | Path | None,
                  ) -> list[tuple[int, DegreeTrainSettings, Path | None]]:
    """``(i, settings, checkpoint dir)`` of the ``k`` members of an ensemble: member ``i`` is one
    network (one process) with seed ``st.seed + i``, checkpointed in ``checkpoint_dir/member<i>``."""
    return [(i, replace(st, seed=st.seed + i, ensemble=1, jobs=1),
             None if checkpoint_dir is None else Path(checkpoint_dir) / f"member{i}") for i in range(k)]


def _per_member(st: DegreeTrainSettings, k: int, checkpoint_dir: str | Path | None,
                fit: Any) -> tuple[list[nn.Module], list[dict[str, Any]]]:
    """Run ``fit(i, settings of member i, its checkpoint dir)`` for the ``k`` members of an ensemble.

    Member ``i`` gets seed ``st.seed + i`` (one network each) and ``checkpoint_dir/member<i>``.
    With ``st.jobs > 1`` the members run in that many worker processes (joblib's loky backend,
    which also ships the ``fit`` closure and its data).
    """
    args = _member_tasks(st, k, checkpoint_dir)
    if st.jobs > 1 and k > 1:
        from joblib import Parallel, delayed

        out = Parallel(n_jobs=min(st.jobs, k), backend="loky")(delayed(fit)(*a) for a in args)
    else:
        out = [fit(*a) for a in args]
    return [m for m, _ in out], [h for _, h in out]


def _train_vehicles(trains: Sequence[DegreeData], st: DegreeTrainSettings, progress: bool = False,
                    checkpoint_dirs: Sequence[Path | None] | None = None, resume: bool = False,
                    inits: Sequence[nn.Module | None] | None = None,
                    ) -> Iterator[tuple[nn.Module, dict[str, Any]]]:
    """:func:`train_degree` of each dataset, yielded as each is done; with ``st.jobs > 1`` and an
    ensemble, every (dataset, member) pair goes to one process pool first, so the cores stay busy
    across datasets (``progress``: joblib reports each finished member). ``checkpoint_dirs``: one
    per dataset (members in ``member<i>/``), resumed from with ``resume``; ``inits``: one model
    (or None) per dataset to warm-start from (``train_degree(init_model=...)``)."""
    ckpts = list(checkpoint_dirs) if checkpoint_dirs is not None else [None] * len(trains)
    starts = list(inits) if inits is not None else [None] * len(trains)
    if not (st.jobs > 1 and st.ensemble > 1 and len(trains) > 1):
        for t, ck, init in zip(trains, ckpts, starts):  # one at a time: a caller saves each before the next
            yield train_degree(t, settings=st, checkpoint_dir=ck, resume=resume, init_model=init)
        return
    from joblib import Parallel, delayed

    member_inits = [_warm_members(init, st.ensemble) for init in starts]
    tasks = [(t, s, mck, warm[i]) for t, ck, warm in zip(trains, ckpts, member_inits)
             for i, s, mck in _member_tasks(st, st.ensemble, ck)]
    out = Parallel(n_jobs=st.jobs, backend="loky", verbose=10 if progress else 0)(
        delayed(train_degree)(t, settings=s, checkpoint_dir=ck, resume=resume, init_model=m)
        for t, s, ck, m in tasks)
    for j in range(len(trains)):
        part = out[j * st.ensemble:(j + 1) * st.ensemble]
        yield SeedEnsemble.from_models([m for m, _ in part]).eval(), ensemble_history([h for _, h in part])


def ensemble_history(histories: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """History of a seed ensemble: the members' histories and their best epochs.

    ``best_epoch`` and ``val_accuracy`` are lists (one entry per member; each member is judged
    on its own validation split).
    """
    best = [h.get("best_epoch") for h in histories]
    val = [h["val_acc"][b - 1] if b else None for h, b in zip(histories, best)]
    return {"members": list(histories), "best_epoch": best, "val_accuracy": val}


def best_epoch_and_val_accuracy(history: dict[str, Any]) -> tuple[Any, Any]:
    """``(best_epoch, validation accuracy at it)`` of a stage-2 history; lists for an ensemble."""
    if "members" in history:
        return history["best_epoch"], history["val_accuracy"]
    b = history.get("best_epoch")
    return b, (history["val_acc"][b - 1] if b else None)


def evaluate_degree(model: nn.Module, data: DegreeData, n_wheelsets: int | None = None,
                    device: str | None = None) -> dict[str, Any]:
    """:func:`classification_metrics` of a model on labelled spans (inputs with margins: their
    centred crops; pass ``data.jittered(seed)`` for spans with uncertain starts)."""
    nw = getattr(model, "n_wheelsets", data.X.shape[1]) if n_wheelsets is None else n_wheelsets
    pred = predict_labels(model, _inputs(data, nw), device=device)
    return classification_metrics(data.y, pred, degree_classes(data.defect).num_classes)


def transfer_degree(source_model: nn.Module, source: DegreeData, target_unlabelled: DegreeData,
                    method: str = "mfmm", settings: DegreeTrainSettings | None = None,
                    checkpoint_dir: str | Path | None = None, progress: bool = False,
                    device: str | None = None, monitor: DegreeData | None = None,
                    teacher: nn.Module | None = None, target_pseudo_labels: np.ndarray | None = None,
                    ) -> tuple[nn.Module, dict[str, Any]]:
    """Stage 3: adapt ``source_model`` to the target vehicle with one Table-14 method.

    ``method="none"`` returns the source model unchanged. ``target_unlabelled.y`` is never read;
    ``monitor`` (labelled target data) only records per-epoch target accuracy in the history.
    With ``settings.pseudo_threshold``, ``teacher`` (default: ``source_model``; e.g. a stage-3
    model already adapted to this target) labels the target runs once, read at their exact
    starts, and every member learns the confident labels (``target_pseudo_labels`` gives them
    directly: int (N_t,), -1 for none).
    """
    if method not in TRANSFER_METHODS:
        raise ValueError(f"method must be one of {list(TRANSFER_METHODS)}; got {method!r}")
    st = settings or DegreeTrainSettings()
    k = TRANSFER_METHODS[method]
    if k is None:
        return source_model, {"method": "none"}
    nw = getattr(source_model, "n_wheelsets", source.X.shape[1])
    if st.pseudo_threshold is not None and target_pseudo_labels is None:
        target_pseudo_labels, _ = pseudo_labels(teacher if teacher is not None else source_model,
                                                _inputs(target_unlabelled.centred(), nw), st.pseudo_threshold,
                                                device=device)
    if isinstance(source_model, SeedEnsemble):
        members, hists = _per_member(st, len(source_model.members), checkpoint_dir, lambda i, st_i, ck: transfer_degree(
            source_model.members[i], source, target_unlabelled, method, st_i, checkpoint_dir=ck, progress=progress,
            device=device, monitor=monitor, target_pseudo_labels=target_pseudo_labels))
        return SeedEnsemble.from_models(members).eval(), {"method": method, "members": hists}
    k1, k2, k3 = (a * b for a, b in zip(k, st.k_scale))
    # inputs with margins: adapt on spans cut at drawn starts, as the node will feed the model
    crop: dict[str, Any] = {}
    if st.transfer_redraw and source.margin:
        if target_unlabelled.margin != source.margin:
            raise ValueError(f"target_unlabelled must have the source's margins ({source.margin} samples); "
                             f"got {target_unlabelled.margin}")
        xs, xt = source.X[:, :nw], target_unlabelled.X[:, :nw]
        crop = dict(crop_length=xs.shape[-1] - 2 * source.margin,
                    crop_rms_normalise=source.config.reference_rms_normalise)
    else:
        source, target_unlabelled = source.jittered(st.seed), target_unlabelled.jittered(st.seed + 1)
        xs, xt = _inputs(source, nw), _inputs(target_unlabelled, nw)
    model, hist = fit_transfer(
        source_model, xs, source.y, xt, k1=k1, k2=k2, k3=k3,
        epochs=st.transfer_epochs, batch_size=st.batch_size, lr=st.transfer_lr, weight_decay=st.weight_decay,
        seed=st.seed, checkpoint_dir=checkpoint_dir, progress=progress, device=device,
        num_threads=st.num_threads, target_batchnorm=st.target_batchnorm,
        Xt_monitor=None if monitor is None else _inputs(monitor, nw),
        yt_monitor=None if monitor is None else monitor.y, yt_pseudo=target_pseudo_labels,
        pseudo_weight=st.pseudo_weight, **crop)
    hist["method"] = method
    return model, hist


def transfer_choice(source_model: nn.Module, adapted_model: nn.Module, source_val: DegreeData,
                    target_unlabelled: DegreeData, C: Sequence[float] = CHOICE_C, seed: int = 0,
                    min_runs: int = MIN_CHOICE_RUNS) -> dict[str, Any]:
    """Adapt or not, without target labels: deep embedded validation of both candidates.

    ``source_val``: labelled source runs the models were not trained on (e.g. the source vehicle's
    held-out speeds); ``target_unlabelled``: the target runs stage 3 adapted on (labels not read).
    Each candidate is read at the exact starts in its own adaptation features
    (:func:`~rail_detect.degree_training.adaptation_features`) with the 0-1 loss, so ``1 - risk``
    estimates its target accuracy (:mod:`rail_detect.transfer_selection`), once for each
    regularisation ``C`` of the domain classifier. The source model ("not transfer") is chosen only
    where it has the lower risk at every ``C``; any disagreement (or a tie) keeps the adapted model,
    since one ``C`` alone flipped 3 of the 8 shipped files' choices between 0.1 and 1 (README_degree,
    "Adapt or not, without target labels").

    Returns the JSON-serialisable record that stage-3 metadata keep as ``extra.transfer_choice``:
    ``{"method", "chosen": "adapted" | "not transfer", "C": [...], "chosen_at_C": {C: candidate},
    "estimates": {C: {candidate: DevEstimate fields}}, "n_source_val", "n_target_unlabelled"}`` (``C``
    keys as ``f"{C:g}"``). With fewer than ``min_runs`` runs on either side nothing is estimated:
    ``chosen`` is None and ``skipped`` says why.
    """
    from .transfer_selection import choose_by_dev

    cs = [float(c) for c in np.atleast_1d(np.asarray(C, dtype=float))]
    if not cs or not all(math.isfinite(c) and c > 0 for c in cs):
        raise ValueError(f"C must be one or more finite numbers > 0; got {C!r}")
    record: dict[str, Any] = {
        "method": "deep embedded validation (You et al. 2019), 0-1 loss, cross-fitted logistic domain "
                  "classifier; not transfer only where it wins at every C",
        "C": cs, "n_source_val": len(source_val), "n_target_unlabelled": len(target_unlabelled)}
    if min(len(source_val), len(target_unlabelled)) < min_runs:
        return {**record, "chosen": None, "skipped": f"needs >= {min_runs} labelled source runs and "
                f"unlabelled target runs; got {len(source_val)} and {len(target_unlabelled)}"}
    nw = getattr(source_model, "n_wheelsets", None) or source_val.X.shape[1]
    xs, xt = _inputs(source_val, nw), _inputs(target_unlabelled, nw)
    cands = {}
    for name, model in (("adapted", adapted_model), ("not transfer", source_model)):  # ties: the first
        fs, pred = adaptation_features(model, xs)
        cands[name] = (fs, (pred != source_val.y).astype(float), adaptation_features(model, xt)[0])
    at, est = {}, {}
    for c in cs:
        at[f"{c:g}"], e = choose_by_dev(cands, C=c, seed=seed)
        est[f"{c:g}"] = {k: v.to_dict() for k, v in e.items()}
    chosen = "not transfer" if all(v == "not transfer" for v in at.values()) else "adapted"
    return {**record, "chosen": chosen, "chosen_at_C": at, "estimates": est}


def _gain_extra(data: DegreeData, vehicle: str) -> dict[str, Any]:
    """``{"corrugation_gain": ...}`` of a gain-normalised model (the gain its inputs need)."""
    if not data.config.gain_normalise:
        return {}
    if vehicle not in data.gains:
        raise ValueError(f"gain_normalise: the data carry no corrugation gain of {vehicle!r}")
    return {"corrugation_gain": data.gains[vehicle].to_dict()}


def _wheel_flat_extra(data: DegreeData) -> dict[str, Any]:
    """``{"wheel_flat_runs": n}``: the training runs with a flat wheel on the running vehicle
    (``degree_data.wheel_flat_runs``); empty for data not read from a dataset on disk."""
    if not all(Path(d).is_dir() for d in dataset_dirs(data.dataset)):
        return {}
    return {"wheel_flat_runs": wheel_flat_runs(data.dataset, data.run_id)}


def with_wheel_flat_runs(meta: ModelMetadata) -> ModelMetadata:
    """The metadata of a stage-2 model saved before ``extra.wheel_flat_runs`` was recorded, with it.

    The training runs are found again as the defective runs of the model's defect and vehicle in
    its ``extra.dataset`` at speeds other than its held-out ``metrics.test_speeds_kmh`` (as
    :func:`held_out_split` chose them); ValueError when their number differs from the recorded
    ``metrics.n_train`` (the dataset is not the one it learnt from), or for another model kind.
    """
    from rail_sim.dataset.store import Dataset

    if not meta.model_kind.startswith("stage2_degree/"):
        raise ValueError(f"model_kind {meta.model_kind!r}: only a stage-2 degree model records its training runs")
    defect = meta.model_kind.split("/", 1)[1]
    label = LABEL_OF_DEFECT[defect]
    test = [float(v) for v in meta.metrics.get("test_speeds_kmh", [])]
    ids = []
    for d in dataset_dirs(meta.extra["dataset"]):
        with Dataset(d) as ds:
            ids += [s.run_id for s in ds.specs if s.label == label and s.vehicle == meta.vehicle_type
                    and not any(math.isclose(float(s.speed_kmh), v, abs_tol=1e-6) for v in test)]
    if len(ids) != int(meta.metrics.get("n_train", -1)):
        raise ValueError(f"{meta.extra['dataset']}: {len(ids)} training runs of {defect} on {meta.vehicle_type} "
                         f"outside {test} km/h, but the model records n_train {meta.metrics.get('n_train')}")
    return replace(meta, extra={**meta.extra, "wheel_flat_runs": wheel_flat_runs(meta.extra["dataset"], ids)})


def stage2_metadata(model: nn.Module, train: DegreeData, vehicle: str, metrics: dict[str, Any],
                    settings: DegreeTrainSettings, extra: dict[str, Any] | None = None) -> ModelMetadata:
    """Metadata of a stage-2 model file (model_kind ``stage2_degree/<defect>``)."""
    nw = getattr(model, "n_wheelsets", train.X.shape[1])
    ex = {"span": train.config.to_dict(), "settings": settings.to_dict(), "dataset": train.dataset,
          "train_speeds_kmh": sorted(set(train.speed_kmh.tolist())), **_gain_extra(train, vehicle),
          **_wheel_flat_extra(train), **(extra or {})}
    return degree_model_metadata(train.defect, stage=2, input_shape=(nw, train.X.shape[2], train.X.shape[3] - 2 * train.margin),
                                 sampling_rate_hz=train.fs_hz, span_length_m=train.config.span_length_m,
                                 vehicle_type=vehicle, manifest=train.manifest(), metrics=metrics, extra=ex)


def stage3_metadata(model: nn.Module, source_meta: ModelMetadata, target: DegreeData, target_vehicle: str,
                    method: str, settings: DegreeTrainSettings, metrics: dict[str, Any],
                    extra: dict[str, Any] | None = None, source_version: str | None = None) -> ModelMetadata:
    """Metadata of a stage-3 adapted model (vehicle_type = target vehicle).

    ``source_version``: the source model file's version (:func:`~rail_detect.model_store.model_version`),
    recorded as ``extra.source_model_version`` so that a reader finds the very file it was adapted from.
    """
    k = TRANSFER_METHODS[method] or (0.0, 0.0, 0.0)
    ex = {**source_meta.extra, "source_vehicle_type": source_meta.vehicle_type,
          "source_training_manifest_sha256": source_meta.training_manifest_sha256,
          **({"source_model_version": source_version} if source_version else {}),
          "method": method, "k": [a * b for a, b in zip(k, settings.k_scale)],
          "target_batchnorm": settings.target_batchnorm, "settings": settings.to_dict(),
          **_gain_extra(target, target_vehicle), **(extra or {})}
    defect = source_meta.model_kind.split("/", 1)[1]
    return degree_model_metadata(defect, stage=3, input_shape=source_meta.input_shape,
                                 sampling_rate_hz=float(source_meta.sampling_rate_hz or target.fs_hz),
                                 span_length_m=float(source_meta.span_length_m or target.config.span_length_m),
                                 vehicle_type=target_vehicle, manifest=target.manifest(), metrics=metrics,
                                 extra=ex)


# ---------------------------------------------------------------------------- SVM baseline

def _signed_log(x: np.ndarray) -> np.ndarray:
    # FEA2's T-features span 1e-40 .. 1e40; the SVM sees sign * log10(1 + |x|)
    return np.sign(x) * np.log10(1.0 + np.abs(x))


def _svm_feature_row(args: tuple) -> tuple[list[str], np.ndarray]:
    """Feature vector of one run (a process-pool job): (dataset_dir, run_id, defect, config)."""
    from rail_sim.dataset.store import Dataset

    from .degree_data import _noisy, decimate_record, span_start_m, wheelset_span_records

    dataset_dir, rid, defect, cfg = args
    with Dataset(dataset_dir) as ds:
        i = ds.index_of(str(rid))
        spec, run = ds.specs[i], ds[i]
        t = ds.twin_of(i)
        twin, tspec = ds[t], ds.specs[t]
    meas, fs = decimate_record(run.accel, run.sample_rate_hz, cfg.sampling_hz)
    meas = _noisy(meas, cfg.noise_percent, spec.noise_seed)
    if defect == "corrugation":
        from rail_features.corrugation import fea1

        length = min(float(spec.defect.get("length_m", cfg.span_length_m)),
                     cfg.span_length_m - cfg.span_before_m)
        rec = wheelset_span_records(meas, fs, run.speed_mps, run.start_mileage_m,
                                    run.wheelset_offsets_m, float(spec.defect["start_m"]), length)
        names, v = fea1(rec[0, 0], fs, run.speed_mps, trials=cfg.wavelength_trials,
                        seed=int(spec.noise_seed) % (2 ** 32))
    else:
        import warnings

        from rail_features.support_indices import fea2

        ref, _ = decimate_record(twin.accel, twin.sample_rate_hz, cfg.sampling_hz)
        ref = _noisy(ref, cfg.noise_percent, (int(tspec.noise_seed) * 7919 + 1) % (2 ** 63))
        start = span_start_m(spec.defect, cfg)
        m = wheelset_span_records(meas, fs, run.speed_mps, run.start_mileage_m, run.wheelset_offsets_m,
                                  start, cfg.span_length_m)
        r = wheelset_span_records(ref, fs, twin.speed_mps, twin.start_mileage_m, twin.wheelset_offsets_m,
                                  start, cfg.span_length_m)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)
            names, v = fea2(m[0, 0], m[0, 1], fs, run.speed_mps, r[0, 0], r[0, 1])
    return list(names), _signed_log(np.asarray(v, dtype=float))


def svm_features(dataset_dir: Any, data: DegreeData, workers: int = 1) -> tuple[list[str], np.ndarray]:
    """Feature vectors of the samples of ``data``: FEA1 (corrugation) or FEA2 (support defects).

    Computed on wheelset 1's time record of the span (corrugation: the corrugated stretch), with
    the same noise as the stage-2 input; FEA2 compares against the healthy twin. ``workers``
    processes share the runs (about 1 s per run for FEA2); the rows keep ``data``'s order.
    """
    jobs = [(d, str(rid), data.defect, data.config) for (d, _), rid in zip(runs_of(dataset_dir, data.run_id),
                                                                            data.run_id)]
    if workers > 1 and len(jobs) > 1:
        from concurrent.futures import ProcessPoolExecutor

        with ProcessPoolExecutor(workers) as pool:
            out = list(pool.map(_svm_feature_row, jobs, chunksize=8))
    else:
        out = [_svm_feature_row(j) for j in jobs]
    names = out[0][0] if out else []
    return names, np.stack([row for _, row in out])


def svm_degree_baseline(F_train: np.ndarray, y_train: np.ndarray, F_test: np.ndarray, y_test: np.ndarray,
                        num_classes: int, seed: int = 0) -> dict[str, Any]:
    """Table 11 SVM row: rail_detect.stage1.SVMDefectClassifier on feature vectors."""
    from .stage1 import SVMDefectClassifier

    clf = SVMDefectClassifier(random_state=seed, cv=3).fit(F_train, y_train)
    return classification_metrics(y_test, clf.predict(F_test), num_classes)


# ---------------------------------------------------------------------------- experiments

def _log(msg: str, progress: bool) -> None:
    if progress:
        print(f"[{time.strftime('%H:%M:%S')}] {msg}", flush=True)


def _per_defect_setup(r: dict[str, Any]) -> dict[str, Any]:
    setup = r.get("setup", {})
    if "per_defect" in setup:
        return dict(setup["per_defect"])
    # results written before per-defect setups were recorded: one setup for all their defects
    return {d: {k: setup.get(k) for k in ("dataset", "span", "settings")} for d in setup.get("counts", {})}


def merge_results(*results: dict[str, Any]) -> dict[str, Any]:
    """Merge the results of several :func:`run_degree_experiments` calls (e.g. one per defect, or
    Tables 12-13 run apart from 11 and 14). Rows of a table merge cell by cell, later results
    winning; ``setup.per_defect`` keeps each defect's dataset, input and training settings (of
    the last file that has the defect). Where a table's rows of a defect come from an earlier
    file than that (a later run did not redo Table 14, say), ``setup.rows_from[defect][table]``
    is the earlier file's setup of the defect, so the report can say which run stands behind them."""
    out: dict[str, Any] = {"table11": {}, "table12": {}, "table13": {}, "table14": {}, "confusion": {}, "setup": {}}
    per_defect: dict[str, Any] = {}
    behind: dict[str, dict[str, Any]] = {}  # defect -> table -> setup of the file that last wrote its rows
    def merge_table(dst: dict[str, Any], src: dict[str, Any], cells: bool = True) -> None:
        for d, v in src.items():
            row = dst.setdefault(d, {})
            for k2, v2 in v.items():
                if isinstance(v2, dict) and cells:
                    row.setdefault(k2, {}).update(v2)
                else:
                    row[k2] = v2

    for r in results:
        setups = _per_defect_setup(r)
        earlier = r.get("setup", {}).get("rows_from", {})  # a merged file's own record
        for key in ("table11", "table12", "table13", "table14", "confusion"):
            merge_table(out[key], r.get(key, {}), cells=key != "confusion")
            for d in r.get(key, {}):
                if d in setups:
                    behind.setdefault(d, {})[key] = earlier.get(d, {}).get(key, setups[d])
        for table, rows in (r.get("jittered") or {}).items():  # the same tables, starts off
            merge_table(out.setdefault("jittered", {}).setdefault(table, {}), rows)
        setup = r.get("setup", {})
        counts = {**out["setup"].get("counts", {}), **setup.get("counts", {})}
        wall = out["setup"].get("wall_s", 0.0) + setup.get("wall_s", 0.0)
        per_defect.update(setups)
        tables = sorted(set(out["setup"].get("tables", [])) | set(setup.get("tables", [])))
        out["setup"].update(setup)
        if tables:
            out["setup"]["tables"] = tables
        out["setup"].update(counts=counts, wall_s=wall, per_defect=per_defect)
    out["setup"]["merged_results"] = len(results)
    rows_from = {d: {t: v for t, v in tables.items() if v != per_defect.get(d)} for d, tables in behind.items()}
    rows_from = {d: t for d, t in rows_from.items() if t}
    if rows_from:
        out["setup"]["rows_from"] = rows_from
    else:
        out["setup"].pop("rows_from", None)
    return out


def run_degree_experiments(
    dataset_dir: str | Path | Sequence[str | Path],
    *,
    defects: Sequence[str] = ("corrugation", "fastener_looseness", "ca_void"),
    vehicles: Sequence[str] = ("CRH3", "CRH2"),
    test_speeds_kmh: Sequence[float] = (275.0, 325.0),
    tables: Iterable[str] = ("11", "12", "13", "14"),
    span: DegreeSpanConfig | None = None,
    settings: DegreeTrainSettings | None = None,
    sampling_rates_hz: Sequence[float] = (10_000.0, 5_000.0, 2_500.0),
    table13_vehicle: str | None = None,
    svm: bool = True,
    workers: int = 1,
    progress: bool = True,
    models_out: str | Path | None = None,
    results_path: str | Path | None = None,
    gains: dict[str, Any] | None = None,
    transfer_methods: Iterable[str] | None = None,
    checkpoint_dir: str | Path | None = None,
    resume: bool = False,
    init_models: str | Path | None = None,
) -> dict[str, Any]:
    """Train and evaluate everything Tables 11-14 and Fig. 14 report; JSON-serialisable results.

    ``init_models``: a directory whose ``stage2_<defect>_<vehicle>.pt`` warm-start the 4-wheelset
    stage-2 models (:func:`load_warm_start`; a fresh optimizer at ``settings.lr``); their
    versions go to ``setup.per_defect.<defect>.initialised_from``. The other tables' networks
    start afresh.

    ``checkpoint_dir``: the 4-wheelset stage-2 models (the long phase) keep checkpoints in
    ``checkpoint_dir/<defect>_<vehicle>/`` (a seed ensemble: ``member<i>/``); with ``resume``
    a run called again with the same arguments goes on from them (see :func:`fit_degree_model`).

    Results layout::

        {"table11": {defect: {vehicle: {"svm", "1 wheelset", "4 wheelsets": accuracy}}},
         "table12": {defect: {vehicle: {"10000", "5000", "2500": accuracy}}},
         "table13": {defect: {architecture: accuracy}},           # on table13_vehicle
         "table14": {defect: {"CRH3->CRH2": {method: accuracy}, ...}},
         "confusion": {defect: {vehicle: classification_metrics of the 4-wheelset model}},
         "transfer_choice": {defect: {"CRH3->CRH2": transfer_choice record}},  # with models_out
         "setup": {...}}

    The work runs in phases, most important first, over all defects: (1) 4-wheelset stage-2
    models and Fig. 14, (2) Table 14 transfers, (3) Table 11 one-wheelset, (4) Table 13
    baselines, (5) Table 12 rates, (6) Table 11 SVM. ``results_path`` (JSON) is rewritten after
    every step, so an interrupted run leaves what it finished. ``models_out`` (a directory) keeps
    the 4-wheelset stage-2 and MFMM stage-3 models (``stage2_<defect>_<vehicle>.pt``,
    ``stage3_<defect>_<src>_to_<tgt>.pt``). ``transfer_methods`` limits Table 14 to some of
    :data:`TRANSFER_METHODS` (default all; "none", the source model on the target, always runs).
    With ``settings.jobs > 1`` the ensemble members of all vehicles train in one pool of
    processes.

    With ``span.gain_normalise`` the corrugation inputs are normalised by the corrugation gain
    of their vehicle: ``gains`` (vehicle -> CorrugationGain), else each vehicle's gain cached
    in the dataset directory (``corrugation_gain.degree_gain_cache``, simulated when absent).

    ``dataset_dir`` may name several dataset directories (``degree_data.dataset_dirs``): each
    defect's inputs are those of all of them (the gains are cached in the first).
    """
    import json

    from .model_store import save_torch_model

    st = settings or DegreeTrainSettings()
    base_span = span or DegreeSpanConfig()
    tables = set(tables)
    dirs = dataset_dirs(dataset_dir)
    dataset_dir = os.pathsep.join(dirs)  # as DegreeData.dataset and the model metadata name them
    methods = ["none"] + [m for m in TRANSFER_METHODS if m != "none" and (
        transfer_methods is None or m in set(transfer_methods))]
    unknown = set(transfer_methods or ()) - set(TRANSFER_METHODS)
    if unknown:
        raise ValueError(f"transfer_methods: unknown {sorted(unknown)}; allowed: {list(TRANSFER_METHODS)}")
    if resume and checkpoint_dir is None:
        raise ValueError("resume needs checkpoint_dir (--degree-checkpoints): where the checkpoints are")
    t13_vehicle = table13_vehicle or vehicles[0]
    res: dict[str, Any] = {"table11": {}, "table12": {}, "table13": {}, "table14": {}, "confusion": {},
                           "setup": {"dataset": str(dataset_dir), "vehicles": list(vehicles),
                                     "per_defect": {d: {"dataset": str(dataset_dir), "span": base_span.to_dict(),
                                                        "settings": st.to_dict()} for d in defects},
                                     "test_speeds_kmh": [float(s) for s in test_speeds_kmh],
                                     "table13_vehicle": t13_vehicle, "span": base_span.to_dict(),
                                     "tables": sorted(tables),
                                     "settings": st.to_dict(), "counts": {}}}
    t_start = time.perf_counter()
    out = Path(models_out) if models_out is not None else None

    run_id = f"{time.strftime('%Y-%m-%dT%H:%M:%SZ', time.gmtime())}/{os.getpid()}"

    def save() -> None:
        wall = time.perf_counter() - t_start
        res["setup"]["wall_s"] = wall
        for d in defects:  # so that merged results know which run each defect's rows come from
            res["setup"]["per_defect"][d].update(run=run_id, run_wall_s=wall)
        if results_path is not None:
            Path(results_path).parent.mkdir(parents=True, exist_ok=True)
            Path(results_path).write_text(json.dumps(res, indent=1, sort_keys=True))

    splits: dict[str, tuple[dict[str, DegreeData], dict[str, DegreeData]]] = {}
    models4: dict[tuple[str, str], nn.Module] = {}
    gains = dict(gains or {})
    if base_span.gain_normalise:
        from .corrugation_gain import vehicle_gains

        gains.update(vehicle_gains(dirs[0], [v for v in vehicles if v not in gains], workers, progress))
    for defect in defects:  # phase 1: data, 4-wheelset models, confusion matrices
        data = build_degree_data(dataset_dir, defect, base_span, vehicles=vehicles, workers=workers,
                                 progress=progress, gains=gains)
        tr_mask, te_mask = held_out_split(data, test_speeds_kmh)
        train_of = {v: data.subset(tr_mask & (data.vehicle == v)) for v in vehicles}
        test_of = {v: data.subset(te_mask & (data.vehicle == v)) for v in vehicles}
        splits[defect] = (train_of, test_of)
        res["setup"]["counts"][defect] = {v: {"train": len(train_of[v]), "test": len(test_of[v])} for v in vehicles}
        rate = f"{base_span.sampling_hz or data.fs_hz:g}"
        for v in vehicles:
            _log(f"{defect} {v}: stage 2, 4 wheelsets ({len(train_of[v])} train / {len(test_of[v])} test)", progress)
        ckpts = None if checkpoint_dir is None else [Path(checkpoint_dir) / f"{defect}_{v}" for v in vehicles]
        inits, warm_from = None, {}
        if init_models is not None:
            warm = [load_warm_start(Path(init_models) / f"stage2_{defect}_{v}.pt", defect, v, train_of[v])
                    for v in vehicles]
            inits = [m for m, _ in warm]
            warm_from = {v: ver for v, (_, ver) in zip(vehicles, warm)}
            res["setup"]["per_defect"][defect]["initialised_from"] = warm_from
        for v, (m4, h4) in zip(vehicles, _train_vehicles([train_of[v] for v in vehicles], st, progress,
                                                         ckpts, resume, inits)):
            models4[defect, v] = m4
            met = evaluate_degree(m4, test_of[v])
            met["best_epoch"], met["val_accuracy"] = best_epoch_and_val_accuracy(h4)
            if isinstance(m4, SeedEnsemble):  # what each member alone gets: the spread the ensemble averages
                met["member_accuracy"] = [evaluate_degree(m, test_of[v])["accuracy"] for m in m4.members]
            if test_of[v].margin:  # the span start off by up to start_jitter_m, as stage 1 gives it
                jit = evaluate_degree(m4, test_of[v].jittered(st.seed + 7))
                met["jittered"] = {"start_jitter_m": base_span.start_jitter_m, "accuracy": jit["accuracy"],
                                   "confusion": jit["confusion"]}
                res.setdefault("jittered", {}).setdefault("table11", {}).setdefault(defect, {})[v] = jit["accuracy"]
            res["confusion"].setdefault(defect, {})[v] = met
            res["table11"].setdefault(defect, {}).setdefault(v, {})["4 wheelsets"] = met["accuracy"]
            res["table12"].setdefault(defect, {}).setdefault(v, {})[rate] = met["accuracy"]
            if v == t13_vehicle:
                res["table13"].setdefault(defect, {})["proposed"] = met["accuracy"]
            if out is not None:
                meta = stage2_metadata(m4, train_of[v], v, {
                    "test_accuracy": met["accuracy"], "macro_precision": met["macro_precision"],
                    "macro_recall": met["macro_recall"], "val_accuracy": met["val_accuracy"],
                    "test_speeds_kmh": [float(s) for s in test_speeds_kmh], "n_train": len(train_of[v]),
                    "n_test": len(test_of[v])}, st,
                    extra={"initialised_from": warm_from[v]} if v in warm_from else None)
                save_torch_model(out / f"stage2_{defect}_{v}.pt", m4, meta)
            save()
    if "14" in tables and len(vehicles) >= 2:  # phase 2: transfer
        for defect in defects:
            train_of, test_of = splits[defect]
            for src, tgt in ((vehicles[0], vehicles[1]), (vehicles[1], vehicles[0])):
                key = f"{src}->{tgt}"
                row14 = res["table14"].setdefault(defect, {}).setdefault(key, {})
                for method in methods:
                    _log(f"{defect} {key}: transfer {method}", progress)
                    mt, _ = transfer_degree(models4[defect, src], train_of[src], train_of[tgt], method, st)
                    row14[method] = evaluate_degree(mt, test_of[tgt])["accuracy"]
                    if test_of[tgt].margin:
                        res.setdefault("jittered", {}).setdefault("table14", {}).setdefault(defect, {}).setdefault(
                            key, {})[method] = evaluate_degree(mt, test_of[tgt].jittered(st.seed + 7))["accuracy"]
                    if method == "mfmm" and out is not None:
                        from .model_store import model_version, read_metadata

                        spath = out / f"stage2_{defect}_{src}.pt"
                        smeta = read_metadata(spath)
                        # adapt or not, as railmon train stage3 records it (no target labels)
                        choice = transfer_choice(models4[defect, src], mt, test_of[src], train_of[tgt])
                        res.setdefault("transfer_choice", {}).setdefault(defect, {})[key] = choice
                        meta = stage3_metadata(mt, smeta, train_of[tgt], tgt, method, st,
                                               {"target_test_accuracy": row14[method],
                                                "no_transfer_accuracy": row14["none"],
                                                "test_speeds_kmh": [float(s) for s in test_speeds_kmh]},
                                               extra={"transfer_choice": choice},
                                               source_version=model_version(spath, smeta.training_manifest_sha256))
                        save_torch_model(out / f"stage3_{defect}_{src}_to_{tgt}.pt", mt, meta)
                    save()
                # AdaBN alone (no training): isolates what the target BatchNorm statistics give
                row14["adabn_only"] = evaluate_degree(adapt_batchnorm(models4[defect, src],
                                                                      train_of[tgt].jittered(st.seed + 1).X),
                                                      test_of[tgt])["accuracy"]
                save()
    if "11" in tables:  # phase 3: one wheelset
        for defect in defects:
            train_of, test_of = splits[defect]
            for v in vehicles:
                _log(f"{defect} {v}: stage 2, 1 wheelset", progress)
                m1, _ = train_degree(train_of[v], n_wheelsets=1, settings=st)
                res["table11"][defect][v]["1 wheelset"] = evaluate_degree(m1, test_of[v])["accuracy"]
                save()
    if "13" in tables:  # phase 4: comparison models
        for defect in defects:
            train_of, test_of = splits[defect]
            t13 = res["table13"].setdefault(defect, {})
            for arch in ("cnn", "resnet", "rnn", "lstm"):
                _log(f"{defect} {t13_vehicle}: Table 13 {arch}", progress)
                mb, _ = train_degree(train_of[t13_vehicle], architecture=arch, settings=st)
                t13[arch] = evaluate_degree(mb, test_of[t13_vehicle])["accuracy"]
                save()
    if "12" in tables:  # phase 5: sampling rates
        for defect in defects:
            for fs in sampling_rates_hz:
                if math.isclose(fs, base_span.sampling_hz or splits[defect][0][vehicles[0]].fs_hz):
                    continue
                d_fs = build_degree_data(dataset_dir, defect, replace(base_span, sampling_hz=fs), vehicles=vehicles,
                                         workers=workers, progress=progress, gains=gains)
                a, b = held_out_split(d_fs, test_speeds_kmh)
                for v in vehicles:
                    _log(f"{defect} {v}: Table 12 at {fs:g} Hz", progress)
                    m, _ = train_degree(d_fs.subset(a & (d_fs.vehicle == v)), settings=st)
                    res["table12"][defect][v][f"{fs:g}"] = evaluate_degree(m, d_fs.subset(b & (d_fs.vehicle == v)))["accuracy"]
                    save()
    if "11" in tables and svm:  # phase 6: feature-vector SVM
        for defect in defects:
            train_of, test_of = splits[defect]
            n_cls = degree_classes(defect).num_classes
            for v in vehicles:
                _log(f"{defect} {v}: SVM on feature vectors", progress)
                _, f_tr = svm_features(dataset_dir, train_of[v], workers)
                _, f_te = svm_features(dataset_dir, test_of[v], workers)
                res["table11"][defect][v]["svm"] = svm_degree_baseline(f_tr, train_of[v].y, f_te, test_of[v].y,
                                                                       n_cls, st.seed)["accuracy"]
                save()
    save()
    return res
