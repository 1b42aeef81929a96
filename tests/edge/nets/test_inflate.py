"""Inflating 2D ResNet weights into the 3D visual stream (P1's repeat-and-divide rule)."""

from __future__ import annotations

import pytest
import torch
from torch import nn

from edge.errors import NetError
from edge.nets.fusion import VARIANTS, build
from edge.nets.inflate import inflate_state_dict, inflate_weight, load_inflated
from edge.nets.resnet3d import ResNet

# ResNet50's depths with small widths: 16 temporal 3x3x3 convs, cheap to run.
DEPTHS = (3, 4, 6, 3)
SIZES = dict(stem_width=8, depths=DEPTHS, widths=(16, 32, 64, 128), expansion=4)
TEMPORAL_CONVS = sum(DEPTHS)  # one kt = 3 conv per bottleneck, the rest is 1x1x1


def _net(ndim: int, num_classes: int = 5) -> ResNet:
    return ResNet(
        ndim=ndim, temporal_kernel=3, num_classes=num_classes, dropout=0.5, **SIZES
    ).eval()


def _randomised_2d() -> ResNet:
    """A 2D twin whose BN statistics and affine parameters are not the identity, so the test
    also sees that they are carried over."""
    torch.manual_seed(0)
    net = _net(2)
    with torch.no_grad():
        for m in net.modules():
            if isinstance(m, nn.BatchNorm2d):
                m.running_mean.uniform_(-0.2, 0.2)
                m.running_var.uniform_(0.5, 1.5)
                m.weight.uniform_(0.5, 1.5)
                m.bias.uniform_(-0.2, 0.2)
    return net


def test_inflated_weight_repeats_over_time_and_sums_back_to_the_2d_filter():
    w2 = torch.randn(4, 3, 3, 3)
    w3 = inflate_weight(w2, 3)
    assert w3.shape == (4, 3, 3, 3, 3)
    for t in range(3):
        assert torch.allclose(w3[:, :, t], w2 / 3)
    assert torch.allclose(w3.sum(dim=2), w2)


def test_identical_frames_give_the_2d_features_on_interior_frames():
    # With zero temporal padding a 3x3x3 conv sees only 2 of its 3 taps at a clip's first
    # and last frame, so those frames drift from the 2D result and every further temporal
    # conv spreads the drift one frame inwards. After the 16 temporal convs of ResNet50's
    # depths, frame t matches the 2D network exactly when 16 <= t <= T - 17: with T = 33
    # that is the centre frame only. The test checks it there, and that frame 0 does drift
    # (so the padding explanation, not luck, is why only the interior is compared).
    net2 = _randomised_2d()
    net3 = _net(3)
    load_inflated(net3, net2.state_dict())
    frames = 2 * TEMPORAL_CONVS + 1
    image = torch.rand(1, 3, 64, 32)
    clip = image.unsqueeze(2).expand(-1, -1, frames, -1, -1).contiguous()
    with torch.no_grad():
        f2 = net2.features(image)
        f3 = net3.features(clip)
    assert f3.shape == (1, 128, frames, *f2.shape[2:])
    centre = f3[:, :, TEMPORAL_CONVS]
    assert torch.allclose(centre, f2, rtol=1e-4, atol=1e-5 * f2.abs().max().item())
    assert not torch.allclose(f3[:, :, 0], f2, rtol=1e-3, atol=1e-3)


def test_a_state_dict_with_a_missing_key_is_refused_by_name():
    state = _net(2).state_dict()
    del state["res3.0.conv2.weight"]
    with pytest.raises(NetError, match=r"missing \['res3\.0\.conv2\.weight'\]"):
        inflate_state_dict(state, _net(3))


def test_a_state_dict_of_other_widths_is_refused_with_both_shapes():
    other = ResNet(
        ndim=2,
        stem_width=8,
        depths=DEPTHS,
        widths=(16, 32, 64, 256),
        expansion=4,
        temporal_kernel=3,
        num_classes=5,
        dropout=0.5,
    )
    with pytest.raises(
        NetError,
        match=r"res5\.0\.conv1\.weight: got \[64, 64, 1, 1\], expected \[32, 64, 1, 1, 1\].*more",
    ):
        inflate_state_dict(other.state_dict(), _net(3))


def test_a_head_of_another_class_count_can_be_kept_from_the_target():
    net2 = _net(2, num_classes=1000)  # e.g. ImageNet weights
    net3 = _net(3)
    fc_before = net3.fc.weight.clone()
    with pytest.raises(NetError, match=r"fc\.weight"):
        inflate_state_dict(net2.state_dict(), net3)
    load_inflated(net3, net2.state_dict(), keep_target=("fc.",))
    assert torch.equal(net3.fc.weight, fc_before)
    assert torch.allclose(net3.stem.conv.weight, net2.stem.conv.weight)


def test_2d_weights_of_the_fusion_visual_streams_sizes_load_into_it():
    config = VARIANTS["tiny"]
    model = build(config)
    twin = ResNet(
        ndim=2,
        stem_width=config.stem_width,
        depths=config.stage_depths,
        widths=config.stage_widths,
        expansion=config.bottleneck_expansion,
        temporal_kernel=config.visual_temporal_kernel,
        num_classes=1000,
        dropout=0.5,
    )
    load_inflated(model.visual, twin.state_dict(), keep_target=("fc.",))
    w2 = twin.res4[0].conv2.weight
    assert torch.allclose(model.visual.res4[0].conv2.weight, inflate_weight(w2, 3))
