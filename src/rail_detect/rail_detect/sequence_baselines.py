"""Comparison models of seed 000 Table 13: CNN, plain ResNet, RNN and LSTM.

All take the same input as :class:`~rail_detect.resnet1d.MultiWheelsetResNet1d`,
``(N, n_wheelsets, 5, L)``, but without the wheelset-by-wheelset fusion: the wheelsets are
stacked as ``n_wheelsets * 5`` input channels from the first layer on. All end in the same
output structure (:class:`~rail_detect.resnet1d.ClassifierHead`: three FC layers, logits,
softmax in ``predict_proba``) and expose ``features(x)`` (the adaptation layer). The CNN and
the plain ResNet pool their last stage to ``head_positions`` positions as the proposed network
does; the recurrent models hand their last hidden state to the head.

Layer counts ("the number of network layers ... are the same", §5.2):

* ``PlainCNN1d`` and ``PlainResNet1d`` have exactly as many convolutions as the proposed
  network with the same ``layers``: stem, ``2 * layers[0]`` block convs, then per later stage one
  transition conv (+ max-pool 2, the analogue of a fusion block) and ``2 * layers[s]`` block
  convs; the CNN has no shortcuts, the ResNet has them. ``count_layers`` checks it.
* ``RecurrentBaseline`` (``cell="rnn"`` or ``"lstm"``) has one recurrent layer per stage
  (``len(layers)`` stacked layers). A stack of ~20 recurrent layers, one per convolution, does
  not train, so matching the stage count is the simplification taken. The sequence is cut into
  non-overlapping frames of ``frame`` samples (L=2048, frame=16 gives 128 steps), each frame's
  ``n_wheelsets * 5 * frame`` values being one step's input; the last hidden state feeds the head.
"""

from __future__ import annotations

from typing import Any, Literal, Sequence

import torch
from torch import Tensor, nn

from .degree_input import N_DEGREE_CHANNELS
from .resnet1d import BasicBlock1d, ClassifierHead, _check_input, _ScaledInput, conv1d_k

__all__ = ["PlainCNN1d", "PlainResNet1d", "RecurrentBaseline", "BASELINES", "make_baseline"]


