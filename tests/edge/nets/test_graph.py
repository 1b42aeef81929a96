"""The NTU graph and P1's spatial partition (eq. 1-4), checked against hand-derived values.

Expected numbers come from DESIGN.md section 4's bone list, not from the code:
the graph is a tree of 25 joints and 24 bones centred on SpineShoulder (index 20).
"""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from edge.errors import NetError
from edge.nets.graph import (
    CLOSER,
    FARTHER,
    ROOT,
    adjacency,
    hop_distances,
    normalised_adjacency,
    ntu_partitioned_adjacency,
    partition_masks,
)
from shared.skeleton import CENTRE_JOINT, Joint

# Bones per joint, read off DESIGN.md's edge list (1-based there, 0-based here). In ST-GCN's
# NTU graph the hand chain is hand - thumb - hand tip (22-23, 23-8, 24-25, 25-12 1-based).
EXPECTED_DEGREE = {
    Joint.SPINE_BASE: 3,  # spine mid, both hips
    Joint.SPINE_MID: 2,
    Joint.NECK: 2,
    Joint.HEAD: 1,
    Joint.SHOULDER_LEFT: 2,
    Joint.ELBOW_LEFT: 2,
    Joint.WRIST_LEFT: 2,
    Joint.HAND_LEFT: 2,  # wrist, thumb
    Joint.SHOULDER_RIGHT: 2,
    Joint.ELBOW_RIGHT: 2,
    Joint.WRIST_RIGHT: 2,
    Joint.HAND_RIGHT: 2,
    Joint.HIP_LEFT: 2,
    Joint.KNEE_LEFT: 2,
    Joint.ANKLE_LEFT: 2,
    Joint.FOOT_LEFT: 1,
    Joint.HIP_RIGHT: 2,
    Joint.KNEE_RIGHT: 2,
    Joint.ANKLE_RIGHT: 2,
    Joint.FOOT_RIGHT: 1,
    Joint.SPINE_SHOULDER: 4,  # spine mid, neck, both shoulders
    Joint.HAND_TIP_LEFT: 1,
    Joint.THUMB_LEFT: 2,  # hand, hand tip
    Joint.HAND_TIP_RIGHT: 1,
    Joint.THUMB_RIGHT: 2,
}
LEAVES = {j for j, d in EXPECTED_DEGREE.items() if d == 1}

# Hops to the centre along the body, e.g. foot: ankle, knee, hip, spine base, spine mid,
# spine shoulder = 6; hand tip: thumb, hand, wrist, elbow, shoulder, spine shoulder = 6.
EXPECTED_HOPS_TO_CENTRE = {
    Joint.SPINE_SHOULDER: 0,
    Joint.SPINE_MID: 1,
    Joint.NECK: 1,
    Joint.SHOULDER_RIGHT: 1,
    Joint.HEAD: 2,
    Joint.SPINE_BASE: 2,
    Joint.HIP_LEFT: 3,
    Joint.HAND_LEFT: 4,
    Joint.THUMB_LEFT: 5,
    Joint.FOOT_LEFT: 6,
    Joint.FOOT_RIGHT: 6,
    Joint.HAND_TIP_LEFT: 6,
    Joint.HAND_TIP_RIGHT: 6,
}


def test_adjacency_is_symmetric_without_self_loops_and_has_the_24_bones():
    a = adjacency()
    assert a.shape == (25, 25)
    assert (a == a.T).all()
    assert (np.diag(a) == 0).all()
    assert a.sum() == 2 * 24


def test_every_joint_has_its_anatomical_degree():
    degree = adjacency().sum(axis=1)
    for joint, expected in EXPECTED_DEGREE.items():
        assert degree[joint] == expected, joint.name


def test_hop_distances_to_the_centre_are_true_path_lengths_not_capped():
    to_centre = hop_distances(adjacency())[:, CENTRE_JOINT]
    for joint, hops in EXPECTED_HOPS_TO_CENTRE.items():
        assert to_centre[joint] == hops, joint.name
    # A tree: the distance matrix is symmetric and finite everywhere.
    d = hop_distances(adjacency())
    assert (d == d.T).all() and np.isfinite(d).all()


def test_subset_sizes_follow_from_the_tree():
    # Root subset: in a tree, a bone's two ends lie exactly one hop apart in distance to the
    # centre (the farther end's path to the centre runs through the other end), so the only
    # neighbour at the root's own distance is the root itself: 25 entries, the diagonal.
    # Each of the 24 bones then lands once in 'closer' (seen from its farther end) and once
    # in 'farther' (seen from its closer end): 24 and 24 entries.
    masks = partition_masks(adjacency())
    assert masks[ROOT].sum() == 25
    assert (masks[ROOT] == np.eye(25)).all()
    assert masks[CLOSER].sum() == 24
    assert masks[FARTHER].sum() == 24


def test_every_joint_but_the_centre_has_exactly_one_closer_neighbour():
    closer_count = partition_masks(adjacency())[CLOSER].sum(axis=1)
    for joint in Joint:
        assert closer_count[joint] == (0 if joint == CENTRE_JOINT else 1), joint.name


def test_only_the_leaves_have_no_farther_neighbour():
    farther_count = partition_masks(adjacency())[FARTHER].sum(axis=1)
    assert {Joint(j) for j in np.flatnonzero(farther_count == 0)} == LEAVES
    # The centre sees all four of its bones as 'farther'.
    assert farther_count[CENTRE_JOINT] == 4


def test_closer_of_one_end_is_farther_of_the_other():
    masks = partition_masks(adjacency())
    assert (masks[CLOSER] == masks[FARTHER].T).all()
    assert masks[CLOSER][Joint.SPINE_MID, CENTRE_JOINT] == 1
    assert masks[FARTHER][CENTRE_JOINT, Joint.SPINE_MID] == 1


def test_normalisation_is_symmetric_with_degree_plus_one():
    n = normalised_adjacency(adjacency())
    assert np.allclose(n, n.T)
    # Lambda_ii = degree + 1: spine shoulder 5, spine mid 3, head 2.
    assert n[CENTRE_JOINT, CENTRE_JOINT] == pytest.approx(1 / 5)
    assert n[Joint.HEAD, Joint.HEAD] == pytest.approx(1 / 2)
    assert n[CENTRE_JOINT, Joint.SPINE_MID] == pytest.approx(1 / np.sqrt(5 * 3))
    assert n[Joint.HEAD, Joint.FOOT_LEFT] == 0


def test_partitioned_subsets_split_the_normalised_matrix_exactly():
    a = ntu_partitioned_adjacency()
    assert a.shape == (3, 25, 25) and a.dtype == np.float32
    assert np.allclose(a.sum(axis=0), normalised_adjacency(adjacency()))
    assert np.allclose(a[ROOT], a[ROOT].T)
    assert np.allclose(a[CLOSER], a[FARTHER].T)
    # No entry belongs to two subsets.
    assert ((a != 0).sum(axis=0) <= 1).all()


def test_a_joint_cut_off_from_the_centre_is_refused():
    with pytest.raises(NetError, match=r"not connected to the centre"):
        partition_masks(adjacency(4, [(0, 1), (1, 2)]), centre=0)


def test_a_bone_outside_the_joint_range_is_refused():
    with pytest.raises(NetError, match=r"edge \(0, 30\)"):
        adjacency(25, [(0, 30)])


def test_graph_module_does_not_import_torch():
    code = "import sys, edge.nets.graph; sys.exit('torch' in sys.modules)"
    assert subprocess.run([sys.executable, "-c", code], check=False).returncode == 0
