"""The P2 safety HAR 3D-CNN: input/output contract, the paper's layers, config checks."""

from __future__ import annotations

import pytest
import torch
from pydantic import ValidationError
from torch import nn

from edge.errors import NetError
from edge.nets import safety
from shared.vocab import SafetyState


@pytest.mark.parametrize("variant", sorted(safety.VARIANTS))
def test_every_variant_maps_a_clip_batch_to_probabilities_over_the_safety_states(variant):
    config = safety.VARIANTS[variant]
    model = safety.build(config)
    frames = safety.example_inputs(config, batch=2)["frames"]
    assert frames.shape == (2, 3, 3, 180, 320)
    with torch.inference_mode():
        probs = model(frames)
    assert probs.shape == (2, len(SafetyState))
    assert torch.all(probs >= 0)
    assert torch.allclose(probs.sum(dim=1), torch.ones(2), atol=1e-5)


def test_full_variant_has_the_layers_p2_lists():
    model = safety.build(safety.VARIANTS["full"])
    modules = list(model.modules())
    convs = [m for m in modules if isinstance(m, nn.Conv3d)]
    pools = [m for m in modules if isinstance(m, nn.MaxPool3d)]
    linears = [m for m in modules if isinstance(m, nn.Linear)]
    dropouts = [m for m in modules if isinstance(m, nn.Dropout)]
    assert len(convs) == 4 and len(pools) == 4 and len(dropouts) == 3
    assert convs[0].out_channels == 96 and convs[0].kernel_size == (7, 7, 7)
    assert convs[1].kernel_size == (5, 5, 5) and convs[2].kernel_size == (3, 3, 3)
    assert all(c.stride == (1, 1, 1) for c in convs[1:])
    assert pools[0].kernel_size == (3, 3, 3) and pools[0].stride == (3, 3, 3)
    assert all(p.kernel_size[1:] == (2, 2) and p.stride[1:] == (2, 2) for p in pools[1:])
    assert [m.out_features for m in linears] == [2048, 1024, 512, len(SafetyState)]
    assert sum(p.numel() for p in model.parameters()) > 10_000_000  # "over 10 million"


def test_built_network_is_in_eval_mode_so_dropout_does_not_change_repeated_outputs():
    config = safety.VARIANTS["tiny"]
    model = safety.build(config)
    frames = safety.example_inputs(config, batch=1)["frames"]
    with torch.inference_mode():
        assert torch.equal(model(frames), model(frames))


def test_probs_are_the_softmax_of_the_logits():
    config = safety.VARIANTS["tiny"]
    model = safety.build(config)
    frames = safety.example_inputs(config, batch=3)["frames"]
    with torch.inference_mode():
        assert torch.allclose(model(frames), torch.softmax(model.logits(frames), dim=1))


def test_config_that_pools_the_feature_map_away_is_refused_with_the_sizes():
    with pytest.raises(ValidationError, match="empty feature map"):
        safety.SafetyConfig(height=24, width=24)


def test_preprocessing_states_the_input_the_feeder_must_produce():
    pre = safety.preprocessing(safety.VARIANTS["full"])
    assert (pre["frames"], pre["height"], pre["width"]) == (3, 180, 320)
    assert pre["layout"] == "NCTHW" and pre["channel_order"] == "rgb"
    assert pre["skeleton_overlay"] is True
    assert pre["dtype"] == "uint8" and pre["normalisation"] == "in_graph"
    assert len(pre["mean"]) == 3 and len(pre["std"]) == 3


def test_float_frames_are_refused_the_graph_takes_uint8_pixels():
    model = safety.build(safety.VARIANTS["tiny"])
    frames = safety.example_inputs(safety.VARIANTS["tiny"])["frames"]
    assert frames.dtype == torch.uint8
    with pytest.raises(NetError, match="expected uint8"):
        model(frames.float())
