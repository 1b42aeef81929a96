"""Skeleton normalisation: NTU layout, centring, body choice, padding, axes."""

from __future__ import annotations

import numpy as np
import pytest

from edge.errors import PreprocessError
from edge.preprocess.skeleton import choose_bodies, skeleton_tensor, to_kinect_axes
from edge.sources.ntu import NtuBody
from shared.skeleton import Joint
from shared.wire import Body

TRACKED = np.full(25, 2, dtype=np.uint8)


def _body(body_id: str, offset: tuple[float, float, float], wiggle: float = 0.0) -> Body:
    joints = np.tile(np.asarray(offset, dtype=np.float32), (25, 1))
    joints[:, 1] += np.linspace(0, 1.6, 25, dtype=np.float32)  # a standing, 1.6 m tall body
    joints[Joint.HAND_RIGHT, 0] += wiggle
    return Body(id=body_id, joints=joints, tracked=TRACKED)


def test_ntu_clip_becomes_xyz_frames_joints_persons_centred_on_first_spine_mid(
    ntu_frames: list[list[NtuBody]], ntu_wire_frames: list[list[Body]]
) -> None:
    x = skeleton_tensor(ntu_wire_frames)
    assert x.shape == (3, 103, 25, 2) and x.dtype == np.float32
    raw = np.stack([f[0].joints for f in ntu_frames])  # (T, 25, 3)
    expected = raw - raw[0, Joint.SPINE_MID]
    np.testing.assert_allclose(x[..., 0].transpose(1, 2, 0), expected, atol=1e-6)
    assert np.array_equal(x[:, 0, Joint.SPINE_MID, 0], [0, 0, 0])
    assert not x[..., 1].any()  # one person: the second slot is zero padding


def test_moving_person_is_chosen_over_a_static_ghost_and_a_passer_by() -> None:
    frames = []
    for t in range(10):
        bodies = [_body("ghost", (1, 0, 3)), _body("worker", (0, 0, 2), wiggle=0.3 * (t % 2))]
        if t == 4:
            bodies.append(_body("passer", (-1, 0, 4), wiggle=5.0))
        frames.append(bodies)
    # The worker moves; the passer-by is seen once (no motion); the ghost never moves.
    assert choose_bodies(frames, 2) == ["worker", "ghost"]
    assert choose_bodies(frames, 1) == ["worker"]
    x = skeleton_tensor(frames)
    # Slot 0 is the worker, centred on its own first SpineMid; the ghost keeps its offset.
    np.testing.assert_allclose(x[:, 0, Joint.SPINE_MID, 0], [0, 0, 0])
    np.testing.assert_allclose(x[:, 0, Joint.SPINE_MID, 1], [1, 0, 1], atol=1e-6)


def test_a_body_absent_in_some_frames_is_zero_there_and_present_elsewhere() -> None:
    frames: list[list[Body]] = [[_body("a", (0, 0, 2))], [], [_body("a", (0.5, 0, 2))]]
    x = skeleton_tensor(frames)
    assert not x[:, 1].any()
    np.testing.assert_allclose(x[:, 2, Joint.SPINE_MID, 0], [0.5, 0, 0], atol=1e-6)


def test_a_clip_without_bodies_is_all_zeros() -> None:
    x = skeleton_tensor([[], [], []])
    assert x.shape == (3, 3, 25, 2) and not x.any()
    assert choose_bodies([[]]) == []


def test_explicit_body_order_is_kept() -> None:
    frames = [[_body("a", (0, 0, 2)), _body("b", (1, 0, 2))]]
    x = skeleton_tensor(frames, bodies=["b", "a"])
    np.testing.assert_allclose(x[:, 0, Joint.SPINE_MID, 1], [-1, 0, 0], atol=1e-6)


def test_untracked_joints_are_kept_or_zeroed_on_request() -> None:
    body = _body("a", (0, 0, 2))
    state = TRACKED.copy()
    state[Joint.HEAD] = 0
    frames = [[Body(id="a", joints=body.joints, tracked=state)]]
    kept = skeleton_tensor(frames)
    zeroed = skeleton_tensor(frames, untracked="zero")
    assert kept[:, 0, Joint.HEAD, 0].any()
    assert not zeroed[:, 0, Joint.HEAD, 0].any()
    np.testing.assert_array_equal(
        np.delete(kept, Joint.HEAD, axis=2), np.delete(zeroed, Joint.HEAD, axis=2)
    )


def test_opencv_axes_are_rotated_into_kinect_v2_space() -> None:
    np.testing.assert_array_equal(
        to_kinect_axes(np.array([[1.0, 2.0, 3.0]]), "opencv"), [[-1, -2, 3]]
    )
    np.testing.assert_array_equal(to_kinect_axes(np.array([1.0, 2.0, 3.0])), [1, 2, 3])
    frames = [[_body("a", (0, 0, 2))]]
    up = skeleton_tensor(frames)[1, 0, Joint.THUMB_RIGHT, 0]
    down = skeleton_tensor(frames, camera_axes="opencv")[1, 0, Joint.THUMB_RIGHT, 0]
    assert up == pytest.approx(-down)


def test_bad_arguments_are_refused() -> None:
    with pytest.raises(PreprocessError, match="at most 2 ids"):
        skeleton_tensor([[]], bodies=["a", "b", "c"])
    with pytest.raises(PreprocessError, match="untracked"):
        skeleton_tensor([[]], untracked="drop")  # type: ignore[arg-type]
    with pytest.raises(PreprocessError, match="max_bodies"):
        choose_bodies([[]], 0)
