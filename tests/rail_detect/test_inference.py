"""The node's inference copy of a degree network gives the network's outputs."""
from __future__ import annotations

import numpy as np
import torch
from torch import nn

from rail_detect.ensemble import SeedEnsemble
from rail_detect.inference import InferenceModel, fold_batchnorm
from rail_detect.resnet1d import MultiWheelsetResNet1d


def _trained_like(seed: int) -> MultiWheelsetResNet1d:
    """A network whose BatchNorms hold non-trivial statistics and affine parameters (as after training)."""
    torch.manual_seed(seed)
    net = MultiWheelsetResNet1d(num_classes=15, width=8, layers=(1, 1, 1, 1), fc_dims=(32, 16), head_positions=16)
    g = torch.Generator().manual_seed(seed)
    for m in net.modules():
        if isinstance(m, nn.BatchNorm1d):
            n = m.num_features
            m.running_mean.copy_(torch.randn(n, generator=g))
            m.running_var.copy_(torch.rand(n, generator=g) * 3 + 0.1)
            m.weight.data.copy_(torch.randn(n, generator=g))
            m.bias.data.copy_(torch.randn(n, generator=g))
    return net.eval()


def test_batchnorm_is_folded_into_the_convolutions_and_the_outputs_stay_the_same():
    net = _trained_like(0)
    x = torch.randn(5, 4, 5, 300, generator=torch.Generator().manual_seed(1))
    with torch.no_grad():
        ref = net(x)
    folded = fold_batchnorm(net)
    assert not any(isinstance(m, nn.BatchNorm1d) for m in folded.modules())
    assert sum(isinstance(m, nn.BatchNorm1d) for m in net.modules()) > 10  # the original is untouched
    with torch.no_grad():
        out = folded(x)
    np.testing.assert_allclose(out.numpy(), ref.numpy(), rtol=0, atol=1e-4 * float(ref.abs().max()))
    # the folded convolutions carry the statistics: resetting the original's changes its output, not the copy's
    for m in net.modules():
        if isinstance(m, nn.BatchNorm1d):
            m.reset_running_stats()
    with torch.no_grad():
        assert float((net(x) - ref).abs().max()) > 1e-2 and torch.equal(folded(x), out)


def test_the_inference_model_of_a_seed_ensemble_gives_its_mean_probability():
    ens = SeedEnsemble.from_models([_trained_like(s) for s in (0, 1, 2)]).eval()
    x = torch.randn(3, 4, 5, 300, generator=torch.Generator().manual_seed(2))
    with torch.no_grad():
        ref = torch.softmax(ens(x), 1)
    fast = InferenceModel(ens)
    prob = torch.softmax(fast(x), 1)
    np.testing.assert_allclose(prob.numpy(), ref.numpy(), rtol=0, atol=1e-5)
    assert torch.backends.mkldnn.enabled  # the process-wide switch is restored
    assert not prob.requires_grad
