"""The benchmark's cameras: the synthetic cell (``edge.sources.synthetic``), rendered ahead of
time and looped, so publishing costs almost nothing at run time.

Rendering and JPEG-encoding a 640x360 frame costs a few ms; K cameras at 30 fps rendered live
take most of a core on a 2-core box, and a source that falls behind stamps its frames with
the times they were due, so the benchmark would blame the edge for the source's lag. Here
``--loop-s`` seconds of every camera and of the robot's telemetry are rendered first (then
``HRC_CAMERAS_READY=1`` is printed), and the loop is published in real time: frames and
telemetry carry the wall-clock time they go out, as a camera stamps its exposure, with
sequence numbers that keep increasing over the passes.

For ``hrc bench reaction``: ``--times-out FILE`` writes, at the end, every capture time it
published, as JSON ``{"frames": {camera: [t, ...]}, "telemetry": {robot: [newest t of each
batch, ...]}}``; ``--dark-after S --darks N --dark-every P --dark-for D`` make the whole cell
(every camera and the robot) go silent for D seconds, N times, every P seconds from S
seconds after the start: a perception loss.

For ``hrc bench reaction --guard``: ``--robot-calibration`` also publishes the robot's
calibration (``hrc/{cell}/robot/{robot}/calibration``, a Panda standing where the images draw
the robot, ``ROBOT_BASE``), at the start and every second like the cameras', so the edge's
separation monitor measures distances instead of saying ``no_robot_calibration``.

    python -m hrc.benchmarks.e2e_cameras --cell C --cameras K --zenoh-connect EP --duration S
"""

from __future__ import annotations

import argparse
import json
import sys
import threading
from collections.abc import Iterator
from pathlib import Path

from edge.sources.publish import Scheduled, Source

__all__ = ["ROBOT_BASE", "Dark", "Prerendered", "WithRobotCalibration", "main", "robot_calibration"]

#: Where the synthetic cell's robot stands (world metres): its drawn base box, 0.45 m high, at
#: ``STATIONS[0] + ROBOT_OFFSET`` (``edge.sources.synthetic``); the arm's base on top of it.
ROBOT_BASE = (1.2, 0.8, 0.45)


class Prerendered:
    """The first ``seconds`` of ``source``'s schedule, held in memory; a ``Source`` whose
    period is ``seconds``, so a looping publish repeats it seamlessly."""

    def __init__(self, source: Source, seconds: float) -> None:
        self.period = float(seconds)
        self._keys = source.keys()
        self._items: list[Scheduled] = []
        for item in source.schedule():
            if item.at >= seconds:
                break
            self._items.append(item)

    def keys(self) -> list[str]:
        return self._keys

    def schedule(self) -> Iterator[Scheduled]:
        return iter(self._items)


class Dark:
    """``source`` with silent spans: nothing due in ``[after + i * every, ... + length)``
    (stream seconds from the first pass's start, ``i < count``) is published. Each
    ``schedule()`` call is the next pass (``publish`` calls it once per pass)."""

    def __init__(self, source, after: float, every: float, length: float, count: int) -> None:
        self.period = source.period
        self._source = source
        self._spans = [(after + i * every, after + i * every + length) for i in range(count)]
        self._passes = 0

    def keys(self) -> list[str]:
        return self._source.keys()

    def schedule(self) -> Iterator[Scheduled]:
        offset = self._passes * self.period
        self._passes += 1
        for item in self._source.schedule():
            at = offset + item.at
            if not any(start <= at < end for start, end in self._spans):
                yield item


class WithRobotCalibration:
    """``source`` and, at its start, the robot calibration ``calibration`` on ``key`` (the
    publisher re-sends it every ``calibration_every_s`` like the cameras')."""

    def __init__(self, source: Source, key: str, calibration) -> None:
        self.period = source.period
        self._source, self._key, self._calibration = source, key, calibration

    def keys(self) -> list[str]:
        return [self._key, *self._source.keys()]

    def schedule(self) -> Iterator[Scheduled]:
        yield Scheduled(0.0, self._key, self._calibration)
        yield from self._source.schedule()


