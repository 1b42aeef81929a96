"""A camera's pose from a ChArUco board: exact synthetic images (a homography of the printed
board through a known pinhole), the Kinect v2 mirrored case checked against the projection
code, and the errors a user meets."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from edge.errors import PreprocessError
from edge.preprocess.extrinsics import (
    BoardView,
    CharucoBoard,
    solve_extrinsics,
    with_world_from_camera,
)
from edge.preprocess.projection import project_to_color
from shared.calibration import Calibration

W, H = 640, 360
BOARD = CharucoBoard(7, 5, 0.06, 0.045)
PPSQ = 80  # printed pixels per square


def _calibration(**extra) -> Calibration:
    f = 500.0
    intr = {"fx": f, "fy": f, "cx": 322.0, "cy": 178.5}
    return Calibration.model_validate(
        {
            "id": "cam",
            "model": "pinhole",
            "color_size": {"width": W, "height": H},
            "color": intr,
            **extra,
        }
    )


def _look(position, target) -> np.ndarray:
    """optical_from_world: rows right, down, forward."""
    fwd = np.asarray(target, float) - position
    fwd /= np.linalg.norm(fwd)
    right = np.cross(fwd, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    r = np.stack([right, np.cross(fwd, right), fwd])
    m = np.eye(4)
    m[:3, :3], m[:3, 3] = r, -r @ position
    return m


def _board_pose(centre, tilt_deg: float) -> np.ndarray:
    """base_from_board: the board upright facing -y (toward a camera at -y), tilted about z."""
    a = np.radians(tilt_deg)
    x = np.array([np.cos(a), np.sin(a), 0.0])  # along the rows
    y = np.array([0.0, 0.0, -1.0])  # down the printed image
    z = np.cross(x, y)  # into the board: +y side
    m = np.eye(4)
    m[:3, :3] = np.stack([x, y, z], axis=1)
    w, h = BOARD.size_m
    m[:3, 3] = np.asarray(centre, float) - m[:3, :3] @ [w / 2, h / 2, 0.0]
    return m


def _render(optical_from_base: np.ndarray, base_from_board: np.ndarray, K: np.ndarray):
    """The printed board seen by an ideal pinhole: a homography of its image."""
    printed = BOARD.image(PPSQ)
    m = BOARD.square_m / PPSQ  # metres per printed pixel; pixel centres at (u + 0.5) m
    s = np.array([[m, 0, 0.5 * m], [0, m, 0.5 * m], [0, 0, 1.0]])
    t = optical_from_base @ base_from_board
    homography = K @ np.stack([t[:3, 0], t[:3, 1], t[:3, 3]], axis=1) @ s
    grey = cv2.warpPerspective(printed, homography, (W, H), flags=cv2.INTER_AREA, borderValue=110)
    return cv2.cvtColor(grey, cv2.COLOR_GRAY2RGB)


CAMERA = np.array([0.4, -2.2, 1.5])
OPTICAL_FROM_BASE = _look(CAMERA, (0.0, -0.6, 1.0))
POSES = [
    _board_pose((0.0, -0.9, 1.1), -15),
    _board_pose((0.5, -1.0, 0.9), 20),
    _board_pose((-0.3, -1.1, 1.3), 5),
]


def _angle_deg(a: np.ndarray, b: np.ndarray) -> float:
    r = a[:3, :3].T @ b[:3, :3]
    return float(np.degrees(np.arccos(np.clip((np.trace(r) - 1) / 2, -1, 1))))


def test_the_pose_of_a_camera_from_three_board_poses_is_within_a_few_millimetres() -> None:
    cal = _calibration()
    views = [BoardView(_render(OPTICAL_FROM_BASE, p, cal.color.matrix()), p) for p in POSES]
    world_from_base = np.eye(4)
    world_from_base[:3, 3] = (1.0, 2.0, 0.8)  # the world is not the robot base
    result = solve_extrinsics(views, BOARD, cal, world_from_base)
    truth = world_from_base @ np.linalg.inv(OPTICAL_FROM_BASE)
    assert min(result.corners) >= 12
    assert np.linalg.norm(result.world_from_camera[:3, 3] - truth[:3, 3]) < 5e-3
    assert _angle_deg(result.world_from_camera, truth) < 0.2
    assert result.rms_px < 0.5
    solved = with_world_from_camera(cal, result.world_from_camera)
    assert np.allclose(solved.world_from_camera_array(), truth, atol=5e-3)
    assert solved.color == cal.color and solved.id == cal.id


def test_a_mirrored_kinect_v2_image_gives_the_pose_the_projection_code_agrees_with() -> None:
    # Kinect v2 delivers mirrored colour images and joints in its own camera space; the
    # solved world_from_camera must make project_to_color land on the mirrored pixels.
    cal = _calibration()
    cal_k = _calibration(camera_axes="kinect_v2")
    cal_k = Calibration.model_validate(
        {
            **cal_k.model_dump(),
            "color": {**cal_k.color.model_dump(), "cx": W - 1 - 322.0},
        }
    )
    views = [
        BoardView(_render(OPTICAL_FROM_BASE, p, cal.color.matrix())[:, ::-1].copy(), p)
        for p in POSES
    ]
    result = solve_extrinsics(views, BOARD, cal_k)
    solved = with_world_from_camera(cal_k, result.world_from_camera)
    rng = np.random.default_rng(0)
    world = rng.uniform([-0.5, -1.2, 0.6], [0.5, -0.5, 1.6], (50, 3))
    joints = (world - solved.world_from_camera_array()[:3, 3]) @ solved.world_from_camera_array()[
        :3, :3
    ]
    pixels = project_to_color(joints, solved)
    optical = world @ OPTICAL_FROM_BASE[:3, :3].T + OPTICAL_FROM_BASE[:3, 3]
    expected = optical[:, :2] / optical[:, 2:] * 500.0 + [322.0, 178.5]
    expected[:, 0] = (W - 1) - expected[:, 0]
    assert np.abs(pixels - expected).max() < 0.5


def test_too_few_corners_says_what_it_found_and_what_it_needs() -> None:
    cal = _calibration()
    blank = np.full((H, W, 3), 120, np.uint8)
    with pytest.raises(
        PreprocessError, match=r"found 0 board corners in 1 images .* need at least"
    ):
        solve_extrinsics([BoardView(blank)], BOARD, cal)


def test_images_of_another_size_and_a_ppd_camera_are_refused() -> None:
    cal = _calibration()
    with pytest.raises(PreprocessError, match="expected 640x360"):
        solve_extrinsics([BoardView(np.zeros((100, 100, 3), np.uint8))], BOARD, cal)
    ppd = Calibration.model_validate(
        {
            "id": "k2",
            "model": "kinect_v2_ppd",
            "color_size": {"width": W, "height": H},
            "depth_size": {"width": 512, "height": 424},
            "depth": {"fx": 365.0, "fy": 365.0, "cx": 256.0, "cy": 212.0},
            "ppd": {
                "depth": [7.0, 7.0],
                "color": [22.0, 20.0],
                "depth_centre": [256.0, 212.0],
                "color_centre": [320.0, 180.0],
            },
        }
    )
    with pytest.raises(PreprocessError, match="need colour intrinsics"):
        solve_extrinsics([BoardView(np.zeros((H, W, 3), np.uint8))], BOARD, ppd)


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("7x5", "expected SXxSY"),
        ("2x5:0.06:0.045", "at least 3 x 3"),
        ("7x5:0.06:0.07", "marker side < square side"),
        ("7x5:0.06:0.045:DICT_NOPE", "unknown"),
    ],
)
def test_a_bad_board_spec_is_one_clear_error(text: str, message: str) -> None:
    with pytest.raises(PreprocessError, match=message):
        CharucoBoard.parse(text)


def test_the_board_spec_reads_back_what_it_says() -> None:
    assert CharucoBoard.parse("9x6:0.05:0.04:DICT_4X4_50") == CharucoBoard(
        9, 6, 0.05, 0.04, "DICT_4X4_50"
    )
    assert CharucoBoard.parse("7x5:0.06:0.045") == CharucoBoard()
