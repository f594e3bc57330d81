"""Training loops of stage 2 (degree network) and stage 3 (MFMM transfer), seed 000 §5.2-5.3.

* :func:`fit_degree_model` trains a degree network on labelled spans ``X (N, nw, 5, L)`` with a
  stratified validation split, early stopping on the validation loss (best weights restored),
  ReduceLROnPlateau, optional checkpoints and a tqdm progress bar.
* :func:`fit_transfer` adapts a trained network to an unlabelled target vehicle: the same network
  (shared weights) sees a labelled source batch and an unlabelled target batch at each step;
  the MFMM objective (``CE + k1 MMD + k2 CORAL + k3 MOM``, Eq. 26) acts on the features of the
  domain adaptation layer, the second FC layer of the head (``model.features``). Target labels,
  when given, are used for monitoring only (never for the loss or for model selection).

Determinism: every random draw (split, initialisation, batch order, dropout) derives from
``seed``; torch's global RNG is forked, so the caller's RNG state is untouched. On CPU the same
inputs and seed give bit-identical weights. A GPU is used when present (``device=None``) unless
``device="cpu"`` is passed. The thread count is the caller's (``torch.set_num_threads``);
``num_threads`` sets it for the call and restores it afterwards.
"""

from __future__ import annotations

import copy
import hashlib
import math
import time
from contextlib import contextmanager
from pathlib import Path
from typing import Any, Iterator, Sequence

import numpy as np
import torch
import torch.nn.functional as F
from torch import Tensor, nn

from .resnet1d import MultiWheelsetResNet1d
from .transfer_losses import DEFAULT_BANDWIDTH_MULTIPLIERS, mfmm_loss

try:  # tqdm is an installed dependency; keep the module importable without it
    from tqdm.auto import tqdm
except ImportError:  # pragma: no cover
    tqdm = None

__all__ = [
    "resolve_device",
    "channel_rms",
    "stratified_split",
    "fit_degree_model",
    "fit_transfer",
    "predict_labels",
    "evaluate_accuracy",
    "plot_training_history",
    "adapt_batchnorm",
    "crop_inputs",
    "pseudo_labels",
]


def resolve_device(device: str | torch.device | None = None) -> torch.device:
    """``device`` as a torch.device; None picks CUDA when available, else CPU."""
    if device is None:
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    return torch.device(device)


def _as_inputs(X: Any, name: str) -> Tensor:
    if isinstance(X, Tensor):
        t = X.float()
    else:
        a = np.asarray(X, dtype=np.float32)
        # read-only arrays (a worker process's memory map) are copied: torch tensors are writable
        t = torch.from_numpy(a if a.flags.writeable else a.copy())
    if t.ndim != 4 or t.shape[0] < 1:
        raise ValueError(f"{name} must have shape (N, n_wheelsets, channels, L); got {tuple(t.shape)}")
    if not torch.isfinite(t).all():
        raise ValueError(f"{name} contains NaN or inf")
    return t


def _as_labels(y: Any, n: int, num_classes: int | None, name: str) -> Tensor:
    a = np.asarray(y)
    if a.shape != (n,) or not np.issubdtype(a.dtype, np.integer):
        raise ValueError(f"{name} must be an integer array of shape ({n},); got shape {a.shape}, dtype {a.dtype}")
    if a.min() < 0 or (num_classes is not None and a.max() >= num_classes):
        raise ValueError(f"{name} must hold labels in 0..{(num_classes or 0) - 1}; got {a.min()}..{a.max()}")
    return torch.as_tensor(a, dtype=torch.long)


def channel_rms(X: Tensor | np.ndarray) -> Tensor:
    """Root mean square of each channel over samples, wheelsets and time: (N, nw, C, L) -> (C,)."""
    x = torch.as_tensor(X, dtype=torch.float32)
    return torch.sqrt((x.double() ** 2).mean(dim=(0, 1, 3))).float()


