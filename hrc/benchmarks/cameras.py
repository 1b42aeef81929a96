"""The benchmark's cameras: the synthetic cell (``edge.sources.synthetic``), rendered ahead of
time and looped, so publishing costs almost nothing at run time.

Rendering and JPEG-encoding a 640x360 frame costs a few ms; K cameras at 30 fps rendered live
take most of a core on a 2-core box, and a source that falls behind stamps its frames with
the times they were due, so the benchmark would blame the edge for the source's lag. Here
``--loop-s`` seconds of every camera and of the robot's telemetry are rendered first (then
``HRC_CAMERAS_READY=1`` is printed), and the loop is published in real time: frames and
telemetry carry the wall-clock time they go out, as a camera stamps its exposure, with
sequence numbers that keep increasing over the passes.

    python -m hrc.benchmarks.cameras --cell C --cameras K --zenoh-connect EP --duration S
"""

from __future__ import annotations

import argparse
import sys
import threading
from collections.abc import Iterator

from edge.sources.publish import Scheduled, Source

__all__ = ["Prerendered", "main"]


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


def main(argv: list[str]) -> int:
    from edge.sources.runner import run_source
    from edge.sources.synthetic import SyntheticCell, camera_ids
    from edge.zenoh_config import zenoh_settings

    p = argparse.ArgumentParser(prog="python -m hrc.benchmarks.cameras")
    p.add_argument("--cell", required=True)
    p.add_argument("--cameras", type=int, default=1)
    p.add_argument("--robot", default="panda")
    p.add_argument("--size", default="640x360", help="WxH")
    p.add_argument("--loop-s", type=float, default=4.0, help="seconds rendered and looped")
    p.add_argument("--duration", type=float, required=True, help="seconds to publish")
    p.add_argument("--zenoh-connect", action="append", required=True, metavar="EP")
    args = p.parse_args(argv)
    width, height = (int(v) for v in args.size.lower().split("x"))
    ids = camera_ids("cam", args.cameras) if args.cameras else []
    cell = SyntheticCell(
        cell=args.cell, cameras=ids, robot=args.robot, duration_s=None, size=(width, height)
    )
    source = Prerendered(cell, args.loop_s)
    print("HRC_CAMERAS_READY=1", flush=True)
    stop = threading.Event()
    timer = threading.Timer(args.duration, stop.set)
    timer.start()
    try:
        stats = run_source(source, zenoh_settings(connect=args.zenoh_connect), realtime=True,
                           loop=True, count=None, wait_subscribers_s=10.0, block_frames=False,
                           stop=stop, calibration_every_s=1.0)  # fmt: skip
    finally:
        timer.cancel()
    print(f"hrc bench cameras: {stats.frames} frames, {stats.joint_samples} telemetry samples, "
          f"{stats.passes} pass(es)", flush=True)  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
