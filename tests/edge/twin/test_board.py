"""``hrc calibrate extrinsics`` on the twin's renders of a ChArUco board: the solved camera
pose against the twin's own camera (ground truth from the simulator), end to end through the
command line (``hrc twin board`` writes the images and poses a real cell would take)."""

from __future__ import annotations

import json

import numpy as np
import pytest

import edge.twin  # noqa: F401  (the headless GL default, before mujoco loads)
from edge.preprocess.extrinsics import BoardView, CharucoBoard, solve_extrinsics
from edge.twin.board import board_views, render_board, world_from_robot_base
from edge.twin.cameras import draw_rig
from edge.twin.scene import Layout
from hrc.cli import main
from shared.calibration import Calibration


def _angle_deg(a: np.ndarray, b: np.ndarray) -> float:
    r = a[:3, :3].T @ b[:3, :3]
    return float(np.degrees(np.arccos(np.clip((np.trace(r) - 1) / 2, -1, 1))))


@pytest.mark.parametrize("seed", [1])
def test_the_solved_pose_of_a_twin_camera_matches_the_simulators(seed: int) -> None:
    board = CharucoBoard()
    rng = np.random.default_rng(seed)
    (camera,) = draw_rig(rng, 1, centre=Layout.CENTRE, size=(640, 360))
    world_base = world_from_robot_base()
    poses = board_views(rng, camera, board.size_m, 5)
    views = [
        BoardView(render_board(board.image(), board.size_m, world_base @ p, [camera])[0], p)
        for p in poses
    ]
    truth = camera.calibration()
    result = solve_extrinsics(views, board, truth, world_base)
    assert sum(result.corners) >= 40
    assert np.linalg.norm(result.world_from_camera[:3, 3] - camera.position) < 5e-3
    assert _angle_deg(result.world_from_camera, truth.world_from_camera_array()) < 0.2


def test_twin_board_then_calibrate_extrinsics_writes_the_cameras_pose(tmp_path, capsys) -> None:
    out = tmp_path / "board"
    assert main(["twin", "board", "--out", str(out), "--views", "4", "--seed", "3"]) == 0
    images = sorted(out.glob("board*.png"))
    assert len(images) == 4
    argv = ["calibrate", "extrinsics", "--camera", str(out / "camera.json")]
    for k, image in enumerate(images):
        argv += ["--image", str(image), "--pose", str(out / f"pose{k}.json")]
    argv += [
        "--world-from-base",
        str(out / "world_from_base.json"),
        "--out",
        str(tmp_path / "c.json"),
    ]
    assert main(argv) == 0
    assert "reprojection rms" in capsys.readouterr().out
    solved = Calibration.model_validate_json((tmp_path / "c.json").read_text())
    truth = Calibration.model_validate_json((out / "truth.json").read_text())
    start = Calibration.model_validate_json((out / "camera.json").read_text())
    assert np.allclose(start.world_from_camera_array(), np.eye(4))
    assert solved.color == truth.color
    error = solved.world_from_camera_array()[:3, 3] - truth.world_from_camera_array()[:3, 3]
    assert np.linalg.norm(error) < 5e-3


def test_calibrate_extrinsics_with_a_bad_pose_file_is_one_line(tmp_path, capsys) -> None:
    (tmp_path / "cam.json").write_text(
        Calibration.model_validate(
            {
                "id": "c",
                "model": "pinhole",
                "color_size": {"width": 64, "height": 36},
                "color": {"fx": 50.0, "fy": 50.0, "cx": 32.0, "cy": 18.0},
            }
        ).model_dump_json()
    )
    (tmp_path / "pose.json").write_text(json.dumps([[1, 0, 0], [0, 1, 0]]))
    argv = [
        "calibrate",
        "extrinsics",
        "--camera",
        str(tmp_path / "cam.json"),
        "--image",
        str(tmp_path / "none.png"),
        "--pose",
        str(tmp_path / "pose.json"),
        "--out",
        str(tmp_path / "out.json"),
    ]
    assert main(argv) == 1
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "expected a 4x4 matrix" in err
