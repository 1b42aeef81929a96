"""``hrc calibrate``: measure a camera's calibration.

    hrc calibrate ntu FILE.skeleton [--fit-fraction F]
        fit P1 eq. (9) and P2 eq. (7)-(8) on an NTU RGB+D clip's 3D joints and their pixels,
        print the held-out pixel errors (docs/preprocessing.md)
    hrc calibrate extrinsics --camera CAL.json --board 7x5:0.08:0.06 --image IMG [--image IMG ...]
        --pose BASE_FROM_BOARD.json [--pose ...] [--world-from-base POSE.json] --out CAL.json
        the camera's world_from_camera from images of a ChArUco board at known poses in the
        robot base frame (docs/separation.md, "Calibrating a camera's pose")

Library: ``edge.preprocess.fitting`` (projections), ``edge.preprocess.extrinsics`` (the pose).
A pose file holds a 4x4 matrix as JSON (a list of 4 rows, or ``{"matrix": [...]}``).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("calibrate", help="measure a camera's calibration (projections, pose)")
    verbs = p.add_subparsers(dest="verb", required=True, metavar="VERB")
    ntu = verbs.add_parser(
        "ntu", help="fit the projections on an NTU .skeleton file and print the held-out errors"
    )
    ntu.add_argument("skeleton", type=Path, help="an NTU RGB+D .skeleton file")
    ntu.add_argument(
        "--fit-fraction", type=float, default=0.5, help="share of frames to fit on (default 0.5)"
    )
    ntu.set_defaults(func=_ntu)
    ext = verbs.add_parser(
        "extrinsics", help="a camera's world_from_camera from images of a ChArUco board"
    )
    ext.add_argument(
        "--camera",
        type=Path,
        required=True,
        metavar="CAL.json",
        help="the camera's calibration (its intrinsics; its pose is replaced)",
    )
    ext.add_argument(
        "--board",
        default="7x5:0.06:0.045",
        help="SXxSY:SQUARE_M:MARKER_M[:DICT] (default 7x5:0.06:0.045:DICT_5X5_100)",
    )
    ext.add_argument(
        "--image",
        type=Path,
        action="append",
        required=True,
        metavar="IMG",
        help="an image of the board (repeat for more views)",
    )
    ext.add_argument(
        "--pose",
        type=Path,
        action="append",
        required=True,
        metavar="POSE.json",
        help="the board's pose in the robot base frame (4x4): one for all images, or one each",
    )
    ext.add_argument(
        "--world-from-base",
        type=Path,
        metavar="POSE.json",
        help="the robot base in the world frame (default: the world is the robot base)",
    )
    ext.add_argument(
        "--out", type=Path, required=True, metavar="CAL.json", help="the calibration written"
    )
    ext.set_defaults(func=_extrinsics)


def _ntu(args: argparse.Namespace) -> int:
    from edge.preprocess.fitting import ntu_projection_report
    from edge.sources.ntu import read_ntu_skeleton

    frames = read_ntu_skeleton(args.skeleton)
    print(ntu_projection_report(frames, args.skeleton.name, fit_fraction=args.fit_fraction))
    return 0


def read_pose(path: Path):
    """A 4x4 pose from a JSON file (rows, or ``{"matrix": rows}``)."""
    import numpy as np

    from edge.errors import PreprocessError

    try:
        value = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise PreprocessError(f"{path}: cannot read a pose ({exc})") from None
    if isinstance(value, dict):
        value = value.get("matrix")
    try:
        m = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        m = np.zeros(0)
    if m.shape != (4, 4):
        raise PreprocessError(f"{path}: expected a 4x4 matrix, got {value!r:.80}")
    return m


def _extrinsics(args: argparse.Namespace) -> int:
    import cv2
    from pydantic import ValidationError

    from edge.errors import PreprocessError
    from edge.preprocess.extrinsics import (
        BoardView,
        CharucoBoard,
        solve_extrinsics,
        with_world_from_camera,
    )
    from shared.calibration import Calibration

    try:
        calibration = Calibration.model_validate_json(args.camera.read_text())
    except (OSError, ValidationError) as exc:
        raise PreprocessError(f"{args.camera}: not a camera calibration ({exc})") from None
    if len(args.pose) not in (1, len(args.image)):
        raise PreprocessError(
            f"--pose: give one for all images or one per image ({len(args.image)}), "
            f"got {len(args.pose)}"
        )
    poses = [read_pose(p) for p in args.pose]
    views = []
    for k, path in enumerate(args.image):
        bgr = cv2.imread(str(path), cv2.IMREAD_COLOR)
        if bgr is None:
            raise PreprocessError(f"{path}: not an image OpenCV can read")
        views.append(BoardView(cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB), poses[min(k, len(poses) - 1)]))
    world_from_base = read_pose(args.world_from_base) if args.world_from_base else None
    result = solve_extrinsics(views, CharucoBoard.parse(args.board), calibration, world_from_base)
    solved = with_world_from_camera(calibration, result.world_from_camera)
    args.out.write_text(solved.model_dump_json(indent=1) + "\n")
    print(f"hrc calibrate extrinsics: {result.summary()}; wrote {args.out}")
    return 0
