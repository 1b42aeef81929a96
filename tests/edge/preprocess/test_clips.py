"""Model inputs from frame histories and sampler indices, on the real clip and synthetic ones."""

from __future__ import annotations

import numpy as np
import pytest

from edge.errors import PreprocessError
from edge.preprocess.clips import body_pixels, fusion_input, safety_clip
from edge.preprocess.crop import CropWindow, crop_window, fallback_window
from edge.sampler import history_needed, select_indices
from edge.sources.ntu import NtuBody
from shared.calibration import Calibration
from shared.wire import Body

TRACKED = np.full(25, 2, dtype=np.uint8)


def _person(body_id: str, cx: float, cy: float = 300.0, *, pixels: bool = True) -> Body:
    px = np.column_stack([np.linspace(cx - 40, cx + 40, 25), np.linspace(cy + 150, cy - 150, 25)])
    joints = np.column_stack(
        [(px[:, 0] - 320) / 500 * 2, (px[:, 1] - 240) / 500 * 2, np.full(25, 2.0)]
    )
    return Body(id=body_id, joints=joints, tracked=TRACKED, pixels=px if pixels else None)


def _numbered_images(n: int, h: int = 480, w: int = 640) -> list[np.ndarray]:
    return [np.full((h, w, 3), i, dtype=np.uint8) for i in range(n)]


def test_ntu_tick_gives_both_inputs_with_every_tracked_joint_inside_its_crop(
    ntu_video: list[np.ndarray], ntu_wire_frames: list[list[Body]]
) -> None:
    rgb_hist = history_needed(15)  # the last 60 frames of the 103
    images, bodies = ntu_video[-rgb_hist:], ntu_wire_frames[-rgb_hist:]
    rgb_idx, sk_idx = select_indices(len(images), 15), select_indices(len(ntu_wire_frames), 50)
    x = fusion_input(images, bodies, ntu_wire_frames, rgb_indices=rgb_idx, skeleton_indices=sk_idx)
    assert x.rgb.shape == (3, 15, 224, 112) and x.rgb.dtype == np.uint8
    assert x.skeleton.shape == (3, 50, 25, 2) and x.skeleton.dtype == np.float32
    assert x.body_ids == ("72057594037931101",)
    for k, i in enumerate(rgb_idx):
        (body,) = bodies[i]
        assert x.windows[k] == crop_window(body.pixels, body.tracked)
        assert x.windows[k].contains(body.pixels)[body.tracked == 2].all()
    # The crops are the real image's pixels (the model normalises them): not all padding.
    assert x.rgb.std() > 20


def test_rgb_frames_come_from_the_sampled_indices_in_order() -> None:
    images = _numbered_images(60)
    bodies = [[_person("p", 320)] for _ in range(60)]
    idx = select_indices(60, 15)
    x = fusion_input(images, bodies, bodies, rgb_indices=idx, skeleton_indices=idx)
    for k, i in enumerate(idx):
        assert (x.rgb[:, k] == i).all()


def test_warm_up_repeats_are_the_same_crop() -> None:
    images = _numbered_images(5)
    bodies = [[_person("p", 300 + 10 * i)] for i in range(5)]
    idx = select_indices(5, 15)
    x = fusion_input(images, bodies, bodies, rgb_indices=idx, skeleton_indices=idx)
    assert x.rgb.shape[1] == 15
    assert x.windows[0] == x.windows[1] == x.windows[2] != x.windows[3]


def test_frames_without_a_body_borrow_the_nearest_window_and_no_body_at_all_falls_back() -> None:
    images = _numbered_images(4)
    bodies: list[list[Body]] = [[], [_person("p", 200)], [], [_person("p", 400)]]
    x = fusion_input(
        images, bodies, bodies, rgb_indices=[0, 1, 2, 3], skeleton_indices=[0, 1, 2, 3]
    )
    w1, w3 = crop_window(bodies[1][0].pixels, TRACKED), crop_window(bodies[3][0].pixels, TRACKED)
    assert x.windows == (w1, w1, w1, w3)  # frame 2 is as near to 1 as to 3: the earlier wins
    empty: list[list[Body]] = [[], []]
    y = fusion_input(images[:2], empty, empty, rgb_indices=[0, 1], skeleton_indices=[0])
    assert y.windows == (fallback_window(640, 480),) * 2
    assert not y.skeleton.any()


def test_crop_follows_the_first_chosen_body_when_two_are_present() -> None:
    images = _numbered_images(6)
    frames = []
    for t in range(6):
        worker = _person("worker", 450 + 15 * (t % 2))  # moves: ranked first
        frames.append([_person("visitor", 150), worker])
    x = fusion_input(
        images, frames, frames, rgb_indices=list(range(6)), skeleton_indices=list(range(6))
    )  # fmt: skip
    assert x.body_ids == ("worker", "visitor")
    assert x.windows[0] == crop_window(frames[0][1].pixels, TRACKED)


def test_pixels_are_projected_through_the_calibration_and_scaled_to_the_image() -> None:
    cal = Calibration.model_validate(
        {
            "id": "c",
            "model": "pinhole",
            "color_size": {"width": 1280, "height": 960},
            "color": {"fx": 500.0, "fy": 500.0, "cx": 640.0, "cy": 480.0},
        }
    )
    body = _person("p", 320, pixels=False)
    full = body_pixels(body, cal)
    assert full is not None
    np.testing.assert_allclose(
        full[0], [500 * body.joints[0, 0] / 2 + 640, 500 * body.joints[0, 1] / 2 + 480]
    )
    half = body_pixels(body, cal, (640, 480))
    assert half is not None
    np.testing.assert_allclose(half, (full + 0.5) / 2 - 0.5)
    assert body_pixels(body, None) is None


def test_indices_outside_the_history_are_refused() -> None:
    images = _numbered_images(3)
    bodies: list[list[Body]] = [[], [], []]
    with pytest.raises(PreprocessError, match=r"indices \[3\] outside a history of 3"):
        fusion_input(images, bodies, bodies, rgb_indices=[0, 3], skeleton_indices=[0])
    with pytest.raises(PreprocessError, match="3 images but 2 body lists"):
        fusion_input(images, bodies[:2], bodies, rgb_indices=[0], skeleton_indices=[0])


def test_safety_clip_from_three_ntu_frames(
    ntu_video: list[np.ndarray], ntu_wire_frames: list[list[Body]], ntu_frames: list[list[NtuBody]]
) -> None:
    x = safety_clip(ntu_video[-3:], ntu_wire_frames[-3:])
    assert x.shape == (3, 3, 180, 320)
    # A joint dot (pure red) sits where the right hand is, in the last frame.
    hand = ntu_frames[-1][0].color_px[11] * 320 / 1920
    u, v = (int(c) for c in np.rint(hand))
    patch = x[:, 2, v - 1 : v + 2, u - 1 : u + 2].reshape(3, -1)
    assert ((patch[0] == 255) & (patch[1] == 0) & (patch[2] == 0)).any()


def test_window_type_is_reported_per_sampled_frame() -> None:
    images = _numbered_images(2)
    bodies = [[_person("p", 320)], [_person("p", 320)]]
    x = fusion_input(images, bodies, bodies, rgb_indices=[1, 1, 0], skeleton_indices=[0])
    assert len(x.windows) == 3 and all(isinstance(w, CropWindow) for w in x.windows)
