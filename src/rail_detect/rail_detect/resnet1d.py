"""Multi-wheelset 1-D deep residual network for the defect degree (seed 000 §5.2, Fig. 13).

Architecture (read top to bottom, as in ``forward``)::

    x: (N, n_wheelsets, 5, L), wheelsets in passage order, channels as degree_input.DEGREE_CHANNELS
      | divide by the per-channel input scale (a buffer set from the training data)
      |
      |  data fusion per wheelset (stem: Conv1d(5->w, k7, s2) + BN + ReLU + MaxPool(3, s2))
      |  feature extraction per wheelset (layers[0] BasicBlock1d at width w)
      v
    h_1, h_2, ..., h_nw                       (N, w, L/4) each
    f = h_1
    for stage s = 1 .. n_stages-1:            feature fusion, then feature extraction
        f = FusionBlock1d(f, h_{s+1})         concat(f, pooled h_{s+1}) -> Conv1d(k3)+BN+ReLU -> MaxPool(2)
        f = layers[s] x BasicBlock1d          width w * 2**s
    head: adaptive average pool to head_positions (default 1: global) -> flatten
          -> FC -> ReLU -> FC (adaptation / bottleneck layer) -> sigmoid -> FC
    logits (N, num_classes); predict_proba applies the softmax

So the wheelsets are merged in passage order, one per stage: the first fusion merges wheelset 1
and 2, the second adds wheelset 3 to that, the third adds wheelset 4 ("the four wheelsets passing
the defect in sequence ... integrate gradually"). Wheelset ``s+1`` joins after the fused stream has
been pooled ``s-1`` times; its features are max-pooled by the same total factor before the
concatenation, so both have the same length. When ``n_wheelsets < n_stages`` (e.g. the
one-wheelset ablation of Table 11) the remaining fusion blocks have no new wheelset and fuse the
stream alone, so the depth and the head are the same for any ``n_wheelsets``.

The modules follow torchvision's ResNet: ``conv1d_k`` helper, ``BasicBlock1d`` with
``expansion``, ``_make_layer`` with a 1x1-conv + BN ``downsample`` when the width changes,
one Kaiming-init loop and optional ``zero_init_residual``.
"""

from __future__ import annotations

from typing import Any, Callable, Sequence

import torch
from torch import Tensor, nn

from .degree_classes import degree_classes
from .degree_input import N_DEGREE_CHANNELS

__all__ = [
    "conv1d_k",
    "BasicBlock1d",
    "FusionBlock1d",
    "ClassifierHead",
    "MultiWheelsetResNet1d",
    "degree_resnet",
    "count_layers",
]

NormLayer = Callable[[int], nn.Module]


