"""``hrc sim``: publish a recording, a device or a synthetic cell on zenoh (docs/sources.md).

    hrc sim ntu SKELETON [--video AVI] --cell C --camera K [--zenoh-connect EP] [--max-rate]
    hrc sim kinect CSV --cell C --camera K ...
    hrc sim synthetic [--cameras N] [--robot R] [--seed S] [--duration S]
                      [--black-after S [--black-camera ID ...]] --cell C --camera K ...
    hrc sim azure [--device I] --cell C --camera K ...
    hrc sim replay FILE.mcap [--realtime | --max-rate] [--loop]   (a twin recording, docs/twin.md)
    hrc sim robot-calibration FILE --cell C [--robot R] [--every S]  (a robot's base pose)

zenoh options (``hrc.commands.zenoh_options``, the same as ``hrc edge``'s) also come from
``HRC_ZENOH_MODE/CONNECT/LISTEN/CONFIG``; a flag wins.
"""

from __future__ import annotations

import argparse
import math
import re
import threading

from hrc.commands.zenoh_options import add_zenoh_options, zenoh_options


def _size(text: str) -> tuple[int, int]:
    match = re.fullmatch(r"(\d+)x(\d+)", text)
    if not match:
        raise argparse.ArgumentTypeError(f"expected WIDTHxHEIGHT such as 960x540, got {text!r}")
    return int(match[1]), int(match[2])


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument("--cell", required=True, help="cell id (key hrc/{cell}/...)")
    p.add_argument("--camera", required=True, help="camera id (several: ID-0, ID-1, ...)")
    _publishing(p)
    p.add_argument("--size", type=_size, metavar="WxH", help="published image size")
    p.add_argument("--calibration", metavar="JSON", help="publish this calibration file")


def _publishing(p: argparse.ArgumentParser) -> None:
    add_zenoh_options(p)
    pace = p.add_mutually_exclusive_group()
    pace.add_argument(
        "--realtime",
        dest="realtime",
        action="store_true",
        default=True,
        help="publish at the recording's own rate (default)",
    )
    pace.add_argument(
        "--max-rate", dest="realtime", action="store_false", help="publish as fast as possible"
    )
    p.add_argument("--loop", action="store_true", help="start again at the end")
    p.add_argument("--count", type=int, metavar="N", help="stop after N frames")
    p.add_argument(
        "--wait-subscribers",
        type=float,
        default=0.0,
        metavar="S",
        help="wait up to S seconds for subscribers before the first frame",
    )
    p.add_argument(
        "--block-frames",
        action="store_true",
        help="never drop frames on a congested link (zenoh BLOCK)",
    )


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("sim", help="publish camera/robot streams (replay, device, synthetic)")
    kinds = p.add_subparsers(dest="source", required=True, metavar="SOURCE")
    ntu = kinds.add_parser("ntu", help="NTU RGB+D .skeleton (+ _rgb.avi) replay")
    ntu.add_argument("path", metavar="SKELETON", help="an NTU RGB+D .skeleton file")
    ntu.add_argument("--video", metavar="AVI", help="default: <name>_rgb.avi beside SKELETON")
    kinect = kinds.add_parser("kinect", help="Kinect v2 CSV replay (skeleton only)")
    kinect.add_argument("path", metavar="CSV", help="a Kinect v2 skeleton CSV")
    synthetic = kinds.add_parser("synthetic", help="seeded synthetic cell (cameras + robot)")
    synthetic.add_argument(
        "--cameras", type=int, default=1, metavar="N", help="cameras of the cell (default 1)"
    )
    synthetic.add_argument("--robot", metavar="R", help="robot id; telemetry only when given")
    synthetic.add_argument(
        "--seed", type=int, default=0, help="the cell's motion and noise (default 0)"
    )
    synthetic.add_argument("--duration", type=float, metavar="S", help="default: endless")
    synthetic.add_argument("--depth", action="store_true", help="also publish depth images")
    synthetic.add_argument(
        "--black-after",
        type=float,
        metavar="S",
        help="from S seconds of the stream on, cameras send black frames with nobody tracked "
        "(a failed camera)",
    )
    synthetic.add_argument(
        "--black-camera",
        action="append",
        default=[],
        metavar="ID",
        help="with --black-after: only this camera (repeatable; default every camera)",
    )
    azure = kinds.add_parser("azure", help="live Azure Kinect (needs hrc[kinect])")
    azure.add_argument("--device", type=int, default=0, help="device index (default 0)")
    for q in (ntu, kinect, synthetic, azure):
        _common(q)
        q.set_defaults(func=_run)
    replay = kinds.add_parser("replay", help="a twin recording (MCAP; needs hrc[twin])")
    replay.add_argument("path", metavar="FILE", help="an MCAP recording of hrc twin record")
    _publishing(replay)
    replay.set_defaults(func=_run, cell=None, camera=None, size=None, calibration=None)
    robot = kinds.add_parser(
        "robot-calibration",
        help="a robot's world_from_robot_base from a JSON/YAML file, every second",
    )
    robot.add_argument("path", metavar="FILE", help="a RobotCalibration (JSON or YAML)")
    robot.add_argument("--cell", required=True, help="cell id")
    robot.add_argument("--robot", metavar="R", help="must be the file's robot_id")
    robot.add_argument("--every", type=float, default=1.0, metavar="S", help="seconds (1)")
    robot.add_argument("--times", type=int, metavar="N", help="publish N times, then stop")
    add_zenoh_options(robot)
    robot.set_defaults(func=_run_robot_calibration)


