"""The ST-GCN skeleton stream: graph conv orientation, nine units, person maximum."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from edge.errors import NetError
from edge.nets.graph import CLOSER, FARTHER, ROOT, ntu_partitioned_adjacency
from edge.nets.stgcn import GraphConv, SkeletonStream
from shared.skeleton import CENTRE_JOINT, Joint


def _stream(**changes) -> SkeletonStream:
    kwargs = dict(
        in_channels=3,
        persons=2,
        widths=(8, 8, 8, 16, 16, 16, 32, 32, 32),
        strides=(1, 1, 1, 2, 1, 1, 2, 1, 1),
        temporal_kernel=9,
        dropout=0.5,
        num_classes=5,
    )
    kwargs.update(changes)
    torch.manual_seed(0)
    return SkeletonStream(**kwargs).eval()


def _one_subset_conv(subset: int) -> GraphConv:
    """A 1 -> 1 channel graph conv that passes its input through subset ``subset`` only."""
    conv = GraphConv(1, 1, ntu_partitioned_adjacency(), edge_importance=False)
    with torch.no_grad():
        conv.conv.weight.zero_()
        conv.conv.bias.zero_()
        conv.conv.weight[0, subset] = 1.0  # input channel k * C_in + c, here k
    return conv


def _receivers(subset: int, source: Joint) -> set[Joint]:
    x = torch.zeros(1, 1, 1, 25)
    x[..., source] = 1.0
    with torch.no_grad():
        y = _one_subset_conv(subset)(x)[0, 0, 0]
    return {Joint(j) for j in torch.nonzero(y).flatten().tolist()}


def test_closer_subset_sends_the_centre_signal_to_its_four_neighbours():
    # Roots whose neighbour closer to the centre is the centre itself.
    assert _receivers(CLOSER, CENTRE_JOINT) == {
        Joint.SPINE_MID,
        Joint.NECK,
        Joint.SHOULDER_LEFT,
        Joint.SHOULDER_RIGHT,
    }


def test_farther_subset_sends_spine_mid_to_the_centre_and_root_to_itself():
    # Spine mid (1 hop) is 'farther' only for the centre; spine base (2 hops) sees it closer.
    assert _receivers(FARTHER, Joint.SPINE_MID) == {CENTRE_JOINT}
    assert _receivers(CLOSER, Joint.SPINE_MID) == {Joint.SPINE_BASE}
    assert _receivers(ROOT, Joint.SPINE_MID) == {Joint.SPINE_MID}


def test_graph_conv_weights_a_neighbour_by_the_symmetric_normalisation():
    x = torch.zeros(1, 1, 1, 25)
    x[..., Joint.SPINE_MID] = 1.0
    with torch.no_grad():
        y = _one_subset_conv(FARTHER)(x)[0, 0, 0]
    # degree + 1: spine shoulder 5, spine mid 3.
    assert y[CENTRE_JOINT].item() == pytest.approx(1 / np.sqrt(5 * 3), rel=1e-6)


def test_graph_conv_matches_the_per_subset_sum_written_out():
    torch.manual_seed(1)
    a = ntu_partitioned_adjacency()
    conv = GraphConv(4, 6, a, edge_importance=True)
    with torch.no_grad():
        conv.importance.uniform_(0.5, 1.5)
        x = torch.randn(2, 4, 5, 25)
        got = conv(x)
        weight = conv.conv.weight[:, :, 0, 0].reshape(6, 3, 4)  # [C_out, K, C_in]
        eff = torch.from_numpy(a) * conv.importance  # [K, root i, neighbour j]
        want = conv.conv.bias[None, :, None, None] + sum(
            torch.einsum("oc,nctj,ij->noti", weight[:, k], x, eff[k]) for k in range(3)
        )
    assert torch.allclose(got, want, atol=1e-5)


def test_stream_maps_clips_to_logits_and_shrinks_time_by_the_strides():
    stream = _stream()
    x = torch.randn(3, 3, 50, 25, 2)
    with torch.no_grad():
        h = stream.per_person(stream.embed(x))
        assert h.shape == (3 * 2, 16, 25, 25)  # one stride 2 in the first six units
        h = stream.shared(stream.person_max(h))
        assert h.shape == (3, 32, 13, 25)
        assert stream(x).shape == (3, 5)


def test_stream_has_six_per_person_units_and_three_shared_ones():
    stream = _stream()
    assert len(stream.person_units) == 6
    assert len(stream.shared_units) == 3


def test_person_max_is_the_elementwise_maximum_of_each_samples_groups():
    stream = _stream()
    h = torch.randn(2 * 2, 4, 3, 25)  # [B * M, C, T, V], person-major inside a sample
    got = stream.person_max(h)
    assert torch.equal(got[0], torch.maximum(h[0], h[1]))
    assert torch.equal(got[1], torch.maximum(h[2], h[3]))


def test_swapping_the_two_persons_changes_nothing():
    stream = _stream()
    x = torch.randn(2, 3, 20, 25, 2)
    with torch.no_grad():
        assert torch.allclose(stream(x), stream(x.flip(-1)), atol=1e-6)


def test_samples_in_a_batch_do_not_mix():
    stream = _stream()
    x = torch.randn(3, 3, 20, 25, 2)
    with torch.no_grad():
        together = stream(x)
        alone = torch.cat([stream(x[i : i + 1]) for i in range(3)])
    assert torch.allclose(together, alone, atol=1e-5)


def test_the_second_person_matters():
    # Guards against a max over the wrong axis: the second person's joints must reach the output.
    stream = _stream()
    x = torch.randn(1, 3, 20, 25, 2)
    y = x.clone()
    y[..., 1] += 3.0
    with torch.no_grad():
        assert not torch.allclose(stream(x), stream(y))


def test_a_stream_without_nine_units_is_refused():
    with pytest.raises(NetError, match=r"9 widths"):
        _stream(widths=(8,) * 8, strides=(1,) * 8)
