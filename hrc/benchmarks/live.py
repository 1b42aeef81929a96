"""``hrc bench live``: what the live view costs the pipeline, off, on, and on with a viewer.

The worker's tick on ``--cameras`` cameras of ``--size`` NTU frames (JPEG quality 90, the
clip's own frames when ``../shared/data`` is there), the frames going through the real
ingest (``Ingest.on_frame`` on encoded wire frames, ``take_due``) into the real predictor,
in three conditions:

- ``off``: no capture (the default of ``hrc edge``);
- ``on``: ``hrc edge --live`` with nobody looking: the capture records references;
- ``viewer``: as ``on``, and a viewer thread in the same process doing what one open page
  does, every ``--refresh`` seconds: the state, then the frame, crop, strip and safety
  pictures of every camera (decoded, drawn and encoded when new).

Phases of ``--ticks`` ticks run in the order off, on, viewer, viewer, on, off, repeated
``--rounds`` times, so the box's drift shows as spread between phases of one condition.
Printed per condition: the tick's median, p90 (nearest rank,
``hrc.benchmarks.common.percentile``) and mean (pooled over its phases), the
process's CPU time per tick (every thread: the viewer's work shows here, not in the tick),
the ratio to ``off``, and the viewer's own cost per refresh.

The report carries the machine and its load average (``"machine"``, a line of the table).
Run it on a quiet machine; numbers from a shared box are indicative only.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import statistics
import threading
import time
from pathlib import Path

from edge.images import encode_rgb
from edge.metrics import EdgeMetrics
from edge.pipeline.ingest import Ingest
from edge.pipeline.live import LiveCapture
from edge.pipeline.predictor import Predictor
from edge.sampler import history_needed
from edge.service.live import LiveImages, LiveState
from hrc.benchmarks import common
from hrc.benchmarks.edge import bench_body, scene_frames
from shared.keys import camera_frame_key
from shared.wire import Frame, encode_frame

__all__ = ["main", "run_live_bench"]

CONDITIONS = ("off", "on", "viewer")
_ORDER = ("off", "on", "viewer", "viewer", "on", "off")


class _Viewer:
    """One open page, in a thread: the state and every camera's pictures every ``period``."""

    def __init__(self, state: LiveState, images: LiveImages, period: float) -> None:
        self.state, self.images, self.period = state, images, period
        self.refreshes: list[float] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="bench-viewer", daemon=True)

    def __enter__(self) -> _Viewer:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join(10)

    def _run(self) -> None:
        while not self._stop.is_set():
            started = time.perf_counter()
            for camera in self.state.state()["cameras"]:
                cell, name = camera["cell"], camera["camera"]
                if camera["frame"] is not None:
                    self.images.picture("frame", cell, name, camera["frame"]["seq"])
                if camera["tick"] is not None:
                    for kind in ("crop", "strip", "safety"):
                        self.images.picture(kind, cell, name, camera["tick"]["tick"])
            spent = time.perf_counter() - started
            self.refreshes.append(spent)
            self._stop.wait(max(0.0, self.period - spent))


def run_live_bench(
    models,
    *,
    cameras: int = 3,
    size: tuple[int, int] = (1920, 1080),
    ticks: int = 10,
    rounds: int = 2,
    refresh_s: float = 0.5,
) -> dict:
    """Tick times per condition (see the module doc); ``models`` a loaded ``ModelSet``."""
    width, height = size
    n, ns = models.shapes.fusion.frames, models.shapes.fusion.skeleton_frames
    metrics = EdgeMetrics()
    capture = LiveCapture()
    ingest = Ingest(
        metrics=metrics,
        contact=None,
        cells=["*"],
        rgb_history=history_needed(n),
        skeleton_history=history_needed(ns),
        stride=n,
        max_cameras=cameras,
    )
    images = LiveImages(ingest, capture, metrics)
    state = LiveState(ingest, capture, None, images, edge_id="bench")
    predictor = Predictor(models, contact=None, metrics=metrics, edge_id="bench", boot=1)
    pictures = [encode_rgb(f, quality=90) for f in scene_frames(width, height)]
    keys = [camera_frame_key("bench", f"cam-{c}") for c in range(cameras)]
    seq = 0

    def tick() -> float:
        nonlocal seq
        # One stride of new frames per camera, through the real ingest, stamped with this
        # clock (the ingest drops frames far from it).
        for _ in range(n):
            for key in keys:
                frame = Frame(
                    seq,
                    time.time(),
                    pictures[seq % len(pictures)],
                    (bench_body(seq, width, height),),
                )
                ingest.on_frame(key, encode_frame(frame))
            seq += 1
        requests = ingest.take_due()
        started = time.perf_counter()
        predictor.run(requests)
        return time.perf_counter() - started

    predictor.live = capture
    for _ in range(3):  # fill the histories and the caches
        tick()
    phases: list[dict] = []
    for _ in range(rounds):
        for condition in _ORDER:
            predictor.live = None if condition == "off" else capture
            times = []
            viewer = _Viewer(state, images, refresh_s) if condition == "viewer" else None
            wall_cpu = time.process_time()
            wall = time.perf_counter()
            with viewer if viewer is not None else contextlib.nullcontext():
                for _ in range(ticks):
                    times.append(tick())
            phases.append(
                {
                    "condition": condition,
                    "ticks": times,
                    # every thread of the process over the phase, per tick (feeding included)
                    "cpu_per_tick": (time.process_time() - wall_cpu) / ticks,
                    "seconds": time.perf_counter() - wall,
                    "refreshes": [] if viewer is None else viewer.refreshes,
                }
            )
    result = _summary(phases, cameras=cameras, size=size, refresh_s=refresh_s)
    made, mean_ms = {}, {}
    for kind in ("frame", "crop", "strip", "safety"):
        sample = metrics.registry.get_sample_value
        count = sample("hrc_edge_live_render_seconds_count", {"kind": kind}) or 0
        made[kind] = int(count)
        total = sample("hrc_edge_live_render_seconds_sum", {"kind": kind}) or 0.0
        mean_ms[kind] = round(1000 * total / count, 2) if count else None
    result["pictures_made"], result["picture_mean_ms"] = made, mean_ms
    return result


