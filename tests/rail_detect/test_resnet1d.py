"""Fig. 13 network and Table 13 baselines: shapes, configurability, wheelset cascade, layer counts."""

import pytest
import torch

from rail_detect.resnet1d import MultiWheelsetResNet1d, count_layers, degree_resnet
from rail_detect.sequence_baselines import PlainCNN1d, PlainResNet1d, RecurrentBaseline, make_baseline


@pytest.mark.parametrize("nw", [4, 1])
def test_forward_gives_logits_and_adaptation_features(nw):
    torch.manual_seed(0)
    m = MultiWheelsetResNet1d(7, n_wheelsets=nw, width=8, layers=(1, 1, 1, 1), fc_dims=(32, 16)).eval()
    x = torch.randn(3, nw, 5, 512)
    assert m(x).shape == (3, 7)
    f = m.features(x)
    assert f.shape == (3, 16) and torch.all((f >= 0) & (f <= 1))  # sigmoid bottleneck
    p = m.predict_proba(x)
    torch.testing.assert_close(p.sum(1), torch.ones(3))
    torch.testing.assert_close(m.predict(x), m(x).argmax(1))


def test_odd_lengths_and_configurable_width_and_depth():
    small = MultiWheelsetResNet1d(15, width=8, layers=(1, 1, 1, 1))
    deep = MultiWheelsetResNet1d(15, width=8, layers=(2, 3, 2, 1))
    wide = MultiWheelsetResNet1d(15, width=16, layers=(1, 1, 1, 1))
    n = lambda m: sum(p.numel() for p in m.parameters())  # noqa: E731
    assert n(small) < n(deep) and n(small) < n(wide)
    # conv count: per wheelset stem + 2 per block of stage 0; per later stage 1 fusion + 2 per block
    assert count_layers(deep)["conv"] == 4 * (1 + 2 * 2) + (1 + 6) + (1 + 4) + (1 + 2)
    assert count_layers(deep)["fc"] == 3
    assert wide.extracts[-1][-1].conv2.out_channels == 16 * 8
    assert deep.eval()(torch.randn(2, 4, 5, 301)).shape == (2, 15)
    three_stage = MultiWheelsetResNet1d(3, n_wheelsets=3, width=4, layers=(1, 1, 1))
    assert three_stage.eval()(torch.randn(2, 3, 5, 128)).shape == (2, 3)
    with pytest.raises(ValueError, match="n_wheelsets must be in 1..len"):
        MultiWheelsetResNet1d(3, n_wheelsets=4, layers=(1, 1, 1))


def test_every_wheelset_reaches_the_output_through_the_cascade():
    torch.manual_seed(1)
    m = MultiWheelsetResNet1d(4, width=4, layers=(1, 1, 1, 1), dropout=0.0).eval()
    x = torch.randn(2, 4, 5, 256, requires_grad=True)
    m(x).sum().backward()
    per_wheelset = x.grad.abs().sum(dim=(0, 2, 3))
    assert torch.all(per_wheelset > 0), per_wheelset
    # passage order matters: swapping wheelsets 1 and 4 changes the output (not a symmetric pool)
    y = m(x.detach())
    y_swapped = m(x.detach()[:, [3, 1, 2, 0]])
    assert not torch.allclose(y, y_swapped)


def test_wrong_input_shape_is_refused_with_the_expected_shape():
    m = MultiWheelsetResNet1d(7, width=4, layers=(1, 1, 1, 1))
    with pytest.raises(ValueError, match=r"x must have shape \(N, n_wheelsets=4, channels=5, L\)"):
        m(torch.randn(2, 3, 5, 256))


def test_degree_models_are_sized_by_their_class_tables():
    assert degree_resnet("corrugation", width=4, layers=(1, 1, 1, 1)).head.fc3.out_features == 7
    assert degree_resnet("fastener_looseness", width=4, layers=(1, 1, 1, 1)).head.fc3.out_features == 15
    assert degree_resnet("ca_void", width=4, layers=(1, 1, 1, 1)).head.fc3.out_features == 20


def test_baselines_share_input_output_and_depth_with_the_proposed_network():
    layers = (2, 1, 1, 2)
    proposed_one = MultiWheelsetResNet1d(20, n_wheelsets=1, width=8, layers=layers)
    x = torch.randn(2, 4, 5, 512)
    for name in ("cnn", "resnet", "rnn", "lstm"):
        kw = dict(width=8, layers=layers) if name in ("cnn", "resnet") else dict(hidden=16, num_layers=len(layers))
        m = make_baseline(name, 20, **kw).eval()
        assert m(x).shape == (2, 20)
        assert m.features(x).shape == (2, 64)
        assert count_layers(m)["fc"] == 3
    # same number of convolutions along the path as the proposed network (one wheelset stream)
    assert count_layers(PlainCNN1d(20, width=8, layers=layers))["conv"] == count_layers(proposed_one)["conv"]
    assert count_layers(PlainResNet1d(20, width=8, layers=layers))["conv"] == count_layers(proposed_one)["conv"]
    assert count_layers(RecurrentBaseline(20, cell="rnn", num_layers=4))["recurrent"] == 4
    with pytest.raises(ValueError, match="name must be one of"):
        make_baseline("transformer", 3)


def test_head_positions_keep_where_along_the_span_the_features_lie():
    torch.manual_seed(2)
    m = MultiWheelsetResNet1d(15, width=4, layers=(1, 1, 1, 1), head_positions=2).eval()
    assert m.head.fc1.in_features == 2 * m.out_channels
    x = torch.zeros(1, 4, 5, 1024)
    early = x.clone()
    early[..., 10:20] = 1.0  # a pulse near the span start, far inside the first half
    f0, f1 = m.backbone(x).view(m.out_channels, 2), m.backbone(early).view(m.out_channels, 2)
    # the pulse moves the first half's features and leaves the second half's alone
    assert not torch.allclose(f0[:, 0], f1[:, 0])
    torch.testing.assert_close(f0[:, 1], f1[:, 1])
    with pytest.raises(ValueError, match="head_positions must be >= 1"):
        MultiWheelsetResNet1d(15, head_positions=0)


def test_settings_give_every_convolutional_network_the_same_positional_head():
    from rail_detect.degree_pipeline import DegreeTrainSettings, build_model

    st = DegreeTrainSettings(width=4, head_positions=8)
    for arch in ("proposed", "cnn", "resnet"):
        m = build_model(arch, "fastener_looseness", 4, st).eval()
        assert m.head.fc1.in_features == 8 * 4 * 2 ** 3, arch
        assert m.config["head_positions"] == 8
        assert m(torch.randn(2, 4, 5, 512)).shape == (2, 15)
