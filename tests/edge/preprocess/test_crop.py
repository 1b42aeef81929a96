"""P1's person crop: window arithmetic, zero padding at the borders, the real NTU clip."""

from __future__ import annotations

import numpy as np
import pytest

from edge.errors import PreprocessError
from edge.preprocess.crop import CropWindow, crop_person, crop_window, fallback_window
from edge.sources.ntu import NtuBody
from shared.skeleton import Joint


def _box_skeleton(
    xmin: float, xmax: float, ymin: float, ymax: float, base: tuple[float, float],
    mid: tuple[float, float],
) -> np.ndarray:  # fmt: skip
    """Joints with the given box: two corners at joints 2 and 24, the rest inside."""
    px = np.column_stack([np.linspace(xmin, xmax, 25), np.linspace(ymax, ymin, 25)])
    px[Joint.SPINE_BASE], px[Joint.SPINE_MID] = base, mid
    px[Joint.NECK], px[Joint.THUMB_RIGHT] = (xmin, ymin), (xmax, ymax)
    return px


TRACKED = np.full(25, 2, dtype=np.uint8)


def test_window_is_w_m_by_alpha_w_m_centred_on_the_box() -> None:
    # w_b = 40, h_b = 120, d_h = 30: w_m = max(40, 60) + 30 = 90, centre (25, 100); in whole
    # pixels ceil(90) + 1 = 91 wide, 182 high, from floor(25 - 45.5 + 0.5), floor(100 - 91 + 0.5).
    px = _box_skeleton(5, 45, 40, 160, base=(25, 140), mid=(25, 110))
    assert crop_window(px, TRACKED) == CropWindow(x0=-20, y0=9, width=91, height=182)


def test_wide_box_uses_its_width_and_alpha_scales_the_height() -> None:
    # w_b = 200 > h_b / 2 = 50; d_h = 10: w_m = 210 -> 211 x max(315 + 1, round(316.5)).
    px = _box_skeleton(100, 300, 100, 200, base=(200, 160), mid=(200, 150))
    assert crop_window(px, TRACKED, alpha=1.5) == CropWindow(x0=95, y0=-8, width=211, height=316)


def test_untracked_joints_do_not_stretch_the_window_and_missing_spine_means_no_d_h() -> None:
    px = _box_skeleton(5, 45, 40, 160, base=(25, 140), mid=(25, 110))
    state = TRACKED.copy()
    before = crop_window(px, state)
    px[3], state[3] = [1000, 1000], 0  # far away, but not tracked
    assert crop_window(px, state) == before
    assert crop_window(px, state, min_state=0) != before
    state[Joint.SPINE_MID] = 0
    # d_h = 0: w_m = max(40, 120 / 2) = 60 -> 61 x 122.
    window = crop_window(px, state)
    assert (window.width, window.height) == (61, 122)


def test_no_usable_joint_is_an_error_naming_the_rule() -> None:
    with pytest.raises(PreprocessError, match="no joint with tracking state >= 1"):
        crop_window(np.zeros((25, 2)), np.zeros(25, dtype=np.uint8))
    with pytest.raises(PreprocessError, match=r"expected pixels \(25, 2\)"):
        crop_window(np.zeros((24, 2)), TRACKED[:24])


def test_window_leaving_the_image_is_padded_with_zeros() -> None:
    image = np.full((200, 300, 3), 255, dtype=np.uint8)
    px = _box_skeleton(5, 45, 40, 160, base=(25, 140), mid=(25, 110))
    crop, transform = crop_person(image, crop_window(px, TRACKED), width=112, height=224)
    assert crop.shape == (224, 112, 3) and crop.dtype == np.uint8
    # The window starts 20 px left of the image: 20 * 112 / 91 = 24.6 -> 25 padded columns.
    assert (crop[:, :25] == 0).all()
    assert (crop[:, 25:] == 255).all()
    assert transform.apply(np.array([0.0, 10.0]))[0] == pytest.approx(20.5 * 112 / 91 - 0.5)


def test_window_past_the_bottom_right_corner_pads_those_sides() -> None:
    image = np.full((100, 100, 3), 200, dtype=np.uint8)
    crop, _ = crop_person(
        image, CropWindow(x0=50, y0=0, width=100, height=200), width=50, height=100
    )
    assert (crop[:50, :25] == 200).all()
    assert (crop[50:] == 0).all() and (crop[:, 25:] == 0).all()


def test_window_wholly_outside_the_image_gives_a_black_crop() -> None:
    image = np.full((100, 100, 3), 200, dtype=np.uint8)
    crop, _ = crop_person(
        image, CropWindow(x0=500, y0=500, width=10, height=20), width=8, height=16
    )
    assert crop.shape == (16, 8, 3) and not crop.any()


def test_transform_maps_a_marked_pixel_to_where_it_lands_in_the_crop() -> None:
    image = np.zeros((1080, 1920, 3), dtype=np.uint8)
    image[598:603, 1010:1015] = 255  # a 5x5 mark centred on (1012, 600)
    window = CropWindow(x0=900, y0=300, width=300, height=600)
    crop, transform = crop_person(image, window)
    y, x = np.unravel_index(np.argmax(crop[..., 0]), crop.shape[:2])
    expected = transform.apply(np.array([1012.0, 600.0]))
    assert abs(x - expected[0]) <= 1 and abs(y - expected[1]) <= 1


def test_bad_images_are_refused() -> None:
    window = CropWindow(0, 0, 10, 20)
    with pytest.raises(PreprocessError, match="uint8 image"):
        crop_person(np.zeros((10, 10, 3), dtype=np.float32), window)
    with pytest.raises(PreprocessError, match="uint8 image"):
        crop_person(np.zeros((10, 10), dtype=np.uint8), window)


def test_fallback_window_is_centred_full_height() -> None:
    assert fallback_window(1920, 1080) == CropWindow(x0=690, y0=0, width=540, height=1080)


def test_every_tracked_joint_of_the_ntu_clip_lies_inside_its_crop(
    ntu_frames: list[list[NtuBody]], ntu_video: list[np.ndarray]
) -> None:
    assert len(ntu_video) == len(ntu_frames) == 103
    for i, (bodies, image) in enumerate(zip(ntu_frames, ntu_video, strict=True)):
        (body,) = bodies
        window = crop_window(body.color_px, body.tracking)
        assert window.height == 2 * window.width
        tracked = body.tracking == 2
        assert window.contains(body.color_px)[tracked].all(), f"frame {i}"
        crop, transform = crop_person(image, window)
        assert crop.shape == (224, 112, 3)
        inside = transform.apply(body.color_px[tracked])
        assert (inside >= -0.5).all() and (inside[:, 0] <= 111.5).all(), f"frame {i}"
        assert (inside[:, 1] <= 223.5).all(), f"frame {i}"
        # The person fills the crop: it is not padding (the person is well inside the image).
        assert crop.reshape(-1, 3).any(axis=1).mean() > 0.99, f"frame {i}"