def _zenoh_settings(args: argparse.Namespace):
    """The zenoh flags over ``HRC_ZENOH_*`` (``edge.zenoh_config.ZenohSettings``)."""
    from edge.zenoh_config import zenoh_settings

    return zenoh_settings(**{k.removeprefix("zenoh_"): v for k, v in zenoh_options(args).items()})


def _run_robot_calibration(args: argparse.Namespace) -> int:
    from edge.sources.robot_calibration import RobotCalibrationSource
    from edge.sources.runner import run_source

    settings = _zenoh_settings(args)
    source = RobotCalibrationSource(
        args.path, cell=args.cell, robot=args.robot, every_s=args.every, times=args.times
    )
    print(f"hrc sim robot-calibration: {source.key} every {args.every:g} s", flush=True)
    # the source schedules every repetition itself: nothing is latched on top
    stats = run_source(source, settings, calibration_every_s=math.inf)
    print(f"hrc sim robot-calibration: {stats.calibrations} calibrations put")
    return 0


def _run(args: argparse.Namespace) -> int:
    from edge.sources.runner import build_source, load_calibration, run_source

    settings = _zenoh_settings(args)
    source = build_source(
        args.source,
        cell=args.cell,
        camera=args.camera,
        path=getattr(args, "path", None),
        video=getattr(args, "video", None),
        size=args.size,
        calibration=load_calibration(args.calibration) if args.calibration else None,
        cameras=getattr(args, "cameras", 1),
        robot=getattr(args, "robot", None),
        seed=getattr(args, "seed", 0),
        duration_s=getattr(args, "duration", None),
        depth=getattr(args, "depth", False),
        device_id=getattr(args, "device", 0),
        black_after_s=getattr(args, "black_after", None),
        black_cameras=tuple(getattr(args, "black_camera", ())),
    )
    stop = threading.Event()
    replaying = args.source == "replay"
    if replaying and getattr(source, "records", None):  # labels, an incident's outputs
        print(f"hrc sim replay: not published (recorded only): {', '.join(source.records)}")

    def started(t0: float) -> None:
        # For a parent that follows the replay (hrc demo shows the recording's labels at
        # the replayed time): position in the source = (now - T0) mod PERIOD.
        print(f"HRC_SIM_T0={t0:.6f}", flush=True)
        if math.isfinite(source.period):
            print(f"HRC_SIM_PERIOD={source.period:.6f}", flush=True)

    try:
        stats = run_source(
            source,
            settings,
            realtime=args.realtime,
            loop=args.loop,
            count=args.count,
            wait_subscribers_s=args.wait_subscribers,
            block_frames=args.block_frames,
            stop=stop,
            # a recording carries its calibrations every second already
            calibration_every_s=math.inf if replaying else 1.0,
            on_start=started,
        )
    except KeyboardInterrupt:
        stop.set()
        raise
    print(
        f"hrc sim {args.source}: {stats.frames} frames, {stats.joint_samples} telemetry samples "
        f"in {stats.joint_batches} batches, {stats.calibrations} calibrations, "
        f"{stats.bytes / 1e6:.1f} MB, {stats.passes} pass(es)"
    )
    return 0
