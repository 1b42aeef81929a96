"""P1's intermediate attention, eq. (5)-(7)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from edge.errors import NetError
from edge.nets.attention import IntermediateAttention


def _attention(channels, lam=0.5, seed=0) -> IntermediateAttention:
    torch.manual_seed(seed)
    att = IntermediateAttention(channels, lam).eval()
    with torch.no_grad():  # larger weights than the default init: softmax far from uniform
        for p in att.parameters():
            p.uniform_(-1.0, 1.0)
    return att


def _maps(batch=2, seed=1):
    g = torch.Generator().manual_seed(seed)
    visual = torch.rand(batch, 64, 3, 4, 2, generator=g)  # [B, C, T, H, W]
    skeleton = torch.rand(batch, 16, 5, 25, generator=g)  # [B, C, T, V]
    return visual, skeleton


def test_block_size_is_half_the_smallest_channel_count():
    att = _attention((64, 16))
    assert att.block_channels == 8
    assert att.blocks == (8, 2)


def test_weights_sum_to_one_over_all_blocks_of_all_modalities():
    att = _attention((64, 16))
    w = att.weights(*_maps(batch=3))
    assert w.shape == (3, 8 + 2)
    assert (w > 0).all()
    assert torch.allclose(w.sum(dim=1), torch.ones(3))


def test_output_lies_between_lambda_times_input_and_input():
    for lam in (0.0, 0.5, 0.9):
        att = _attention((64, 16), lam)
        maps = _maps()
        with torch.no_grad():
            out = att(*maps)
        for s, s_hat in zip(maps, out, strict=True):
            assert s_hat.shape == s.shape
            assert (s_hat >= lam * s - 1e-7).all()
            assert (s_hat <= s + 1e-7).all()


def test_lambda_one_is_the_identity():
    att = _attention((64, 16), lam=1.0)
    maps = _maps()
    with torch.no_grad():
        for s, s_hat in zip(maps, att(*maps), strict=True):
            assert torch.equal(s, s_hat)


def test_each_block_is_scaled_by_lambda_plus_its_share_of_the_rest():
    att = _attention((64, 16), lam=0.5)
    visual, skeleton = _maps(batch=1)
    with torch.no_grad():
        w = att.weights(visual, skeleton)[0]
        v_hat, s_hat = att(visual, skeleton)
    v_ratio = (v_hat / visual).flatten(2)[0]  # [C, positions]
    for j in range(8):
        assert torch.allclose(v_ratio[8 * j : 8 * j + 8], 0.5 + 0.5 * w[j], atol=1e-6)
    s_ratio = (s_hat / skeleton).flatten(2)[0]
    for j in range(2):
        assert torch.allclose(s_ratio[8 * j : 8 * j + 8], 0.5 + 0.5 * w[8 + j], atol=1e-6)


def _reference_weights(att: IntermediateAttention, maps) -> np.ndarray:
    """Eq. (5)-(6) written out: pad, sum blocks element-wise into D_i, pool D_i, sum over
    modalities, 1x1 conv + ReLU, linear, softmax over all blocks."""
    cs = att.block_channels
    conv_w = att.conv.weight.detach().numpy()[:, :, 0]
    conv_b = att.conv.bias.detach().numpy()
    lin_w = att.linear.weight.detach().numpy()
    lin_b = att.linear.bias.detach().numpy()
    out = []
    for b in range(maps[0].shape[0]):
        shared = np.zeros(cs)
        for m in maps:
            x = m[b].numpy()
            c = x.shape[0]
            n = -(-c // cs)
            padded = np.concatenate([x, np.zeros((n * cs - c, *x.shape[1:]))])
            d = sum(padded[j * cs : (j + 1) * cs] for j in range(n))  # [C_s, ...]
            shared += d.reshape(cs, -1).mean(axis=1)
        g = np.maximum(conv_w @ shared + conv_b, 0.0)
        z = lin_w @ g + lin_b
        out.append(np.exp(z) / np.exp(z).sum())
    return np.stack(out)


def test_weights_match_equations_five_and_six_written_out_with_a_partial_block():
    # C = (10, 6): C_s = 3, |S_1| = 4 with a last block of one channel and two zeros.
    att = _attention((10, 6))
    assert att.blocks == (4, 2)
    g = torch.Generator().manual_seed(3)
    maps = (torch.randn(2, 10, 4, 5, generator=g), torch.randn(2, 6, 7, generator=g))
    with torch.no_grad():
        got = att.weights(*maps).numpy()
    assert np.allclose(got, _reference_weights(att, maps), atol=1e-6)


def test_a_partial_block_acts_as_if_zero_padded():
    att10 = _attention((10, 6))
    att12 = IntermediateAttention((12, 6)).eval()  # same C_s and block counts: same params
    att12.load_state_dict(att10.state_dict())
    g = torch.Generator().manual_seed(4)
    x10, y = torch.rand(2, 10, 4, 4, generator=g), torch.rand(2, 6, 9, generator=g)
    x12 = torch.cat([x10, torch.zeros(2, 2, 4, 4)], dim=1)
    with torch.no_grad():
        assert torch.allclose(att10.weights(x10, y), att12.weights(x12, y), atol=1e-7)
        out10, _ = att10(x10, y)
        out12, _ = att12(x12, y)
    assert out10.shape == x10.shape  # the padding never leaves the module
    assert torch.allclose(out10, out12[:, :10])


def test_blocks_of_one_modality_are_related_by_summing():
    # Permuting whole blocks inside a modality leaves the block sum, hence W, unchanged.
    att = _attention((64, 16))
    visual, skeleton = _maps()
    order = torch.tensor([3, 0, 7, 1, 6, 2, 5, 4])
    permuted = visual.reshape(2, 8, 8, 3, 4, 2)[:, order].reshape(2, 64, 3, 4, 2)
    with torch.no_grad():
        assert torch.allclose(att.weights(visual, skeleton), att.weights(permuted, skeleton))
        # ...but channels within a block are not interchangeable with other positions.
        swapped = visual.clone()
        swapped[:, [0, 1]] = visual[:, [1, 0]]
        assert not torch.allclose(att.weights(visual, skeleton), att.weights(swapped, skeleton))


def test_weights_see_both_modalities():
    att = _attention((64, 16))
    visual, skeleton = _maps()
    with torch.no_grad():
        base = att.weights(visual, skeleton)
        assert not torch.allclose(base, att.weights(visual, skeleton * 2.0))
        assert not torch.allclose(base, att.weights(visual * 2.0, skeleton))


def test_maps_of_the_wrong_channel_count_are_refused():
    att = _attention((64, 16))
    with pytest.raises(NetError, match=r"channels \(64, 16\).*got shapes"):
        att(torch.zeros(1, 32, 2), torch.zeros(1, 16, 2))
    with pytest.raises(NetError, match=r"expects 2 maps"):
        att(torch.zeros(1, 64, 2))


@pytest.mark.parametrize("lam", [-0.1, 1.5])
def test_lambda_outside_zero_one_is_refused(lam):
    with pytest.raises(NetError, match=r"lambda"):
        IntermediateAttention((64, 16), lam)