def _ms(values: list[float], q: float | None = None) -> float:
    """Milliseconds: the ``q`` percentile of ``values`` (seconds), their mean without ``q``."""
    if not values:
        return float("nan")
    if q is None:
        return 1000 * statistics.mean(values)
    return 1000 * common.percentile(values, q)


def _summary(phases: list[dict], *, cameras: int, size: tuple[int, int], refresh_s: float) -> dict:
    pooled = {}
    for condition in CONDITIONS:
        mine = [p for p in phases if p["condition"] == condition]
        ticks = [t for p in mine for t in p["ticks"]]
        refreshes = [r for p in mine for r in p["refreshes"]]
        pooled[condition] = {
            "median_ms": _ms(ticks, 0.5),
            "p90_ms": _ms(ticks, 0.9),
            "mean_ms": _ms(ticks),
            "cpu_ms_per_tick": 1000 * statistics.mean(p["cpu_per_tick"] for p in mine),
            "phase_medians_ms": [round(_ms(p["ticks"], 0.5), 2) for p in mine],
            "refreshes": len(refreshes),
            "refresh_median_ms": _ms(refreshes, 0.5) if refreshes else None,
        }
    base = pooled["off"]
    for condition in CONDITIONS:
        pooled[condition]["median_ratio"] = pooled[condition]["median_ms"] / base["median_ms"]
        pooled[condition]["cpu_ratio"] = (
            pooled[condition]["cpu_ms_per_tick"] / base["cpu_ms_per_tick"]
        )
    return {
        "cameras": cameras,
        "size": list(size),
        "refresh_s": refresh_s,
        "phases": [
            {
                "condition": p["condition"],
                "ticks": len(p["ticks"]),
                "median_ms": round(_ms(p["ticks"], 0.5), 2),
            }
            for p in phases
        ],
        "conditions": pooled,
    }


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="hrc bench live", description=__doc__.split("\n\n")[0])
    p.add_argument("--models", type=Path, default=Path("var/demo/models"))
    p.add_argument("--cameras", type=int, default=3)
    p.add_argument("--size", default="1920x1080", help="frame size WxH (NTU: 1920x1080)")
    p.add_argument("--ticks", type=int, default=10, help="ticks per phase")
    p.add_argument("--rounds", type=int, default=2, help="rounds of off on viewer viewer on off")
    p.add_argument("--refresh", type=float, default=0.5, help="the viewer's period (s)")
    p.add_argument("--threads", type=int, default=2, help="intra-op threads of the backend")
    p.add_argument("--json", action="store_true")
    return p


def main(argv: list[str]) -> int:
    from edge.inference.models import ModelSet

    args = _parser().parse_args(argv)
    width, height = (int(v) for v in args.size.lower().split("x"))
    # Timing only: random weights cost what trained ones do, so untrained models are allowed.
    models = ModelSet.load(
        args.models, threads=args.threads, contact_threads=1, require_trained=False
    )
    result = run_live_bench(
        models,
        cameras=args.cameras,
        size=(width, height),
        ticks=args.ticks,
        rounds=args.rounds,
        refresh_s=args.refresh,
    )
    result["models"] = models.describe()
    result["machine"] = common.machine()
    if args.json:
        print(json.dumps(result, indent=2))
        return 0
    print(
        f"hrc bench live: {args.cameras} camera(s) {width}x{height}, models "
        + ", ".join(f"{k}={v}" for k, v in result["models"].items())
        + f"; {args.ticks} ticks per phase, {args.rounds} x (off on viewer viewer on off); "
        f"viewer every {args.refresh} s"
    )
    made = ", ".join(
        f"{n} {kind} ({result['picture_mean_ms'][kind]} ms each)"
        for kind, n in result["pictures_made"].items()
    )
    print(common.machine_line(result["machine"]))
    print(f"the viewer had these pictures made (decode, draw, encode): {made}")
    print(
        "phase medians (ms): "
        + "  ".join(f"{p['condition']} {p['median_ms']:.1f}" for p in result["phases"])
    )
    header = (
        f"{'condition':9} {'median ms':>10} {'p90 ms':>8} {'mean ms':>8} {'x off':>6} "
        f"{'cpu ms/tick':>12} {'x off':>6} {'viewer refresh ms':>18}"
    )
    print(header)
    print("-" * len(header))
    for condition, c in result["conditions"].items():
        refresh = (
            "-"
            if c["refresh_median_ms"] is None
            else (f"{c['refresh_median_ms']:.1f} ({c['refreshes']})")
        )
        print(
            f"{condition:9} {c['median_ms']:10.2f} {c['p90_ms']:8.2f} {c['mean_ms']:8.2f} "
            f"{c['median_ratio']:6.3f} {c['cpu_ms_per_tick']:12.2f} {c['cpu_ratio']:6.3f} "
            f"{refresh:>18}"
        )
    return 0