class _ConvStackBaseline(_ScaledInput):
    residual: bool = False

    def __init__(
        self,
        num_classes: int,
        n_wheelsets: int = 4,
        in_channels: int = N_DEGREE_CHANNELS,
        width: int = 32,
        layers: Sequence[int] = (2, 2, 2, 2),
        kernel_size: int = 3,
        stem_kernel: int = 7,
        fc_dims: Sequence[int] = (128, 64),
        dropout: float = 0.2,
        feature_activation: str = "sigmoid",
        head_positions: int = 1,
    ) -> None:
        super().__init__()
        layers = tuple(int(b) for b in layers)
        if num_classes < 2 or len(layers) < 1 or n_wheelsets < 1 or int(head_positions) < 1:
            raise ValueError("num_classes must be >= 2, layers non-empty, n_wheelsets >= 1, head_positions >= 1")
        self.config = dict(num_classes=num_classes, n_wheelsets=n_wheelsets, in_channels=in_channels,
                           width=width, layers=list(layers), kernel_size=kernel_size,
                           stem_kernel=stem_kernel, fc_dims=list(fc_dims), dropout=dropout, feature_activation=feature_activation,
                           head_positions=int(head_positions))
        self.n_wheelsets = n_wheelsets
        self.in_channels = in_channels
        self._init_scale(in_channels)
        c_in = n_wheelsets * in_channels
        self.stem = nn.Sequential(
            nn.Conv1d(c_in, width, stem_kernel, stride=2, padding=stem_kernel // 2, bias=False),
            nn.BatchNorm1d(width), nn.ReLU(inplace=True), nn.MaxPool1d(3, stride=2, padding=1))
        stages: list[nn.Module] = [self._blocks(width, layers[0], kernel_size)]
        ch = width
        for s in range(1, len(layers)):
            out = width * 2 ** s
            stages.append(nn.Sequential(conv1d_k(ch, out, kernel_size), nn.BatchNorm1d(out),
                                        nn.ReLU(inplace=True), nn.MaxPool1d(2),
                                        self._blocks(out, layers[s], kernel_size)))
            ch = out
        self.stages = nn.Sequential(*stages)
        self.pool = nn.AdaptiveAvgPool1d(int(head_positions))
        self.head = ClassifierHead(ch * int(head_positions), num_classes, fc_dims, dropout, feature_activation)
        for m in self.modules():
            if isinstance(m, nn.Conv1d):
                nn.init.kaiming_normal_(m.weight, mode="fan_out", nonlinearity="relu")

    def _blocks(self, ch: int, n: int, k: int) -> nn.Sequential:
        if self.residual:
            return nn.Sequential(*(BasicBlock1d(ch, ch, 1, k) for _ in range(n)))
        mods: list[nn.Module] = []
        for _ in range(2 * n):
            mods += [conv1d_k(ch, ch, k), nn.BatchNorm1d(ch), nn.ReLU(inplace=True)]
        return nn.Sequential(*mods)

    def backbone(self, x: Tensor) -> Tensor:
        _check_input(x, self.n_wheelsets, self.in_channels)
        x = self._scaled(x).flatten(1, 2)
        return torch.flatten(self.pool(self.stages(self.stem(x))), 1)

    def features(self, x: Tensor) -> Tensor:
        return self.head.features(self.backbone(x))

    def forward(self, x: Tensor) -> Tensor:
        return self.head(self.backbone(x))


class PlainCNN1d(_ConvStackBaseline):
    """Table 13 'CNN': the proposed layer stack without shortcuts and without wheelset fusion."""

    residual = False


class PlainResNet1d(_ConvStackBaseline):
    """Table 13 'ResNet': residual blocks on all wheelsets stacked as channels (no fusion cascade)."""

    residual = True


class RecurrentBaseline(_ScaledInput):
    """Table 13 'RNN' / 'LSTM': stacked recurrent layers over frames, then the same FC head.

    Parameters
    ----------
    num_classes : int
    cell : {"rnn", "lstm"}
    n_wheelsets, in_channels : int
    hidden : int, default 128
        Recurrent state size.
    num_layers : int, default 4
        Stacked recurrent layers (one per stage of the proposed network).
    frame : int, default 16
        Samples per time step.
    fc_dims, dropout : as in MultiWheelsetResNet1d.
    """

    def __init__(
        self,
        num_classes: int,
        cell: Literal["rnn", "lstm"] = "lstm",
        n_wheelsets: int = 4,
        in_channels: int = N_DEGREE_CHANNELS,
        hidden: int = 128,
        num_layers: int = 4,
        frame: int = 16,
        fc_dims: Sequence[int] = (128, 64),
        dropout: float = 0.2,
        feature_activation: str = "sigmoid",
    ) -> None:
        super().__init__()
        if cell not in ("rnn", "lstm"):
            raise ValueError(f"cell must be 'rnn' or 'lstm'; got {cell!r}")
        if num_classes < 2 or num_layers < 1 or frame < 1 or hidden < 1:
            raise ValueError("num_classes >= 2, num_layers >= 1, frame >= 1 and hidden >= 1 required")
        self.config = dict(num_classes=num_classes, cell=cell, n_wheelsets=n_wheelsets,
                           in_channels=in_channels, hidden=hidden, num_layers=num_layers, frame=frame,
                           fc_dims=list(fc_dims), dropout=dropout, feature_activation=feature_activation)
        self.n_wheelsets = n_wheelsets
        self.in_channels = in_channels
        self.frame = frame
        self._init_scale(in_channels)
        step_in = n_wheelsets * in_channels * frame
        rnn_cls = nn.LSTM if cell == "lstm" else nn.RNN
        self.rnn = rnn_cls(step_in, hidden, num_layers=num_layers, batch_first=True)
        self.head = ClassifierHead(hidden, num_classes, fc_dims, dropout, feature_activation)

    def backbone(self, x: Tensor) -> Tensor:
        _check_input(x, self.n_wheelsets, self.in_channels)
        x = self._scaled(x).flatten(1, 2)  # (N, nw*C, L)
        n_steps = x.shape[-1] // self.frame
        if n_steps < 1:
            raise ValueError(f"L={x.shape[-1]} is shorter than one frame of {self.frame} samples")
        x = x[..., : n_steps * self.frame].reshape(x.shape[0], x.shape[1], n_steps, self.frame)
        x = x.permute(0, 2, 1, 3).flatten(2)  # (N, steps, nw*C*frame)
        out, _ = self.rnn(x)
        return out[:, -1]

    def features(self, x: Tensor) -> Tensor:
        return self.head.features(self.backbone(x))

    def forward(self, x: Tensor) -> Tensor:
        return self.head(self.backbone(x))


BASELINES: dict[str, Any] = {
    "cnn": PlainCNN1d,
    "resnet": PlainResNet1d,
    "rnn": lambda num_classes, **kw: RecurrentBaseline(num_classes, cell="rnn", **kw),
    "lstm": lambda num_classes, **kw: RecurrentBaseline(num_classes, cell="lstm", **kw),
}


def make_baseline(name: str, num_classes: int, **kwargs: Any) -> nn.Module:
    """Build a Table-13 baseline by name: 'cnn', 'resnet', 'rnn' or 'lstm'."""
    if name not in BASELINES:
        raise ValueError(f"name must be one of {sorted(BASELINES)}; got {name!r}")
    return BASELINES[name](num_classes, **kwargs)
