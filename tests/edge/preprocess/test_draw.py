"""The skeleton overlay for P2's safety model and its uint8 clip tensor."""

from __future__ import annotations

import numpy as np
import pytest

from edge.errors import PreprocessError
from edge.preprocess.draw import BONE_RGB, JOINT_RGB, draw_skeletons, safety_input
from edge.sources.ntu import NtuBody
from shared.skeleton import NTU_EDGES, Joint


def _grey(h: int = 1080, w: int = 1920) -> np.ndarray:
    return np.full((h, w, 3), 90, dtype=np.uint8)


def _vertical_skeleton() -> tuple[np.ndarray, np.ndarray]:
    """Every joint on distinct pixels of a wide zig-zag, tracked."""
    j = np.arange(25)
    px = np.column_stack([300 + 60 * j, np.where(j % 2 == 0, 300, 700)]).astype(np.float64)
    return px, np.full(25, 2, dtype=np.uint8)


def test_overlay_is_320_by_180_with_joint_dots_and_bone_lines() -> None:
    px, state = _vertical_skeleton()
    out = draw_skeletons(_grey(), [(px, state)])
    assert out.shape == (180, 320, 3) and out.dtype == np.uint8
    s = 320 / 1920
    for x, y in px:  # a joint centre is the joint colour
        u, v = round((x + 0.5) * s - 0.5), round((y + 0.5) * s - 0.5)
        assert tuple(out[v, u]) == JOINT_RGB
    for a, b in NTU_EDGES:  # the middle of each bone is green-dominated (anti-aliased line)
        mid = (px[a] + px[b]) / 2
        u, v = round((mid[0] + 0.5) * s - 0.5), round((mid[1] + 0.5) * s - 0.5)
        r, g, bl = (int(c) for c in out[v, u])
        if np.linalg.norm(px - mid, axis=1).min() * s > 4:  # not under some joint's dot
            assert g > 150 and r < 120 and bl < 120, (a, b, out[v, u])
    assert BONE_RGB == (0, 255, 0)


def test_untracked_joints_and_their_bones_are_not_drawn() -> None:
    px, state = _vertical_skeleton()
    state = np.zeros(25, dtype=np.uint8)
    state[[Joint.HEAD, Joint.NECK]] = 2
    out = draw_skeletons(_grey(), [(px, state)])
    changed = (out != 90).any(axis=2)
    # Only the head and neck dots and the bone between them are drawn (well under 1 %).
    assert 0 < changed.mean() < 0.01
    elbow = px[Joint.ELBOW_LEFT] * 320 / 1920
    assert not changed[
        int(elbow[1]) - 3 : int(elbow[1]) + 4, int(elbow[0]) - 3 : int(elbow[0]) + 4
    ].any()


def test_no_skeleton_is_just_the_resized_frame() -> None:
    out = draw_skeletons(_grey(), [])
    assert (out == 90).all()


def test_far_away_pixels_do_not_crash_the_drawing() -> None:
    px, state = _vertical_skeleton()
    px[0] = [1e12, -1e12]
    out = draw_skeletons(_grey(), [(px, state)])
    assert out.shape == (180, 320, 3)


def test_safety_input_is_the_drawn_pixels_channels_then_time_as_uint8(
    ntu_frames: list[list[NtuBody]], ntu_video: list[np.ndarray]
) -> None:
    images = ntu_video[:3]
    skeletons = [[(b.color_px, b.tracking) for b in frame] for frame in ntu_frames[:3]]
    x = safety_input(images, skeletons)
    assert x.shape == (3, 3, 180, 320) and x.dtype == np.uint8
    drawn = draw_skeletons(images[1], skeletons[1])
    np.testing.assert_array_equal(x[2, 1], drawn[..., 2])  # blue channel of frame 1
    # The person's skeleton is on the frame: joint-coloured pixels exist.
    assert (drawn == JOINT_RGB).all(axis=2).sum() > 20


def test_safety_input_needs_one_skeleton_list_per_image() -> None:
    with pytest.raises(PreprocessError, match="as many skeleton lists as images"):
        safety_input([_grey()] * 3, [[]])
