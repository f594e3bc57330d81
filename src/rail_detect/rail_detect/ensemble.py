"""Seed ensembles of degree networks: K copies of one architecture, trained with K seeds.

A stage-2 network trained for 300 epochs on a few hundred spans ends in one of many nearly
equally good minima; which one depends on the seed (initial weights, validation split, batch
order), and the held-out accuracy of one run moves by several points with it. Averaging the
class probabilities of networks trained with different seeds (Lakshminarayanan et al. 2017,
"Simple and scalable predictive uncertainty estimation using deep ensembles") removes much of
that variance, and the averaged probability is better calibrated than any one member's.

:class:`SeedEnsemble` is an ``nn.Module`` like its members: ``forward`` returns the logarithm
of the mean member probability, so ``softmax(forward(x))`` is the ensemble probability and
``argmax`` its vote, and it saves and loads through :mod:`rail_detect.model_store` like any
other architecture (its ``config`` names the member architecture and the member count).
"""

from __future__ import annotations

import math
from typing import Any, Sequence

import torch
from torch import Tensor, nn

__all__ = ["SeedEnsemble", "ensemble_members"]


def _member_class(name: str) -> Any:
    # model_store's allow-list (imported here: model_store imports this module lazily by name)
    from .model_store import ModelFileError, _architecture_class

    if name == "SeedEnsemble":
        raise ModelFileError("ensemble member architecture 'SeedEnsemble' is not one of the single networks")
    return _architecture_class(name)


class SeedEnsemble(nn.Module):
    """Mean class probability of ``n_members`` networks of one architecture.

    Parameters
    ----------
    member : dict
        ``{"name": architecture name, "kwargs": constructor arguments}`` of the members (the
        ``architecture`` entry a model file holds; the name is one of model_store's
        ``TORCH_ARCHITECTURES``).
    n_members : int
        Number of members (>= 1).

    Use :meth:`from_models` to combine trained networks.
    """

    def __init__(self, member: dict[str, Any], n_members: int) -> None:
        super().__init__()
        if not isinstance(member, dict) or "name" not in member:
            raise ValueError(f"member must be a dict with 'name' and 'kwargs'; got {member!r}")
        if int(n_members) < 1:
            raise ValueError(f"n_members must be >= 1; got {n_members}")
        cls = _member_class(str(member["name"]))
        kwargs = dict(member.get("kwargs", {}))
        self.members = nn.ModuleList(cls(**kwargs) for _ in range(int(n_members)))
        self.config: dict[str, Any] = {"member": {"name": str(member["name"]), "kwargs": kwargs},
                                       "n_members": int(n_members)}
        first = self.members[0]
        self.n_wheelsets = int(getattr(first, "n_wheelsets", 0)) or None
        self.in_channels = int(getattr(first, "in_channels", 0)) or None

    @classmethod
    def from_models(cls, models: Sequence[nn.Module]) -> "SeedEnsemble":
        """An ensemble holding copies of the weights of ``models`` (one architecture, same config)."""
        models = list(models)
        if not models:
            raise ValueError("models must hold at least one network")
        name = type(models[0]).__name__
        cfg = getattr(models[0], "config", None)
        if cfg is None:
            raise ValueError(f"{name} has no .config; it cannot be an ensemble member")
        for i, m in enumerate(models[1:], start=1):
            if type(m).__name__ != name or getattr(m, "config", None) != cfg:
                raise ValueError(f"models[{i}] is a {type(m).__name__} with config {getattr(m, 'config', None)}; "
                                 f"every member must be a {name} with config {cfg}")
        ens = cls({"name": name, "kwargs": dict(cfg)}, len(models))
        for dst, src in zip(ens.members, models):
            dst.load_state_dict(src.state_dict())
        return ens.train(models[0].training)

    def forward(self, x: Tensor) -> Tensor:
        """Log of the mean member probability, shape ``(N, num_classes)``."""
        logp = torch.stack([torch.log_softmax(m(x), dim=1) for m in self.members])
        return torch.logsumexp(logp, dim=0) - math.log(len(self.members))

    @torch.no_grad()
    def predict_proba(self, x: Tensor, batch_size: int = 256) -> Tensor:
        """Mean member probability in eval mode, shape ``(N, num_classes)``."""
        was = self.training
        self.eval()
        try:
            out = [torch.exp(self(x[i:i + batch_size])) for i in range(0, x.shape[0], batch_size)]
        finally:
            self.train(was)
        return torch.cat(out)

    def predict(self, x: Tensor, batch_size: int = 256) -> Tensor:
        """Ensemble vote (most probable label of the mean probability), shape ``(N,)``."""
        return self.predict_proba(x, batch_size).argmax(dim=1)


def ensemble_members(model: nn.Module) -> list[nn.Module]:
    """The member networks of a :class:`SeedEnsemble`, or ``[model]`` for a single network."""
    return list(model.members) if isinstance(model, SeedEnsemble) else [model]