def stratified_split(y: np.ndarray, val_fraction: float, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Per-class random split: about ``val_fraction`` of every class goes to validation.

    Classes with a single sample stay in training. Returns sorted (train_idx, val_idx).
    """
    if not 0.0 <= val_fraction < 1.0:
        raise ValueError(f"val_fraction must be in [0, 1); got {val_fraction!r}")
    rng = np.random.default_rng(seed)
    y = np.asarray(y)
    val: list[np.ndarray] = []
    for c in np.unique(y):
        idx = rng.permutation(np.flatnonzero(y == c))
        k = int(round(val_fraction * idx.size)) if idx.size > 1 else 0
        val.append(idx[:k])
    val_idx = np.sort(np.concatenate(val)) if val else np.array([], dtype=int)
    train_idx = np.setdiff1d(np.arange(y.size), val_idx)
    return train_idx, val_idx


@contextmanager
def _threads(num_threads: int | None) -> Iterator[None]:
    if num_threads is None:
        yield
        return
    old = torch.get_num_threads()
    torch.set_num_threads(int(num_threads))
    try:
        yield
    finally:
        torch.set_num_threads(old)


def _progress(iterable: Any, enabled: bool, desc: str, leave: bool = True) -> Any:
    if enabled and tqdm is not None:
        return tqdm(iterable, desc=desc, leave=leave)
    return iterable


@torch.no_grad()
def _evaluate(model: nn.Module, X: Tensor, y: Tensor, device: torch.device, batch_size: int,
              soft: Tensor | None = None) -> tuple[float, float]:
    """Mean cross-entropy (against ``soft[y]`` when soft labels are given) and accuracy."""
    model.eval()
    loss_sum, correct = 0.0, 0
    for i in range(0, X.shape[0], batch_size):
        xb, yb = X[i:i + batch_size].to(device), y[i:i + batch_size].to(device)
        logits = model(xb)
        loss_sum += float(F.cross_entropy(logits, yb if soft is None else soft[yb], reduction="sum"))
        correct += int((logits.argmax(1) == yb).sum())
    return loss_sum / X.shape[0], correct / X.shape[0]


def predict_labels(model: nn.Module, X: Any, batch_size: int = 256,
                   device: str | torch.device | None = None) -> np.ndarray:
    """Predicted labels ``(N,)`` of inputs ``(N, nw, C, L)`` (eval mode, no gradient)."""
    return _batched_outputs(model, X, batch_size, device, lambda z: z.argmax(1)).numpy()


def _batched_outputs(model: nn.Module, X: Any, batch_size: int, device: str | torch.device | None,
                     reduce: Any) -> Tensor:
    """``reduce(model(batch))`` over the batches of ``X``, concatenated on the CPU (eval mode, no gradient)."""
    dev = resolve_device(device)
    x = _as_inputs(X, "X")
    model = model.to(dev).eval()
    out = []
    with torch.no_grad():
        for i in range(0, x.shape[0], batch_size):
            out.append(reduce(model(x[i:i + batch_size].to(dev))).cpu())
    return torch.cat(out)


def pseudo_labels(teacher: nn.Module, X: Any, threshold: float, batch_size: int = 256,
                  device: str | torch.device | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Confident labels of unlabelled inputs ``(N, nw, C, L)`` by a ``teacher`` network.

    Parameters
    ----------
    teacher : nn.Module
        Classifier returning logits (or log-probabilities, as a
        :class:`~rail_detect.ensemble.SeedEnsemble`); run in eval mode.
    threshold : float in (0, 1]
        Least softmax probability of the top class for a label.

    Returns
    -------
    labels : int64 array (N,)
        The teacher's class where its probability is at least ``threshold``, else ``-1``.
    confidence : float array (N,)
        The top-class probability.
    """
    if not 0 < threshold <= 1:
        raise ValueError(f"threshold must be in (0, 1] (a probability); got {threshold!r}")
    conf, top = _batched_outputs(teacher, X, batch_size, device, lambda z: torch.softmax(z, dim=1)).max(dim=1)
    labels = np.where(conf.numpy() >= threshold, top.numpy(), -1).astype(np.int64)
    return labels, conf.numpy().astype(np.float64)


def evaluate_accuracy(model: nn.Module, X: Any, y: Any, batch_size: int = 256,
                      device: str | torch.device | None = None) -> float:
    """Fraction of correctly predicted labels."""
    pred = predict_labels(model, X, batch_size, device)
    yy = np.asarray(y)
    if yy.shape != pred.shape:
        raise ValueError(f"y must have shape {pred.shape}; got {yy.shape}")
    return float((pred == yy).mean())


def crop_inputs(X: Tensor, offsets: Any, length: int, rms_normalise: bool = False) -> Tensor:
    """``X[i, ..., offsets[i]:offsets[i] + length]`` for every sample of ``X (N, ..., L)``.

    ``rms_normalise``: divide the acceleration channels 1-4 of each crop of ``X (N, nw, 5, L)``
    by the RMS of its reference channels 1-2 over its wheelsets and samples
    (:func:`~rail_detect.degree_data.normalise_reference_rms`, the node's normalisation of the
    span it reads).
    """
    k = torch.as_tensor(np.asarray(offsets), dtype=torch.long)
    idx = k[:, None] + torch.arange(length)[None, :]
    shape = (X.shape[0],) + (1,) * (X.dim() - 2) + (length,)
    out = X.gather(-1, idx.reshape(shape).expand(*X.shape[:-1], length))
    if rms_normalise:
        if out.dim() != 4 or out.shape[2] < 5:
            raise ValueError(f"rms_normalise needs inputs (N, nw, 5, L); got {tuple(X.shape)}")
        rms = out[:, :, 1:3].double().pow(2).mean(dim=(1, 2, 3), keepdim=True).sqrt().clamp_min(1e-12)
        out[:, :, 1:5] /= rms.to(out.dtype)  # gather made a new tensor: X is left as it was
    return out


def _save_checkpoint(path: Path, model: nn.Module, epoch: int, history: dict[str, list[float]],
                     optimizer: torch.optim.Optimizer | None = None,
                     resume_state: dict[str, Any] | None = None) -> None:
    payload: dict[str, Any] = {
        "epoch": epoch,
        "state_dict": {k: v.detach().cpu() for k, v in model.state_dict().items()},
        "history": {k: list(map(float, v)) for k, v in history.items()},
    }
    if optimizer is not None:
        payload["optimizer"] = optimizer.state_dict()
    if resume_state is not None:
        payload["resume"] = resume_state
    tmp = path.with_suffix(path.suffix + ".tmp")
    torch.save(payload, tmp)
    tmp.replace(path)


def _load_resume_state(path: Path, n: int, n_train: int, n_val: int) -> dict[str, Any]:
    """A ``last.pt`` written by :func:`fit_degree_model`, checked against the data given now."""
    saved = torch.load(path, map_location="cpu", weights_only=False)
    r = saved.get("resume")
    if r is None or "optimizer" not in saved:
        raise ValueError(f"{path}: no resume state (written by an older version, or not a last.pt); "
                         "remove it to start afresh")
    if (r["n_samples"], r["n_train"], r["n_val"]) != (n, n_train, n_val):
        raise ValueError(f"{path}: written for {r['n_samples']} samples ({r['n_train']} train / "
                         f"{r['n_val']} validation), given {n} ({n_train} / {n_val}); resume needs the same data")
    return saved


def _fit_fingerprint(X: torch.Tensor, y: torch.Tensor, place: torch.Tensor | None,
                     settings: dict[str, Any]) -> dict[str, Any]:
    """What a resumed run must share with the run that wrote ``last.pt``: a SHA-256 of the inputs,
    labels and place targets (the same count of other values, e.g. another span configuration,
    is other data) and the settings that shape the optimisation (all but ``epochs``)."""
    h = hashlib.sha256()
    for t in (X, y) if place is None else (X, y, place):
        a = t.detach().cpu().contiguous().numpy()
        h.update(f"{a.dtype}{a.shape}".encode())
        h.update(memoryview(a).cast("B"))
    return {"data_sha256": h.hexdigest(), "settings": dict(settings)}


def _check_fit_fingerprint(path: Path, saved: dict[str, Any] | None, now: dict[str, Any]) -> None:
    """Refuse to resume ``path`` with other data or settings; older checkpoints carry no fingerprint."""
    if saved is None:
        return
    changed = [f"{k} (checkpoint {saved['settings'].get(k)!r}, given {v!r})"
               for k, v in now["settings"].items() if saved["settings"].get(k) != v]
    if changed:
        raise ValueError(f"{path} was written with other settings: {'; '.join(changed)}; resume it with "
                         "the same settings (only epochs may change), or remove it to start afresh")
    if saved["data_sha256"] != now["data_sha256"]:
        raise ValueError(f"{path} was written for other inputs (the same count, other values: e.g. another "
                         "span configuration or dataset); resume needs the same data, or remove it to start afresh")


def fit_degree_model(
    X: Any,
    y: Any,
    *,
    num_classes: int | None = None,
    model: nn.Module | None = None,
    model_kwargs: dict[str, Any] | None = None,
    val_fraction: float = 0.2,
    epochs: int = 60,
    batch_size: int = 32,
    lr: float = 1e-3,
    weight_decay: float = 1e-4,
    patience: int = 10,
    seed: int = 0,
    checkpoint_dir: str | Path | None = None,
    progress: bool = True,
    device: str | torch.device | None = None,
    num_threads: int | None = None,
    stop_at_train_accuracy: float | None = None,
    select_on: str = "val_loss",
    crop_length: int | None = None,
    crop_rms_normalise: bool = False,
    offset_weight: float = 0.0,
    place_targets: Any | None = None,
    place_weight: float = 0.0,
    ordinal_sigma: float = 0.0,
    resume: bool = False,
) -> tuple[nn.Module, dict[str, Any]]:
    """Train a stage-2 degree network.

    Parameters
    ----------
    X : array_like, shape (N, n_wheelsets, channels, L)
        Inputs from :func:`~rail_detect.degree_input.build_degree_input`, stacked.
    y : array_like of int, shape (N,)
        Labels (see :mod:`~rail_detect.degree_classes`).
    num_classes : int, optional
        Number of classes; default ``max(y) + 1`` (pass it when a class may be absent).
    model : nn.Module, optional
        A network to train (e.g. a Table-13 baseline); default a
        :class:`~rail_detect.resnet1d.MultiWheelsetResNet1d` built from ``X``'s shape and
        ``model_kwargs``, initialised from ``seed``.
    val_fraction : float, default 0.2
        Stratified validation share for early stopping (0: monitor the training loss).
    epochs, batch_size, lr, weight_decay : training schedule (AdamW; the learning rate halves
        after ``max(2, patience // 2)`` epochs without improvement).
    patience : int, default 10
        Epochs without a better monitored loss before stopping; the best weights are restored.
    seed : int, default 0
    checkpoint_dir : path, optional
        Writes ``best.pt`` (best weights) and ``last.pt`` (weights + optimizer) each epoch.
    progress : bool, default True
        tqdm bar over the epochs.
    device : str or torch.device, optional
        Default CUDA when available, else CPU. The returned model is on the CPU, in eval mode.
    num_threads : int, optional
        torch CPU threads for this call (default: leave the caller's setting).
    stop_at_train_accuracy : float, optional
        Also stop once the accuracy on the training split, evaluated in eval mode after the
        epoch, reaches this value (e.g. 1.0); recorded as ``train_eval_acc``.
    select_on : {"val_loss", "val_accuracy"}, default "val_loss"
        What picks the best epoch and counts patience. ``val_accuracy``: the highest validation
        accuracy, ties going to the lower validation loss (the loss keeps rising once the network
        grows confident on its few wrong runs while the accuracy still improves). The learning
        rate schedule follows the validation loss either way. Without a validation split both
        use the training loss.
    crop_length : int, optional
        Train on crops of this many samples of inputs built with margins
        (:attr:`~rail_detect.degree_data.DegreeSpanConfig.start_jitter_m`): each training sample
        is cut at a start drawn uniformly over ``L - crop_length + 1`` offsets every epoch, each
        validation sample at one start drawn once (``seed``), so the best epoch is the one that
        reads shifted spans best. Default: the whole inputs.
    crop_rms_normalise : bool, default False
        Normalise each crop by its own reference RMS (``crop_inputs(rms_normalise=True)``), for
        inputs built with :attr:`~rail_detect.degree_data.DegreeSpanConfig.reference_rms_normalise`.
    offset_weight : float, default 0.0
        With ``crop_length``: add ``offset_weight`` x smooth-L1 (beta 0.1) of each training crop's
        start shift (its offset from the centred crop, as a fraction of the largest shift, in
        [-1, 1]), predicted by a linear head on the adaptation features (``model.features``;
        needs ``model.head.fc3`` / ``model.head.drop``). The head is used only in training (and
        kept in ``last.pt`` for ``resume``): the returned model is the classifier alone.
        ``history["val_offset_mae"]`` gives the head's mean absolute error on the validation
        crops, in samples.
    place_targets : array_like, shape (N, k), optional
        Per-sample regression targets that do not change with the crop, e.g. where the defect lies
        against the slab joints and fasteners (:func:`~rail_detect.degree_data.defect_place_targets`).
    place_weight : float, default 0.0
        With ``place_targets``: add ``place_weight`` x smooth-L1 (beta 0.1) of them, predicted by a
        linear head on the adaptation features (needs ``model.head.fc3``). Like the start-shift head
        it is used only in training; ``history["val_place_mae"]`` gives its mean absolute error on
        the validation samples.
    ordinal_sigma : float, default 0.0
        Train on soft ordinal labels (:func:`ordinal_soft_labels`, SORD): the cross-entropy of each
        training sample is taken against a Gaussian over the class indices centred on its label, of
        this standard deviation in classes, instead of the one-hot label. 0: the plain
        cross-entropy. The validation loss (schedule, and the epoch with ``select_on="val_loss"``)
        is taken against the same soft labels: the plain cross-entropy of a network fitted to soft
        labels rises as it learns them, and would pick the first epochs.
    resume : bool, default False
        Go on from ``checkpoint_dir/last.pt`` when it is there: weights, optimizer, learning-rate
        schedule, random streams, best epoch and patience count, so that a run cut off (or
        called again with more ``epochs``) ends as one uninterrupted run would. The same data
        and settings must be given (only ``epochs`` may change): other inputs, even of the same
        count, or another setting (e.g. ``ordinal_sigma``, ``lr``) are refused, naming what
        differs. A run that stopped early stays stopped. Without the file the run starts afresh.

    Returns
    -------
    model : nn.Module
    history : dict
        Per-epoch lists ``epoch, train_loss, train_acc, val_loss, val_acc, lr, time_s`` and the
        scalars ``best_epoch``, ``stopped_early``, ``train_indices``, ``val_indices``, ``device``.
    """
    Xt = _as_inputs(X, "X")
    n = Xt.shape[0]
    ya = np.asarray(y)
    if num_classes is None and ya.size:
        num_classes = int(np.max(ya)) + 1
    yt = _as_labels(ya, n, num_classes, "y")
    if epochs < 1 or batch_size < 1 or patience < 1:
        raise ValueError("epochs, batch_size and patience must be >= 1")
    if select_on not in ("val_loss", "val_accuracy"):
        raise ValueError(f"select_on must be 'val_loss' or 'val_accuracy'; got {select_on!r}")
    soft = ordinal_soft_labels(num_classes, ordinal_sigma) if ordinal_sigma else None
    if resume and checkpoint_dir is None:
        raise ValueError("resume needs checkpoint_dir (where last.pt is)")
    full = Xt.shape[-1]
    crop = full if crop_length is None else int(crop_length)
    if not 1 <= crop <= full:
        raise ValueError(f"crop_length must be in 1..{full} (the input length); got {crop_length!r}")
    if offset_weight < 0 or (offset_weight > 0 and crop == full):
        raise ValueError(f"offset_weight must be >= 0, and > 0 only with crop_length < {full} "
                         f"(a start shift to learn); got {offset_weight!r} with crop_length {crop_length!r}")
    place = None
    if place_weight < 0 or (place_weight > 0) != (place_targets is not None):
        raise ValueError(f"place_weight must be >= 0, and > 0 exactly when place_targets are given; got "
                         f"{place_weight!r} with place_targets {'given' if place_targets is not None else 'None'}")
    if place_targets is not None:
        place = torch.as_tensor(np.asarray(place_targets, dtype=np.float32))
        if place.ndim != 2 or place.shape[0] != n or not bool(torch.isfinite(place).all()):
            raise ValueError(f"place_targets must be finite, of shape ({n}, k); got {tuple(place.shape)}")
    dev = resolve_device(device)
    if soft is not None:
        soft = soft.to(dev)
    train_idx, val_idx = stratified_split(ya, val_fraction, seed)
    ckpt = Path(checkpoint_dir) if checkpoint_dir is not None else None
    if ckpt is not None:
        ckpt.mkdir(parents=True, exist_ok=True)
        fingerprint = _fit_fingerprint(Xt, yt, place, dict(
            num_classes=int(num_classes), val_fraction=float(val_fraction), batch_size=int(batch_size),
            lr=float(lr), weight_decay=float(weight_decay), patience=int(patience), seed=int(seed),
            select_on=select_on, crop_length=int(crop), crop_rms_normalise=bool(crop_rms_normalise),
            offset_weight=float(offset_weight), place_weight=float(place_weight),
            ordinal_sigma=float(ordinal_sigma)))

    with _threads(num_threads), torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        if model is None:
            model = MultiWheelsetResNet1d(num_classes, n_wheelsets=Xt.shape[1], in_channels=Xt.shape[2],
                                          **(model_kwargs or {}))
        spare = full - crop
        centre = crop_inputs(Xt, np.full(n, spare // 2), crop, crop_rms_normalise and spare > 0)
        if hasattr(model, "set_input_scale"):
            model.set_input_scale(channel_rms(centre[train_idx]))
        model = model.to(dev)
        params = list(model.parameters())
        offset_head = None
        if offset_weight > 0:
            if not hasattr(getattr(model, "head", None), "fc3"):
                raise ValueError(f"offset_weight needs a network with a ClassifierHead (model.head.fc3); "
                                 f"a {type(model).__name__} has none")
            offset_head = nn.Linear(model.head.fc3.in_features, 1).to(dev)
            params += list(offset_head.parameters())
        place_head = None
        if place is not None:
            if not hasattr(getattr(model, "head", None), "fc3"):
                raise ValueError(f"place_weight needs a network with a ClassifierHead (model.head.fc3); "
                                 f"a {type(model).__name__} has none")
            place_head = nn.Linear(model.head.fc3.in_features, place.shape[1]).to(dev)
            params += list(place_head.parameters())
        opt = torch.optim.AdamW(params, lr=lr, weight_decay=weight_decay)
        sched = torch.optim.lr_scheduler.ReduceLROnPlateau(opt, factor=0.5, patience=max(2, patience // 2))
        rng = np.random.default_rng(seed + 1)
        Xtr, ytr = Xt[train_idx], yt[train_idx]
        Xva, yva = Xt[val_idx], yt[val_idx]
        if place is not None:
            Ptr, Pva = place[train_idx], place[val_idx]
        if spare:
            val_offsets = np.random.default_rng(seed + 2).integers(0, spare + 1, len(val_idx))
            Xva = crop_inputs(Xva, val_offsets, crop, crop_rms_normalise)
        hist: dict[str, list[float]] = {k: [] for k in
                                        ("epoch", "train_loss", "train_acc", "val_loss", "val_acc", "lr", "time_s")}
        best_loss, best_acc, best_epoch, best_state, bad = math.inf, -1.0, 0, None, 0
        stopped_early = False
        first_epoch = 1
        if resume and (ckpt / "last.pt").exists():
            saved = _load_resume_state(ckpt / "last.pt", n, len(train_idx), len(val_idx))
            r = saved["resume"]
            if (offset_head is None) != (r.get("offset_head") is None):
                raise ValueError(f"{ckpt / 'last.pt'} was written with offset_weight "
                                 f"{'> 0' if r.get('offset_head') is not None else '0'}; resume it the same way")
            if (place_head is None) != (r.get("place_head") is None):
                raise ValueError(f"{ckpt / 'last.pt'} was written with place_weight "
                                 f"{'> 0' if r.get('place_head') is not None else '0'}; resume it the same way")
            _check_fit_fingerprint(ckpt / "last.pt", r.get("fit"), fingerprint)
            model.load_state_dict(saved["state_dict"])
            opt.load_state_dict(saved["optimizer"])
            sched.load_state_dict(r["scheduler"])
            rng.bit_generator.state = r["numpy_rng"]
            torch.set_rng_state(r["torch_rng"])
            best_loss, best_acc, best_epoch, bad = r["best_loss"], r["best_acc"], r["best_epoch"], r["bad"]
            best_state, stopped_early = r["best_state"], bool(r["stopped_early"])
            if offset_head is not None:
                offset_head.load_state_dict(r["offset_head"])
            if place_head is not None:
                place_head.load_state_dict(r["place_head"])
            hist = {k: list(v) for k, v in saved["history"].items()}
            hist["epoch"] = [int(e) for e in hist["epoch"]]
            first_epoch = int(saved["epoch"]) + 1
        last_epoch = first_epoch - 1 if stopped_early else epochs
        bar = _progress(range(first_epoch, last_epoch + 1), progress, "stage 2")
        for epoch in bar:
            t0 = time.perf_counter()
            model.train()
            perm = torch.as_tensor(rng.permutation(len(train_idx)))
            loss_sum, correct, seen = 0.0, 0, 0
            for i in _progress(range(0, len(perm), batch_size), progress, f"epoch {epoch} batches", False):
                bi = perm[i:i + batch_size]
                if len(bi) < 2 and len(perm) > 1:  # BatchNorm needs >= 2 samples
                    continue
                xb, yb = Xtr[bi], ytr[bi].to(dev)
                if spare:
                    offsets = rng.integers(0, spare + 1, len(bi))
                    xb = crop_inputs(xb, offsets, crop, crop_rms_normalise)
                xb = xb.to(dev)
                target = yb if soft is None else soft[yb]
                if offset_head is None and place_head is None:
                    logits = model(xb)
                    loss = F.cross_entropy(logits, target)
                else:
                    feats, logits = _features_and_logits(model, xb)
                    loss = F.cross_entropy(logits, target)
                    if offset_head is not None:
                        shift = torch.as_tensor(_offset_target(offsets, spare), dtype=feats.dtype, device=dev)
                        loss = loss + offset_weight * F.smooth_l1_loss(offset_head(feats).squeeze(1), shift, beta=0.1)
                    if place_head is not None:
                        loss = loss + place_weight * F.smooth_l1_loss(place_head(feats), Ptr[bi].to(dev), beta=0.1)
                opt.zero_grad(set_to_none=True)
                loss.backward()
                opt.step()
                loss_sum += float(loss.detach()) * len(bi)
                correct += int((logits.argmax(1) == yb).sum())
                seen += len(bi)
            train_loss, train_acc = loss_sum / max(seen, 1), correct / max(seen, 1)
            if len(val_idx):
                val_loss, val_acc = _evaluate(model, Xva, yva, dev, 2 * batch_size, soft)
                monitored = val_loss
                if offset_head is not None:
                    hist.setdefault("val_offset_mae", []).append(
                        _offset_mae(model, offset_head, Xva, val_offsets, spare, dev, 2 * batch_size))
                if place_head is not None:
                    hist.setdefault("val_place_mae", []).append(
                        _place_mae(model, place_head, Xva, Pva, dev, 2 * batch_size))
            else:
                val_loss, val_acc = float("nan"), float("nan")
                monitored = train_loss
            sched.step(monitored)
            for k, v in (("epoch", epoch), ("train_loss", train_loss), ("train_acc", train_acc),
                         ("val_loss", val_loss), ("val_acc", val_acc), ("lr", opt.param_groups[0]["lr"]),
                         ("time_s", time.perf_counter() - t0)):
                hist[k].append(v)
            if select_on == "val_accuracy" and len(val_idx):
                better = val_acc > best_acc + 1e-9 or (abs(val_acc - best_acc) <= 1e-9
                                                        and monitored < best_loss - 1e-6)
            else:
                better = monitored < best_loss - 1e-6
            if better:
                best_loss, best_acc, best_epoch, bad = monitored, val_acc, epoch, 0
                best_state = {k: v.detach().clone() for k, v in model.state_dict().items()}
                if ckpt is not None:
                    _save_checkpoint(ckpt / "best.pt", model, epoch, hist)
            else:
                bad += 1
            stopped_early = bad >= patience
            if ckpt is not None:
                _save_checkpoint(ckpt / "last.pt", model, epoch, hist, opt, resume_state={
                    "scheduler": sched.state_dict(), "numpy_rng": rng.bit_generator.state,
                    "torch_rng": torch.get_rng_state(), "best_loss": best_loss, "best_acc": best_acc,
                    "best_epoch": best_epoch, "bad": bad, "stopped_early": stopped_early,
                    "best_state": best_state, "n_samples": n, "n_train": len(train_idx),
                    "n_val": len(val_idx), "fit": fingerprint,
                    "offset_head": None if offset_head is None else offset_head.state_dict(),
                    "place_head": None if place_head is None else place_head.state_dict()})
            if hasattr(bar, "set_postfix"):
                bar.set_postfix(loss=f"{train_loss:.3f}", acc=f"{train_acc:.3f}", val_acc=f"{val_acc:.3f}")
            if stop_at_train_accuracy is not None:
                # judged in eval mode (running BN statistics), i.e. as the model will be used
                fit_acc = _evaluate(model, centre[train_idx], ytr, dev, 2 * batch_size)[1]
                hist.setdefault("train_eval_acc", []).append(fit_acc)
                if fit_acc >= stop_at_train_accuracy:
                    best_state = {k: v.detach().clone() for k, v in model.state_dict().items()}
                    best_epoch = epoch
                    stopped_early = False
                    break
            if stopped_early:
                break
        if best_state is not None:
            model.load_state_dict(best_state)
    model = model.cpu().eval()
    history: dict[str, Any] = dict(hist)
    history.update(best_epoch=best_epoch, stopped_early=stopped_early, device=str(dev),
                   train_indices=train_idx.tolist(), val_indices=val_idx.tolist())
    return model, history


def ordinal_soft_labels(num_classes: int, sigma: float) -> Tensor:
    """Soft ordinal labels (SORD, Diaz & Marathe, CVPR 2019), shape (num_classes, num_classes).

    Row ``y`` is the target distribution of label ``y``: ``q_k = exp(-(k - y)^2 / (2 sigma^2))``,
    normalised to sum 1, so a neighbouring degree class costs less than a distant one. ``sigma`` is
    in classes (0.5: the true class keeps 0.78 of the mass, each neighbour 0.106).
    """
    if num_classes is None or int(num_classes) < 1:
        raise ValueError(f"num_classes must be >= 1 for ordinal soft labels; got {num_classes!r}")
    if not (isinstance(sigma, (int, float)) and math.isfinite(sigma) and sigma > 0):
        raise ValueError(f"ordinal_sigma must be a finite number > 0 (classes), or 0 for one-hot labels; "
                         f"got {sigma!r}")
    k = torch.arange(int(num_classes), dtype=torch.float64)
    q = torch.exp(-(k[None, :] - k[:, None]) ** 2 / (2.0 * float(sigma) ** 2))
    return (q / q.sum(1, keepdim=True)).float()


def _offset_target(offsets: np.ndarray, spare: int) -> np.ndarray:
    """Crop offsets as start shifts from the centred crop, a fraction of the largest shift."""
    half = spare // 2
    return (np.asarray(offsets, dtype=float) - half) / max(half, 1)


@torch.no_grad()
def _offset_mae(model: nn.Module, head: nn.Module, X: Tensor, offsets: np.ndarray, spare: int,
                device: torch.device, batch_size: int) -> float:
    """Mean absolute error of the start-shift head on crops ``X`` cut at ``offsets``, in samples."""
    pred = _head_predictions(model, head, X, device, batch_size).squeeze(1).double().numpy()
    return float(np.mean(np.abs(pred - _offset_target(offsets, spare))) * max(spare // 2, 1))


@torch.no_grad()
def _place_mae(model: nn.Module, head: nn.Module, X: Tensor, targets: Tensor, device: torch.device,
               batch_size: int) -> float:
    """Mean absolute error of the place head on samples ``X`` against ``targets`` (N, k)."""
    return float((_head_predictions(model, head, X, device, batch_size) - targets).abs().mean())


@torch.no_grad()
def _head_predictions(model: nn.Module, head: nn.Module, X: Tensor, device: torch.device,
                      batch_size: int) -> Tensor:
    """An auxiliary head's outputs (N, k) on the adaptation features of ``X``, in eval mode (on the
    CPU); the head goes back to training mode after."""
    model.eval()
    head.eval()
    pred = torch.cat([head(_features_and_logits(model, X[i:i + batch_size].to(device))[0]).cpu()
                      for i in range(0, X.shape[0], batch_size)])
    head.train()
    return pred


@torch.no_grad()
def adapt_batchnorm(model: nn.Module, X: Any, batch_size: int = 64,
                    device: str | torch.device | None = None) -> nn.Module:
    """Copy of ``model`` whose BatchNorm running statistics are re-estimated on ``X`` (AdaBN).

    Every ``BatchNorm1d`` is reset and accumulates the exact (cumulative, ``momentum=None``)
    average of its batch means and variances over ``X``; weights are unchanged, dropout is off.
    Applied to unlabelled target spans this normalises each layer with the target vehicle's
    statistics (Li et al. 2016, "Revisiting batch normalization for practical domain adaptation").

    Returns
    -------
    nn.Module
        The adapted copy, on the CPU, in eval mode (``model`` itself is not modified).
    """
    dev = resolve_device(device)
    x = _as_inputs(X, "X")
    m = copy.deepcopy(model).to(dev)
    bns = [mod for mod in m.modules() if isinstance(mod, nn.modules.batchnorm._BatchNorm)]
    saved = [b.momentum for b in bns]
    for b in bns:
        b.reset_running_stats()
        b.momentum = None
    m.train()
    for mod in m.modules():
        if isinstance(mod, nn.Dropout):
            mod.eval()
    for i in range(0, x.shape[0], batch_size):
        m(x[i:i + batch_size].to(dev))
    for b, mom in zip(bns, saved):
        b.momentum = mom
    return m.cpu().eval()


def _features_and_logits(model: nn.Module, x: Tensor) -> tuple[Tensor, Tensor]:
    head = model.head
    feats = head.features(model.backbone(x))
    return feats, head.fc3(head.drop(feats))


@torch.no_grad()
def adaptation_features(model: nn.Module, X: Any, batch_size: int = 128) -> tuple[np.ndarray, np.ndarray]:
    """The features stage 3 aligns and the predicted labels of a network or seed ensemble, in eval mode.

    Returns ``(features, labels)``: ``(N, members x d)`` (an ensemble's members' features side by
    side; ``d`` = ``model.head.fc3.in_features``) and ``(N,)`` from the mean member probability.
    """
    from .ensemble import ensemble_members

    x = _as_inputs(X, "X")
    if x.shape[0] == 0:
        raise ValueError("X holds no samples")
    was = model.training
    model.eval()
    try:
        feats, prob = [], 0.0
        for m in ensemble_members(model):
            out = [_features_and_logits(m, x[i:i + batch_size]) for i in range(0, x.shape[0], batch_size)]
            feats.append(torch.cat([f for f, _ in out]).numpy())
            prob = prob + torch.cat([torch.softmax(lg, 1) for _, lg in out]).numpy()
    finally:
        model.train(was)
    return np.concatenate(feats, axis=1), np.asarray(prob).argmax(1)


def fit_transfer(
    source_model: nn.Module,
    Xs: Any,
    ys: Any,
    Xt_unlabelled: Any,
    *,
    k1: float = 1.0,
    k2: float = 1.0,
    k3: float = 1.0,
    epochs: int = 20,
    batch_size: int = 32,
    lr: float = 3e-4,
    weight_decay: float = 1e-4,
    moment_order: int = 5,
    bandwidth_multipliers: Sequence[float] = DEFAULT_BANDWIDTH_MULTIPLIERS,
    seed: int = 0,
    checkpoint_dir: str | Path | None = None,
    progress: bool = True,
    device: str | torch.device | None = None,
    num_threads: int | None = None,
    Xt_monitor: Any = None,
    yt_monitor: Any = None,
    target_batchnorm: bool = False,
    crop_length: int | None = None,
    crop_rms_normalise: bool = False,
    yt_pseudo: Any = None,
    pseudo_weight: float = 1.0,
) -> tuple[nn.Module, dict[str, Any]]:
    """Stage 3: adapt a trained degree network to an unlabelled target domain with MFMM.

    A copy of ``source_model`` (the source model is not modified) is trained for ``epochs``
    passes over the source data; each step concatenates a source batch and a target batch
    (``batch_size`` each, target cycled) into one forward pass (shared weights, shared batch
    statistics) and minimises ``CE(source) + k1 MMD + k2 CORAL + k3 MOM`` on the adaptation-layer
    features. ``k1 = k2 = k3 = 0`` is source-only fine-tuning; one non-zero coefficient gives the
    single-loss rows of Table 14. There is no early stopping (no target labels); the final
    weights are returned. The input scale of the source model is kept.

    Parameters
    ----------
    source_model : nn.Module
        Trained network with ``backbone`` and a :class:`~rail_detect.resnet1d.ClassifierHead`
        ``head`` (all models of this package).
    Xs : array_like, shape (N_s, nw, C, L); ys : int array (N_s,)
        Labelled source spans.
    Xt_unlabelled : array_like, shape (N_t, nw, C, L)
        Target spans; no labels.
    k1, k2, k3 : float
        Weights of MMD, CORAL and MOM (Eq. 26).
    Xt_monitor, yt_monitor : optional
        Labelled target data used only to record ``target_acc`` per epoch in the history.
    target_batchnorm : bool, default False
        After training, re-estimate the BatchNorm statistics on ``Xt_unlabelled``
        (:func:`adapt_batchnorm`); the returned model is then specific to the target vehicle.
    crop_length : int, optional
        ``Xs`` and ``Xt_unlabelled`` are inputs with start-jitter margins: every step cuts each
        source and target sample of its batch at a start drawn afresh, uniformly over
        ``L - crop_length + 1`` offsets (as :func:`fit_degree_model` trains), and the BatchNorm
        statistics are re-estimated on target crops cut once at drawn starts. ``Xt_monitor``
        must then be cut already. Default: the whole inputs, as given.
    crop_rms_normalise : bool, default False
        Normalise each crop by its own reference RMS (``crop_inputs(rms_normalise=True)``).
    yt_pseudo : int array (N_t,), optional
        Pseudo-labels of the target spans (:func:`pseudo_labels`; ``-1``: none). Each step adds
        ``pseudo_weight`` times the cross-entropy of the batch's pseudo-labelled target spans
        (self-training). Default: none, the objective of Eq. 26 alone.
    pseudo_weight : float, default 1.0
        Weight of that term (> 0).

    Returns
    -------
    model : nn.Module
        Adapted network on the CPU, eval mode.
    history : dict
        Per-epoch means of ``total, ce, mmd, coral, mom`` (and ``pseudo_ce`` with pseudo-labels),
        ``time_s`` and (if monitored) ``target_acc``; plus ``device``.
    """
    if not hasattr(source_model, "head") or not hasattr(source_model, "backbone"):
        raise TypeError("source_model must have .backbone and a ClassifierHead .head (a rail_detect degree model)")
    xs = _as_inputs(Xs, "Xs")
    xt = _as_inputs(Xt_unlabelled, "Xt_unlabelled")
    if xs.shape[1:] != xt.shape[1:]:
        raise ValueError(f"Xt_unlabelled must have per-sample shape {tuple(xs.shape[1:])}; got {tuple(xt.shape[1:])}")
    if xs.shape[0] < 2 or xt.shape[0] < 2:
        raise ValueError("Xs and Xt_unlabelled need at least 2 samples each")
    yst = _as_labels(ys, xs.shape[0], None, "ys")
    if epochs < 1 or batch_size < 2:
        raise ValueError("epochs must be >= 1 and batch_size >= 2")
    full = xs.shape[-1]
    crop = full if crop_length is None else int(crop_length)
    if not 1 <= crop <= full:
        raise ValueError(f"crop_length must be in 1..{full} (the input length); got {crop_length!r}")
    spare = full - crop
    pseudo = yt_pseudo is not None
    if pseudo:
        ytp = np.asarray(yt_pseudo)
        if ytp.shape != (xt.shape[0],) or not np.issubdtype(ytp.dtype, np.integer) or ytp.min(initial=0) < -1:
            raise ValueError(f"yt_pseudo must be integer class indices (-1: no label) of shape ({xt.shape[0]},); "
                             f"got dtype {ytp.dtype}, shape {ytp.shape}")
        if not pseudo_weight > 0:
            raise ValueError(f"pseudo_weight must be > 0; got {pseudo_weight!r}")
        ytp_t = torch.as_tensor(ytp, dtype=torch.long)
    monitor = Xt_monitor is not None
    if monitor:
        xm = _as_inputs(Xt_monitor, "Xt_monitor")
        ym = _as_labels(yt_monitor, xm.shape[0], None, "yt_monitor")
    dev = resolve_device(device)
    ckpt = Path(checkpoint_dir) if checkpoint_dir is not None else None
    if ckpt is not None:
        ckpt.mkdir(parents=True, exist_ok=True)

    with _threads(num_threads), torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        model = copy.deepcopy(source_model).to(dev)
        opt = torch.optim.AdamW(model.parameters(), lr=lr, weight_decay=weight_decay)
        rng = np.random.default_rng(seed + 1)
        keys = ("total", "ce", "mmd", "coral", "mom") + (("pseudo_ce",) if pseudo else ())
        hist: dict[str, list[float]] = {k: [] for k in ("epoch",) + keys + ("time_s",)}
        if monitor:
            hist["target_acc"] = []
        ns, nt = xs.shape[0], xt.shape[0]
        tperm = rng.permutation(nt)
        tpos = 0
        bar = _progress(range(1, epochs + 1), progress, "stage 3 MFMM")
        for epoch in bar:
            t0 = time.perf_counter()
            model.train()
            sums = dict.fromkeys(keys, 0.0)
            steps = 0
            sperm = rng.permutation(ns)
            for i in _progress(range(0, ns, batch_size), progress, f"epoch {epoch} batches", False):
                bi = sperm[i:i + batch_size]
                if len(bi) < 2:
                    continue
                if tpos + len(bi) > nt:
                    tperm, tpos = rng.permutation(nt), 0
                bt = tperm[tpos:tpos + min(len(bi), nt)]
                tpos += len(bt)
                xsb, xtb = xs[torch.as_tensor(bi)], xt[torch.as_tensor(bt)]
                if spare:
                    xsb = crop_inputs(xsb, rng.integers(0, spare + 1, len(bi)), crop, crop_rms_normalise)
                    xtb = crop_inputs(xtb, rng.integers(0, spare + 1, len(bt)), crop, crop_rms_normalise)
                xb = torch.cat([xsb, xtb]).to(dev)
                feats, logits = _features_and_logits(model, xb)
                loss, parts = mfmm_loss(logits[:len(bi)], yst[torch.as_tensor(bi)].to(dev),
                                        feats[:len(bi)], feats[len(bi):], k1, k2, k3,
                                        moment_order, bandwidth_multipliers)
                if pseudo:
                    yb = ytp_t[torch.as_tensor(bt)].to(dev)
                    has = yb >= 0
                    pce = (F.cross_entropy(logits[len(bi):][has], yb[has]) if bool(has.any())
                           else logits.new_zeros(()))
                    loss = loss + pseudo_weight * pce
                    parts = dict(parts, total=float(loss.detach()), pseudo_ce=float(pce.detach()))
                opt.zero_grad(set_to_none=True)
                loss.backward()
                opt.step()
                for k in keys:
                    sums[k] += parts[k]
                steps += 1
            hist["epoch"].append(epoch)
            for k in keys:
                hist[k].append(sums[k] / max(steps, 1))
            hist["time_s"].append(time.perf_counter() - t0)
            if monitor:
                hist["target_acc"].append(_evaluate(model, xm, ym, dev, 2 * batch_size)[1])
            if ckpt is not None:
                _save_checkpoint(ckpt / "last.pt", model, epoch, hist, opt)
            if hasattr(bar, "set_postfix"):
                bar.set_postfix(total=f"{hist['total'][-1]:.3f}", ce=f"{hist['ce'][-1]:.3f}")
    model = model.cpu().eval()
    if target_batchnorm:
        if spare:
            xt = crop_inputs(xt, np.random.default_rng(seed + 2).integers(0, spare + 1, nt), crop, crop_rms_normalise)
        model = adapt_batchnorm(model, xt, 2 * batch_size, dev)
    history: dict[str, Any] = dict(hist)
    history.update(device=str(dev), k1=k1, k2=k2, k3=k3, target_batchnorm=bool(target_batchnorm),
                   crop_length=crop)
    if pseudo:
        history.update(pseudo_weight=float(pseudo_weight), pseudo_labelled=int((ytp >= 0).sum()))
    return model, history


def plot_training_history(history: dict[str, Any], path: str | Path, title: str = "") -> Path:
    """PNG of a training history: losses (left) and accuracies (right) per epoch.

    Works for both :func:`fit_degree_model` (train/val loss and accuracy) and
    :func:`fit_transfer` (total, CE and the three moment terms; target accuracy when monitored),
    and for a seed ensemble's history (``{"members": [history, ...]}``: each member's curves,
    labelled ``m0``, ``m1``, ...).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    runs = [(f"m{i} ", h) for i, h in enumerate(history["members"])] if "members" in history else [("", history)]
    if not any(h.get("epoch") for _, h in runs):
        raise ValueError("history has no epochs to plot")
    fig, (ax_l, ax_a) = plt.subplots(1, 2, figsize=(10, 3.8))
    for tag, h in runs:
        ep = h.get("epoch", [])
        for key in ("train_loss", "val_loss", "total", "ce", "mmd", "coral", "mom"):
            vals = h.get(key)
            if vals and not all(v != v for v in vals):  # skip all-NaN series
                ax_l.plot(ep, vals, label=tag + key)
        for key in ("train_acc", "train_eval_acc", "val_acc", "target_acc"):
            vals = h.get(key)
            if vals and not all(v != v for v in vals):
                ax_a.plot(ep[:len(vals)], vals, label=tag + key)
        if h.get("best_epoch"):
            ax_l.axvline(h["best_epoch"], color="k", ls=":", lw=1)
    ax_l.set_xlabel("epoch")
    ax_l.set_ylabel("loss")
    ax_l.set_yscale("log")
    ax_l.legend(fontsize="small")
    ax_a.set_xlabel("epoch")
    ax_a.set_ylabel("accuracy")
    ax_a.set_ylim(0, 1.02)
    if ax_a.lines:
        ax_a.legend(fontsize="small")
    fig.suptitle(title)
    fig.tight_layout()
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out