def robot_calibration(robot: str):
    """The synthetic cell's Panda at ``ROBOT_BASE``, axes as the world's."""
    from shared.calibration import RobotCalibration

    x, y, z = ROBOT_BASE
    pose = [[1.0, 0.0, 0.0, x], [0.0, 1.0, 0.0, y], [0.0, 0.0, 1.0, z], [0.0, 0.0, 0.0, 1.0]]
    return RobotCalibration(
        robot_id=robot,
        model="panda",
        world_from_robot_base=pose,
        calibration_id="bench-synthetic-panda",
    )


def main(argv: list[str]) -> int:
    from edge.sources.runner import run_source
    from edge.sources.synthetic import SyntheticCell, camera_ids
    from edge.zenoh_config import zenoh_settings
    from shared.keys import camera_frame_key, robot_calibration_key

    p = argparse.ArgumentParser(prog="python -m hrc.benchmarks.e2e_cameras")
    p.add_argument("--cell", required=True)
    p.add_argument("--cameras", type=int, default=1)
    p.add_argument("--robot", default="panda")
    p.add_argument("--size", default="640x360", help="WxH")
    p.add_argument("--loop-s", type=float, default=4.0, help="seconds rendered and looped")
    p.add_argument("--duration", type=float, required=True, help="seconds to publish")
    p.add_argument("--zenoh-connect", action="append", required=True, metavar="EP")
    p.add_argument("--times-out", type=Path, help="write the capture times published here")
    p.add_argument("--dark-after", type=float, default=0.0, help="first silence (s)")
    p.add_argument("--darks", type=int, default=0, help="how many silences")
    p.add_argument("--dark-every", type=float, default=5.0, help="seconds between silences")
    p.add_argument("--dark-for", type=float, default=3.0, help="seconds each silence lasts")
    p.add_argument(
        "--robot-calibration",
        action="store_true",
        help="also publish the robot's calibration (ROBOT_BASE)",
    )
    args = p.parse_args(argv)
    width, height = (int(v) for v in args.size.lower().split("x"))
    ids = camera_ids("cam", args.cameras) if args.cameras else []
    cell = SyntheticCell(
        cell=args.cell, cameras=ids, robot=args.robot, duration_s=None, size=(width, height)
    )
    source = cell
    if args.robot_calibration:
        key = robot_calibration_key(args.cell, args.robot)
        source = WithRobotCalibration(cell, key, robot_calibration(args.robot))
    source = Prerendered(source, args.loop_s)
    if args.darks:
        source = Dark(source, args.dark_after, args.dark_every, args.dark_for, args.darks)
    names = {camera_frame_key(args.cell, c): ("frames", c) for c in ids}
    if cell.joints_key is not None:
        names[cell.joints_key] = ("telemetry", args.robot)
    times: dict[str, dict[str, list[float]]] = {"frames": {}, "telemetry": {}}

    def record(key: str, message) -> None:
        if key in names:
            kind, name = names[key]
            t = message.t if kind == "frames" else float(message.t[-1])
            times[kind].setdefault(name, []).append(float(t))

    print("HRC_CAMERAS_READY=1", flush=True)
    stop = threading.Event()
    timer = threading.Timer(args.duration, stop.set)
    timer.start()
    try:
        stats = run_source(
            source,
            zenoh_settings(connect=args.zenoh_connect),
            realtime=True,
            loop=True,
            count=None,
            wait_subscribers_s=10.0,
            block_frames=False,
            stop=stop,
            calibration_every_s=1.0,
            on_put=record if args.times_out else None,
        )
    finally:
        timer.cancel()
        if args.times_out:
            args.times_out.write_text(json.dumps(times))
    print(
        f"hrc bench cameras: {stats.frames} frames, {stats.joint_samples} telemetry samples, "
        f"{stats.passes} pass(es)",
        flush=True,
    )
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
