"""The torch side of the model benchmarks: FLOPs counted, inputs shaped as the networks'."""

from __future__ import annotations

import torch
from torch import nn

from edge.nets.registry import net_spec
from edge.train.runners import count_flops
from edge.train.timing import example_inputs, has_variant


def test_flop_counter_counts_two_flops_per_multiply_add_of_linear_and_conv():
    linear = nn.Linear(10, 20)
    assert count_flops(linear, {"x": torch.zeros(1, 10)}) == 2 * 10 * 20
    conv = nn.Conv1d(4, 8, 3)
    assert count_flops(conv, {"x": torch.zeros(1, 4, 12)}) == 2 * 4 * 8 * 3 * 10


def test_example_inputs_have_the_networks_shapes_and_dtypes_at_the_batch_asked() -> None:
    example = net_spec("contact", "tiny").example_inputs(batch=1)
    inputs = example_inputs("contact", "tiny", 3)
    assert set(inputs) == set(example)
    for name, array in inputs.items():
        assert array.shape == (3, *example[name].shape[1:])
        assert str(array.dtype) == str(example[name].numpy().dtype)


def test_has_variant_knows_each_networks_variants() -> None:
    assert has_variant("contact", "tiny") and not has_variant("contact", "enormous")
