"""``hrc twin``: the digital-twin cell (docs/twin.md).

    hrc twin record --seed S --duration SECONDS --cameras K
        --scenario production|safety|contact|daily|mixed --out FILE.mcap
        [--width W --height H] [--view V] [--start T] [--fps F] [--no-depth]
        [--joint-noise M] [--dropout P]
    hrc twin info FILE.mcap
    hrc twin board --out DIR [--seed S] [--views N] [--board SPEC] [--width W --height H]
    hrc twin dataset --out DIR --subjects 0-39 --views 0-7 [--shard i/n] [--held-out]
        [--width W --height H] [--scale X]

Arguments are checked by the library (``TwinError``), so a bad one is one line and exit 1.
Seeds >= 90000 are held-out evaluation seeds: ``dataset`` refuses them without --held-out.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("twin", help="the digital-twin cell: record, inspect, build datasets")
    verbs = p.add_subparsers(dest="verb", required=True, metavar="VERB")
    rec = verbs.add_parser("record", help="simulate one seed and write an MCAP recording")
    rec.add_argument(
        "--seed",
        type=int,
        required=True,
        help="the subject, scene and behaviours (and the camera rig unless --view)",
    )
    rec.add_argument(
        "--duration", type=float, default=20.0, metavar="SECONDS", help="simulated (default 20)"
    )
    rec.add_argument("--cameras", type=int, default=2, metavar="K", help="0..4")
    rec.add_argument(
        "--scenario", default="mixed", help="production, safety, contact, daily or mixed"
    )
    rec.add_argument("--out", required=True, metavar="FILE.mcap", help="the recording written")
    rec.add_argument("--width", type=int, default=640, help="image width (default 640)")
    rec.add_argument("--height", type=int, default=360, help="image height (default 360)")
    rec.add_argument("--view", type=int, help="camera rig id (default: the seed)")
    rec.add_argument("--start", type=float, default=0.0, help="epoch of the first message")
    rec.add_argument(
        "--fps", type=float, default=30.0, help="camera frames per second (default 30)"
    )
    rec.add_argument("--no-depth", dest="depth", action="store_false", help="RGB only")
    rec.add_argument(
        "--joint-noise",
        type=float,
        default=0.0,
        metavar="M",
        help="Kinect-like joint noise, metres (std)",
    )
    rec.add_argument(
        "--dropout",
        type=float,
        default=0.0,
        metavar="P",
        help="per-frame chance the tracker loses the body a while",
    )
    rec.add_argument(
        "--script",
        default="",
        metavar="B1,B2,...",
        help="behaviours to play first (docs/twin.md lists them)",
    )
    rec.set_defaults(func=_record)
    info = verbs.add_parser("info", help="channels, label counts, subjects, cameras")
    info.add_argument("path", metavar="FILE", help="an MCAP recording")
    info.add_argument("--json", action="store_true", help="print JSON")
    info.set_defaults(func=_info)
    ds = verbs.add_parser("dataset", help="write (a shard of) a training dataset")
    ds.add_argument("--out", required=True, metavar="DIR", help="dataset directory (index, shards)")
    ds.add_argument("--subjects", required=True, help="subject seeds, e.g. 0-39")
    ds.add_argument("--views", required=True, help="camera rig ids, e.g. 0-7")
    ds.add_argument(
        "--shard", default="0/1", metavar="i/n", help="write the i-th of n parts (default 0/1: all)"
    )
    ds.add_argument("--held-out", action="store_true", help="an evaluation set (seeds >= 90000)")
    ds.add_argument("--width", type=int, default=640, help="image width (default 640)")
    ds.add_argument("--height", type=int, default=360, help="image height (default 360)")
    ds.add_argument("--scale", type=float, default=1.0, help="scale every duration (timing runs)")
    ds.add_argument(
        "--scenarios",
        default=None,
        metavar="S,S",
        help="only these scenarios of the plan (e.g. safety), each on its usual view",
    )
    ds.set_defaults(func=_dataset)
    board = verbs.add_parser(
        "board", help="renders of a ChArUco board at known poses (for hrc calibrate extrinsics)"
    )
    board.add_argument(
        "--out", required=True, type=Path, metavar="DIR", help="images and their true poses"
    )
    board.add_argument("--seed", type=int, default=0, help="the camera rig and board poses")
    board.add_argument("--views", type=int, default=4, help="board poses (images), 1..32")
    board.add_argument("--board", default="7x5:0.06:0.045", help="SXxSY:SQUARE_M:MARKER_M[:DICT]")
    board.add_argument("--width", type=int, default=640, help="image width (default 640)")
    board.add_argument("--height", type=int, default=360, help="image height (default 360)")
    board.set_defaults(func=_board)


def _record(args: argparse.Namespace) -> int:
    from edge.twin.run import TwinConfig, record

    config = TwinConfig(
        seed=args.seed,
        duration=args.duration,
        cameras=args.cameras,
        scenario=args.scenario,
        width=args.width,
        height=args.height,
        view=args.view,
        start=args.start,
        fps=args.fps,
        depth=args.depth,
        joint_noise=args.joint_noise,
        dropout=args.dropout,
        script=tuple(name for name in args.script.split(",") if name),
    )
    result = record(config, args.out, argv=sys.argv[1:])
    print(
        f"hrc twin record: {result.path}: subject {result.subject}, {result.frames} frames, "
        f"{result.batches} telemetry batches, {len(result.contacts)} contacts, "
        f"{result.bytes / 1e6:.1f} MB of messages"
    )
    return 0


def _info(args: argparse.Namespace) -> int:
    import json

    from edge.twin.info import describe, summarise

    summary = summarise(args.path)
    print(json.dumps(summary, indent=1) if args.json else describe(summary))
    return 0


def _dataset(args: argparse.Namespace) -> int:
    from edge.twin.dataset import parse_range, parse_shard, plan, write_dataset

    entries = plan(
        parse_range(args.subjects, "subjects"),
        parse_range(args.views, "views"),
        held_out=args.held_out,
        size=(args.width, args.height),
        scale=args.scale,
        scenarios=tuple(s for s in args.scenarios.split(",") if s) if args.scenarios else None,
    )
    index = write_dataset(
        args.out, entries, shard=parse_shard(args.shard), progress=lambda line: print(line)
    )
    print(
        f"hrc twin dataset: {len(index['recordings'])}/{len(entries)} recordings in "
        f"{args.out} ({'complete' if index['complete'] else 'other shards pending'})"
    )
    return 0


def _board(args: argparse.Namespace) -> int:
    import json

    import cv2
    import numpy as np

    from edge.errors import TwinError
    from edge.preprocess.extrinsics import CharucoBoard
    from edge.twin.board import board_views, render_board, world_from_robot_base
    from edge.twin.cameras import draw_rig
    from edge.twin.scene import Layout

    if not 1 <= args.views <= 32:
        raise TwinError(f"--views: expected 1..32, got {args.views}")
    board = CharucoBoard.parse(args.board)
    rng = np.random.default_rng(args.seed)
    (camera,) = draw_rig(rng, 1, centre=Layout.CENTRE, size=(args.width, args.height))
    world_base = world_from_robot_base()
    poses = board_views(rng, camera, board.size_m, args.views)
    images = [
        render_board(board.image(), board.size_m, world_base @ pose, [camera])[0] for pose in poses
    ]
    args.out.mkdir(parents=True, exist_ok=True)
    truth = camera.calibration()
    # what a camera node knows before its pose is measured: its intrinsics, identity pose
    intrinsics = type(truth).model_validate({**truth.model_dump(), "world_from_camera": np.eye(4)})
    (args.out / "camera.json").write_text(intrinsics.model_dump_json(indent=1) + "\n")
    (args.out / "truth.json").write_text(truth.model_dump_json(indent=1) + "\n")
    (args.out / "world_from_base.json").write_text(json.dumps(world_base.tolist()) + "\n")
    for k, (pose, image) in enumerate(zip(poses, images, strict=True)):
        (args.out / f"pose{k}.json").write_text(json.dumps(pose.tolist()) + "\n")
        cv2.imwrite(str(args.out / f"board{k}.png"), image[:, :, ::-1])
    print(f"hrc twin board: {args.views} images of a {args.board} board in {args.out}")
    return 0
