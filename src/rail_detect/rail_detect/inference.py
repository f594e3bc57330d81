"""Fast CPU inference copies of the degree networks (the detector node's per-span forward pass).

A degree span is a batch of one to a few inputs through a small network (width 8, about twenty
1-D convolutions per member, four or five members): the time goes into per-operator overhead,
not arithmetic. Two changes, each measured on the shipped fastener ensemble (4 members, input
``(5, 4, 5, 725)``, one core of the 2-core AMD EPYC; ``benchmarks/detect_stage2_latency.py``):

* every BatchNorm that follows a convolution is folded into it (eval-mode arithmetic:
  ``w' = w * gamma / sqrt(var + eps)``, ``b' = beta - mean * gamma / sqrt(var + eps)``), which
  removes a third of the operators: 20.7 -> 17.6 ms;
* the convolutions run on PyTorch's own kernels instead of oneDNN's, whose per-call set-up
  dominates at these channel counts: 17.6 -> 12.8 ms (batch 1: 9.2 -> 7.1 ms).

The outputs equal the original network's to float32 rounding (1e-5 of the log-probabilities).
:class:`InferenceModel` is what :class:`~rail_detect.degree_estimator.DegreeEstimator` runs.
"""

from __future__ import annotations

import copy
from contextlib import contextmanager
from typing import Iterator

import torch
from torch import Tensor, nn
from torch.nn.utils.fusion import fuse_conv_bn_eval

from .resnet1d import BasicBlock1d, FusionBlock1d

__all__ = ["InferenceModel", "fold_batchnorm"]


def _fold_sequential(seq: nn.Sequential) -> None:
    mods = list(seq)
    for i in range(len(mods) - 1):
        if isinstance(mods[i], nn.Conv1d) and isinstance(mods[i + 1], nn.BatchNorm1d):
            seq[i] = fuse_conv_bn_eval(mods[i], mods[i + 1])
            seq[i + 1] = nn.Identity()


def _fold(module: nn.Module) -> None:
    for child in module.children():
        if isinstance(child, BasicBlock1d):
            if isinstance(child.bn1, nn.BatchNorm1d):
                child.conv1, child.bn1 = fuse_conv_bn_eval(child.conv1, child.bn1), nn.Identity()
            if isinstance(child.bn2, nn.BatchNorm1d):
                child.conv2, child.bn2 = fuse_conv_bn_eval(child.conv2, child.bn2), nn.Identity()
        elif isinstance(child, FusionBlock1d) and isinstance(child.bn, nn.BatchNorm1d):
            child.conv, child.bn = fuse_conv_bn_eval(child.conv, child.bn), nn.Identity()
        elif isinstance(child, nn.Sequential):
            _fold_sequential(child)
        _fold(child)


def fold_batchnorm(model: nn.Module) -> nn.Module:
    """Eval-mode copy of ``model`` with each BatchNorm1d folded into the Conv1d before it.

    Covers the convolution-BatchNorm pairs of :mod:`rail_detect.resnet1d` (residual and fusion
    blocks, stems and shortcut projections, also inside a seed ensemble); any other
    normalisation stays as it is. ``model`` itself is not modified. The copy is for inference
    only (its BatchNorm statistics are baked into the weights).
    """
    folded = copy.deepcopy(model).eval()
    _fold(folded)
    return folded


@contextmanager
def _native_convolutions() -> Iterator[None]:
    # a process-wide switch: set only for the duration of one forward pass
    previous = torch.backends.mkldnn.enabled
    torch.backends.mkldnn.enabled = False
    try:
        yield
    finally:
        torch.backends.mkldnn.enabled = previous


class InferenceModel:
    """Callable ``x -> model(x)`` for inference: BatchNorm folded (:func:`fold_batchnorm`), no
    gradient, PyTorch's native convolution kernels.

    Parameters
    ----------
    model : nn.Module
        A trained network (or seed ensemble); it is copied, not modified.
    """

    def __init__(self, model: nn.Module) -> None:
        self.model = fold_batchnorm(model)

    def __call__(self, x: Tensor) -> Tensor:
        """The model's output for inputs ``x`` (what ``model(x)`` gives in eval mode)."""
        with torch.inference_mode(), _native_convolutions():
            return self.model(x)
