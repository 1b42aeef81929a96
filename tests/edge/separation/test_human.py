"""Skeleton capsules: parts, inferred and missing joints; plausibility and bone medians."""

from __future__ import annotations

import math

import numpy as np

from edge.separation.distance import segment_closest_points
from edge.separation.human import (
    BONES,
    BoneLengths,
    HumanParams,
    HumanRadii,
    body_capsules,
    bone_lengths,
    check_plausible,
)
from shared.skeleton import NTU_EDGES, Joint
from tests.edge.separation.scene import standing

J = Joint
PARAMS = HumanParams()
ALL = np.full(25, 2, dtype=np.uint8)


def _covers(capsules, point: np.ndarray) -> bool:
    """Whether ``point`` lies inside one of the capsules."""
    seg = np.repeat(point[None, None], 2, axis=1)  # a point as a segment (1, 2, 3)
    dist, *_ = segment_closest_points(seg, capsules.segments)
    return bool((dist <= capsules.radii + 1e-9).any())


def test_a_tracked_body_is_its_bones_and_a_head() -> None:
    joints = standing(0.0, -2.0, math.pi / 2)
    caps = body_capsules(joints, ALL, PARAMS)
    assert len(caps.parts) == 1 + len(NTU_EDGES) + 2
    assert caps.parts[0] == "head" and caps.radii[0] == HumanRadii().head
    np.testing.assert_allclose(caps.segments[0], [joints[J.HEAD], joints[J.HEAD]])
    assert {"torso", "forearm_left", "hand_right", "thigh_left", "foot_right"} <= set(caps.parts)
    k = caps.parts.index("forearm_left")
    assert caps.radii[k] == HumanRadii().forearm
    assert set(map(int, caps.joints[k])) == {J.ELBOW_LEFT, J.WRIST_LEFT}
    assert not caps.inferred.any() and not caps.reach.any()
    # The fingers: hand to hand tip.
    assert any(set(map(int, e)) == {J.HAND_LEFT, J.HAND_TIP_LEFT} for e in caps.joints)


def test_inferred_joints_flag_their_capsules() -> None:
    joints = standing(0.0, -2.0, math.pi / 2)
    states = ALL.copy()
    states[J.ELBOW_RIGHT] = 1
    caps = body_capsules(joints, states, PARAMS)
    flagged = {caps.parts[k] for k in np.flatnonzero(caps.inferred)}
    assert flagged == {"upper_arm_right", "forearm_right"}


def test_a_missing_wrist_leaves_reach_spheres_that_cover_it() -> None:
    joints = standing(0.0, -2.0, math.pi / 2, lean=0.4)
    states = ALL.copy()
    states[J.WRIST_LEFT] = 0
    caps = body_capsules(joints, states, PARAMS)
    ends = {frozenset(map(int, e)) for e in caps.joints}
    assert frozenset({J.ELBOW_LEFT, J.WRIST_LEFT}) not in ends
    reach = [caps.parts[k] for k in np.flatnonzero(caps.reach)]
    assert sorted(reach) == ["forearm_left_unseen", "hand_left_unseen"]
    assert caps.inferred[caps.reach].all()
    assert _covers(caps, joints[J.WRIST_LEFT])


def test_a_missing_arm_is_covered_from_the_shoulder_girdle() -> None:
    joints = standing(0.0, -2.0, math.pi / 2)
    arm = [J.SHOULDER_LEFT, J.ELBOW_LEFT, J.WRIST_LEFT, J.HAND_LEFT, J.HAND_TIP_LEFT,
           J.THUMB_LEFT]  # fmt: skip
    # Raise the arm forward (the worst case for a sphere at the spine).
    joints[arm[1:]] = (
        joints[J.SHOULDER_LEFT]
        + np.array([[0.3, 0, 0], [0.55, 0, 0], [0.63, 0, 0], [0.70, 0, 0], [0.63, 0.03, 0]])
        @ np.array([[0, 1, 0], [-1, 0, 0], [0, 0, 1]]).T
    )  # forward is world +y here
    states = ALL.copy()
    states[arm] = 0
    caps = body_capsules(joints, states, PARAMS)
    for j in arm:
        assert _covers(caps, joints[j]), J(j).name
    # With the subject's median lengths the sphere is tighter but still covers the arm.
    median = bone_lengths(joints)
    tight = body_capsules(joints, states, PARAMS, median)
    assert tight.radii[tight.reach].max() < caps.radii[caps.reach].max()
    for j in arm:
        assert _covers(tight, joints[j]), J(j).name