def conv1d_k(in_channels: int, out_channels: int, kernel_size: int = 3, stride: int = 1) -> nn.Conv1d:
    """1-D convolution with 'same' padding (for odd ``kernel_size``) and no bias (a norm follows)."""
    return nn.Conv1d(in_channels, out_channels, kernel_size, stride=stride, padding=kernel_size // 2, bias=False)


class BasicBlock1d(nn.Module):
    """Residual block: conv-BN-ReLU-conv-BN plus the (optionally projected) input, then ReLU."""

    expansion = 1

    def __init__(
        self,
        in_channels: int,
        out_channels: int,
        stride: int = 1,
        kernel_size: int = 3,
        downsample: nn.Module | None = None,
        norm_layer: NormLayer | None = None,
    ) -> None:
        super().__init__()
        norm_layer = norm_layer or nn.BatchNorm1d
        self.conv1 = conv1d_k(in_channels, out_channels, kernel_size, stride)
        self.bn1 = norm_layer(out_channels)
        self.relu = nn.ReLU(inplace=True)
        self.conv2 = conv1d_k(out_channels, out_channels, kernel_size)
        self.bn2 = norm_layer(out_channels)
        self.downsample = downsample

    def forward(self, x: Tensor) -> Tensor:
        identity = x if self.downsample is None else self.downsample(x)
        out = self.relu(self.bn1(self.conv1(x)))
        out = self.bn2(self.conv2(out))
        return self.relu(out + identity)


class FusionBlock1d(nn.Module):
    """Feature fusion: concatenate the fused stream with a new wheelset, convolve, pool.

    Parameters
    ----------
    in_channels : int
        Channels of the fused stream.
    new_channels : int
        Channels of the joining wheelset's features (0: no wheelset joins; fuse the stream alone).
    out_channels : int
        Output channels.
    new_pool : int
        Max-pool factor applied to the new wheelset's features so they match the stream's length.
    kernel_size, pool_size : int
        Fusion convolution kernel and the pooling factor after it.
    """

    def __init__(
        self,
        in_channels: int,
        new_channels: int,
        out_channels: int,
        new_pool: int = 1,
        kernel_size: int = 3,
        pool_size: int = 2,
        norm_layer: NormLayer | None = None,
    ) -> None:
        super().__init__()
        norm_layer = norm_layer or nn.BatchNorm1d
        self.new_channels = new_channels
        self.align = nn.MaxPool1d(new_pool) if (new_channels and new_pool > 1) else nn.Identity()
        self.conv = conv1d_k(in_channels + new_channels, out_channels, kernel_size)
        self.bn = norm_layer(out_channels)
        self.relu = nn.ReLU(inplace=True)
        self.pool = nn.MaxPool1d(pool_size)

    def forward(self, stream: Tensor, new: Tensor | None = None) -> Tensor:
        if self.new_channels:
            if new is None:
                raise ValueError("this fusion block expects a joining wheelset's features")
            new = self.align(new)
            n = min(stream.shape[-1], new.shape[-1])
            stream = torch.cat([stream[..., :n], new[..., :n]], dim=1)
        return self.pool(self.relu(self.bn(self.conv(stream))))


_FEATURE_ACTIVATIONS: dict[str, Callable[[], nn.Module]] = {
    "sigmoid": nn.Sigmoid, "relu": nn.ReLU, "tanh": nn.Tanh}


class ClassifierHead(nn.Module):
    """Three fully connected layers; the second is the bottleneck (domain adaptation) layer.

    ``features(z)`` returns the activated output of the second layer, shape ``(N, hidden[1])``;
    ``forward(z)`` returns logits ``(N, num_classes)``. The bottleneck activation defaults to
    the sigmoid, so the adaptation features lie in [0, 1]: the multi-order moment loss (central
    moments up to order 5, Eq. 25) then stays O(1), as CMD assumes (features in [a, b] = [0, 1]);
    with unbounded ReLU features the 5th moments reach ~1e2-1e5 and swamp the other terms.
    """

    def __init__(self, in_features: int, num_classes: int, hidden: Sequence[int] = (128, 64),
                 dropout: float = 0.2, feature_activation: str = "sigmoid") -> None:
        super().__init__()
        if len(hidden) != 2:
            raise ValueError(f"fc_dims must have 2 entries (three FC layers); got {tuple(hidden)}")
        if feature_activation not in _FEATURE_ACTIVATIONS:
            raise ValueError(f"feature_activation must be one of {sorted(_FEATURE_ACTIVATIONS)}; "
                             f"got {feature_activation!r}")
        self.fc1 = nn.Linear(in_features, hidden[0])
        self.fc2 = nn.Linear(hidden[0], hidden[1])
        self.fc3 = nn.Linear(hidden[1], num_classes)
        self.relu = nn.ReLU(inplace=True)
        self.feature_act = _FEATURE_ACTIVATIONS[feature_activation]()
        self.drop = nn.Dropout(dropout)

    def features(self, z: Tensor) -> Tensor:
        z = self.drop(self.relu(self.fc1(z)))
        return self.feature_act(self.fc2(z))

    def forward(self, z: Tensor) -> Tensor:
        return self.fc3(self.drop(self.features(z)))


def _check_input(x: Tensor, n_wheelsets: int, in_channels: int) -> None:
    if x.ndim != 4 or x.shape[1] != n_wheelsets or x.shape[2] != in_channels:
        raise ValueError(
            f"x must have shape (N, n_wheelsets={n_wheelsets}, channels={in_channels}, L); got {tuple(x.shape)}"
        )


class _ScaledInput(nn.Module):
    """Base with the per-channel input scale buffer and the predict helpers."""

    in_channels: int
    n_wheelsets: int
    config: dict[str, Any]

    def _init_scale(self, in_channels: int) -> None:
        self.register_buffer("input_scale", torch.ones(in_channels))

    def set_input_scale(self, scale: Tensor | Sequence[float]) -> None:
        """Set the per-channel divisor (e.g. RMS over the training set); zeros become 1."""
        s = torch.as_tensor(scale, dtype=self.input_scale.dtype).flatten()
        if s.numel() != self.input_scale.numel():
            raise ValueError(f"scale must have {self.input_scale.numel()} entries; got {s.numel()}")
        s = torch.where(s > 0, s, torch.ones_like(s))
        self.input_scale.copy_(s)

    def _scaled(self, x: Tensor) -> Tensor:
        return x / self.input_scale.view(1, 1, -1, 1)

    @torch.no_grad()
    def predict_proba(self, x: Tensor, batch_size: int = 256) -> Tensor:
        """Class probabilities (softmax of the logits) in eval mode, shape (N, num_classes)."""
        was = self.training
        self.eval()
        try:
            out = [torch.softmax(self(x[i:i + batch_size]), dim=1) for i in range(0, x.shape[0], batch_size)]
        finally:
            self.train(was)
        return torch.cat(out)

    def predict(self, x: Tensor, batch_size: int = 256) -> Tensor:
        """Most probable label per sample, shape (N,)."""
        return self.predict_proba(x, batch_size).argmax(dim=1)


class MultiWheelsetResNet1d(_ScaledInput):
    """Fig. 13 network: per-wheelset data fusion, alternating fusion/extraction, 3 FC layers.

    Parameters
    ----------
    num_classes : int
        Number of degree classes (7 corrugation depths, 15 fastener counts, 20 void lengths).
    n_wheelsets : int, default 4
        Wheelsets in the input (1..len(layers)); 1 gives the one-wheelset ablation.
    in_channels : int, default 5
        Channels per wheelset (degree_input.DEGREE_CHANNELS).
    width : int, default 32
        Channels of the stem and stage 0; stage ``s`` has ``width * 2**s``.
    layers : sequence of int, default (2, 2, 2, 2)
        Residual blocks per stage; ``len(layers)`` stages, i.e. ``len(layers) - 1`` fusions.
    kernel_size : int, default 3
        Kernel of the residual and fusion convolutions (the stem uses ``stem_kernel``).
    stem_kernel : int, default 7
    fc_dims : (int, int), default (128, 64)
        Widths of the first two FC layers; the second is the adaptation layer of ``features``.
    dropout : float, default 0.2
    feature_activation : {"sigmoid", "relu", "tanh"}, default "sigmoid"
        Activation of the adaptation layer (see ClassifierHead).
    zero_init_residual : bool, default False
        Zero the last BN of each residual block (torchvision option).
    norm_layer : callable, optional
        Normalisation module factory (default ``nn.BatchNorm1d``).
    head_positions : int, default 1
        Positions kept by the final adaptive average pool, flattened into the head. 1 is global
        average pooling (position-invariant features); more keeps where along the span the
        features lie, which a count or a length of a defect (loose fasteners, CA void) needs.
    """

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
        zero_init_residual: bool = False,
        norm_layer: NormLayer | None = None,
        head_positions: int = 1,
    ) -> None:
        super().__init__()
        layers = tuple(int(b) for b in layers)
        if int(head_positions) < 1:
            raise ValueError(f"head_positions must be >= 1; got {head_positions}")
        if num_classes < 2:
            raise ValueError(f"num_classes must be >= 2; got {num_classes}")
        if len(layers) < 1 or any(b < 0 for b in layers):
            raise ValueError(f"layers must be a non-empty sequence of block counts >= 0; got {layers}")
        if not 1 <= n_wheelsets <= len(layers):
            raise ValueError(f"n_wheelsets must be in 1..len(layers)={len(layers)}; got {n_wheelsets}")
        if width < 1 or kernel_size % 2 == 0 or stem_kernel % 2 == 0:
            raise ValueError("width must be >= 1 and kernel sizes odd")
        self.config = dict(num_classes=num_classes, n_wheelsets=n_wheelsets, in_channels=in_channels,
                           width=width, layers=list(layers), kernel_size=kernel_size,
                           stem_kernel=stem_kernel, fc_dims=list(fc_dims), dropout=dropout,
                           feature_activation=feature_activation, zero_init_residual=zero_init_residual,
                           head_positions=int(head_positions))
        self._norm_layer = norm_layer or nn.BatchNorm1d
        self.n_wheelsets = n_wheelsets
        self.in_channels = in_channels
        self.kernel_size = kernel_size
        self._init_scale(in_channels)

        self.stems = nn.ModuleList(self._make_stem(in_channels, width, stem_kernel) for _ in range(n_wheelsets))
        self.extract0 = nn.ModuleList(self._make_layer(width, width, layers[0]) for _ in range(n_wheelsets))
        self.fusions = nn.ModuleList()
        self.extracts = nn.ModuleList()
        ch = width
        for s in range(1, len(layers)):
            out = width * 2 ** s
            joins = s < n_wheelsets
            self.fusions.append(FusionBlock1d(ch, width if joins else 0, out, new_pool=2 ** (s - 1),
                                              kernel_size=kernel_size, norm_layer=self._norm_layer))
            self.extracts.append(self._make_layer(out, out, layers[s]))
            ch = out
        self.out_channels = ch
        self.pool = nn.AdaptiveAvgPool1d(int(head_positions))
        self.head = ClassifierHead(ch * int(head_positions), num_classes, fc_dims, dropout, feature_activation)

        for m in self.modules():
            if isinstance(m, nn.Conv1d):
                nn.init.kaiming_normal_(m.weight, mode="fan_out", nonlinearity="relu")
            elif isinstance(m, (nn.BatchNorm1d, nn.GroupNorm)):
                nn.init.constant_(m.weight, 1)
                nn.init.constant_(m.bias, 0)
        if zero_init_residual:
            for m in self.modules():
                if isinstance(m, BasicBlock1d) and m.bn2.weight is not None:
                    nn.init.constant_(m.bn2.weight, 0)

    def _make_stem(self, in_channels: int, width: int, kernel: int) -> nn.Sequential:
        return nn.Sequential(nn.Conv1d(in_channels, width, kernel, stride=2, padding=kernel // 2, bias=False),
                             self._norm_layer(width), nn.ReLU(inplace=True),
                             nn.MaxPool1d(kernel_size=3, stride=2, padding=1))

    def _make_layer(self, in_channels: int, out_channels: int, blocks: int) -> nn.Sequential:
        mods: list[nn.Module] = []
        for i in range(blocks):
            cin = in_channels if i == 0 else out_channels
            down = None
            if cin != out_channels:
                down = nn.Sequential(nn.Conv1d(cin, out_channels, 1, bias=False), self._norm_layer(out_channels))
            mods.append(BasicBlock1d(cin, out_channels, 1, self.kernel_size, down, self._norm_layer))
        return nn.Sequential(*mods)

    def backbone(self, x: Tensor) -> Tensor:
        """Convolutional part: (N, nw, C, L) -> pooled features (N, out_channels * head_positions)."""
        _check_input(x, self.n_wheelsets, self.in_channels)
        x = self._scaled(x)
        branches = [ext(stem(x[:, i])) for i, (stem, ext) in enumerate(zip(self.stems, self.extract0))]
        f = branches[0]
        for s, (fuse, extract) in enumerate(zip(self.fusions, self.extracts), start=1):
            f = extract(fuse(f, branches[s] if s < self.n_wheelsets else None))
        return torch.flatten(self.pool(f), 1)

    def features(self, x: Tensor) -> Tensor:
        """Adaptation-layer (penultimate) features, shape (N, fc_dims[1])."""
        return self.head.features(self.backbone(x))

    def forward(self, x: Tensor) -> Tensor:
        """Logits, shape (N, num_classes)."""
        return self.head(self.backbone(x))


def degree_resnet(defect: str, **kwargs: Any) -> MultiWheelsetResNet1d:
    """The Fig. 13 network sized for one defect type's classes (see degree_classes)."""
    return MultiWheelsetResNet1d(num_classes=degree_classes(defect).num_classes, **kwargs)


def count_layers(model: nn.Module) -> dict[str, int]:
    """Weighted layers of a model: convolutions (without 1x1 shortcut projections), FC, recurrent."""
    conv = sum(1 for m in model.modules() if isinstance(m, nn.Conv1d) and m.kernel_size != (1,))
    fc = sum(1 for m in model.modules() if isinstance(m, nn.Linear))
    rec = sum(m.num_layers for m in model.modules() if isinstance(m, (nn.RNN, nn.LSTM, nn.GRU)))
    return {"conv": conv, "fc": fc, "recurrent": rec, "total": conv + fc + rec}
