"""The P2 contact 1D-CNN: input/output contract, the eleven layers, the newest sample counts."""

from __future__ import annotations

import pytest
import torch
from pydantic import ValidationError
from torch import nn

from edge.nets import contact
from shared.vocab import ContactType


@pytest.mark.parametrize("variant", sorted(contact.VARIANTS))
def test_every_variant_maps_windows_to_probabilities_over_the_contact_types(variant):
    config = contact.VARIANTS[variant]
    window = contact.example_inputs(config, batch=3)["window"]
    assert window.shape == (3, config.window, 28)
    with torch.inference_mode():
        probs = contact.build(config)(window)
    assert probs.shape == (3, len(ContactType))
    assert torch.all(probs >= 0)
    assert torch.allclose(probs.sum(dim=1), torch.ones(3), atol=1e-5)


def test_variants_cover_the_three_window_sizes_of_p2_with_200_as_full():
    windows = {name: c.window for name, c in contact.VARIANTS.items()}
    assert windows["full"] == 200 and windows["w100"] == 100 and windows["w300"] == 300


def test_full_variant_has_eleven_layers_starting_with_160_filters_of_size_5_then_batch_norm():
    model = contact.build(contact.VARIANTS["full"])
    kinds = (nn.Conv1d, nn.BatchNorm1d, nn.MaxPool1d, nn.Linear)
    layers = [m for m in model.modules() if isinstance(m, kinds)]
    assert [type(m).__name__ for m in layers] == [
        "Conv1d",
        "BatchNorm1d",
        "MaxPool1d",
        "Conv1d",
        "MaxPool1d",
        "Conv1d",
        "MaxPool1d",
        "Conv1d",
        "MaxPool1d",
        "Linear",
        "Linear",
    ]
    first = layers[0]
    assert (first.in_channels, first.out_channels, first.kernel_size) == (28, 160, (5,))
    assert all(m.kernel_size == 2 for m in layers if isinstance(m, nn.MaxPool1d))
    assert layers[-1].out_features == len(ContactType)


def test_features_are_read_in_p2_order_tau_j_tau_ext_q_dq_for_joints_1_to_7():
    assert contact.FEATURES[:7] == tuple(f"tau_j{j}" for j in range(1, 8))
    assert contact.FEATURES[7:14] == tuple(f"tau_ext{j}" for j in range(1, 8))
    assert contact.FEATURES[14] == "q1" and contact.FEATURES[-1] == "dq7"
    assert contact.preprocessing(contact.VARIANTS["full"])["features"] == list(contact.FEATURES)


@pytest.mark.parametrize("variant", sorted(contact.VARIANTS))
@pytest.mark.parametrize("sample", [0, -1])
def test_the_oldest_and_the_newest_sample_both_change_the_output(variant, sample):
    config = contact.VARIANTS[variant]
    model = contact.build(config)
    torch.manual_seed(1)
    window = torch.randn(1, config.window, 28)
    bumped = window.clone()
    bumped[0, sample, :] += 50.0
    with torch.inference_mode():
        assert not torch.allclose(model.logits(window), model.logits(bumped))


def test_window_too_short_for_the_layers_is_refused_with_the_window_size():
    with pytest.raises(ValidationError, match="window 20 is too short"):
        contact.ContactConfig(window=20)


def test_standardisation_needs_one_positive_std_per_feature():
    with pytest.raises(ValidationError, match="28 values"):
        contact.ContactConfig(mean=(0.0,) * 27)
    with pytest.raises(ValidationError, match="positive"):
        contact.ContactConfig(std=(0.0,) * 28)