def test_a_missing_head_gets_a_head_sized_sphere() -> None:
    joints = standing(0.0, -2.0, math.pi / 2)
    states = ALL.copy()
    states[J.HEAD] = 0
    caps = body_capsules(joints, states, PARAMS)
    assert "head" not in caps.parts and "head_unseen" in caps.parts
    k = caps.parts.index("head_unseen")
    assert caps.radii[k] >= HumanRadii().head + np.linalg.norm(joints[J.HEAD] - joints[J.NECK])
    assert _covers(caps, joints[J.HEAD])


def test_the_checks_without_history() -> None:
    joints = standing(0.0, -2.0, math.pi / 2)
    assert check_plausible(joints, ALL, PARAMS) is None
    bad = joints.copy()
    bad[J.KNEE_LEFT] = np.nan
    assert check_plausible(bad, ALL, PARAMS).reason == "non_finite"
    states = ALL.copy()
    states[J.KNEE_LEFT] = 0
    assert check_plausible(bad, states, PARAMS) is None  # an untracked joint has no position
    few = np.zeros(25, dtype=np.uint8)
    few[:9] = 2
    assert check_plausible(joints, few, PARAMS).reason == "too_few_joints"
    box = HumanParams(bounds=((-1.0, -1.0, 0.0), (1.0, 1.0, 2.0)))
    assert check_plausible(joints, ALL, box).reason == "outside_bounds"


def test_bone_lengths_against_ranges_then_the_subjects_median() -> None:
    joints = standing(0.0, -2.0, math.pi / 2)
    measured = np.ones(len(BONES), dtype=bool)
    lengths = bone_lengths(joints)
    history = BoneLengths(PARAMS)
    giant = lengths.copy()
    giant[BONES.index((J.KNEE_LEFT, J.HIP_LEFT))] = 0.9  # a 0.9 m thigh: outside the range
    assert history.check(giant, measured).reason == "bone_length"
    for _ in range(PARAMS.median_min):
        assert history.check(lengths, measured) is None
    # A 30 % longer thigh: within the range but off the subject's own median.
    k = BONES.index((J.KNEE_LEFT, J.HIP_LEFT))
    off = lengths.copy()
    off[k] *= 1.3
    problem = history.check(off, measured)
    assert problem is not None and problem.reason == "bone_length" and "thigh" in problem.detail
    # A short bone 8 cm off is within the absolute tolerance (tracker noise on both ends).
    small = lengths.copy()
    hand = BONES.index((J.HAND_LEFT, J.WRIST_LEFT))
    small[hand] += 0.08
    assert history.check(small, measured) is None
    # A bone not measured (an end not tracked) is not checked.
    unmeasured = measured.copy()
    unmeasured[k] = False
    assert history.check(off, unmeasured) is None


def test_a_consistent_new_body_restarts_the_median() -> None:
    joints = standing(0.0, -2.0, math.pi / 2)
    measured = np.ones(len(BONES), dtype=bool)
    history = BoneLengths(PARAMS)
    for _ in range(10):
        assert history.check(bone_lengths(joints), measured) is None
    bigger = bone_lengths(joints) * 1.35  # another, larger person behind the same id
    results = [history.check(bigger, measured) for _ in range(PARAMS.median_reset_after + 1)]
    assert all(r is not None for r in results[: PARAMS.median_reset_after])
    assert results[-1] is None


def test_the_running_median_is_numpys() -> None:
    rng = np.random.default_rng(3)
    history = BoneLengths(HumanParams(median_window=9))
    base = bone_lengths(standing(0.0, -2.0, math.pi / 2))
    frames = []
    for k in range(14):
        lengths = base * rng.uniform(0.95, 1.05, len(BONES))
        measured = rng.random(len(BONES)) > 0.3
        measured[0] = False  # never measured
        assert history.check(lengths, measured) is None
        frames.append(np.where(measured, lengths, np.nan))
        if k + 1 >= PARAMS.median_min:
            want = np.full(len(BONES), np.nan)
            window = np.stack(frames[-9:])
            ok = ~np.isnan(window).all(axis=0)
            want[ok] = np.nanmedian(window[:, ok], axis=0)
            np.testing.assert_allclose(history.median(), want)
