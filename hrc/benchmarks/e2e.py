"""``hrc bench e2e``: videos per second end to end, with real processes on loopback.

Per run (every ``--cameras`` x every ``--rate``): ``hrc cloud`` (SQLite in a temporary
folder), ``hrc edge`` with the chosen models and backend, the cameras (the synthetic cell's
K cameras and robot at 30 fps, 640x360 JPEG, rendered ahead and looped by
``hrc.benchmarks.e2e_cameras``; ``--source ntu``: the real NTU clip through ``hrc sim ntu`` as
one camera, 1920x1080, decoded and re-encoded live, beside K-1 synthetic ones;
``--recording FILE``: a twin recording through ``hrc sim replay``), and a robot client
long-polling the cell
(``hrc.benchmarks.e2e_robot``, its own process). After ``--warmup`` seconds it measures for
``--duration`` seconds; then it stops them, reads what the cloud stored and what the robot
received, and times the same models, backend and batch alone (model-only).

- One video = one clip judged: one prediction of one camera tick (P1 counts videos so).
- ``vps``: predictions that reached the cloud per second in the window.
- ``model_only_vps``: B / (fusion + safety median ms per call at batch B = cameras), the
  same model files, backend and threads, this run, on the box with the others stopped.
- ``latency_ms``: capture of a tick's newest frame -> the robot client holding an
  instruction resting on it (or on a newer prediction of that camera), p50/p99.
- ``cpu``: percent of one core per process over the window; ``rss_mb``: the edge's RSS.
- ``load``: the 1-minute load average ``before`` the run and ``after`` its window, ``own``
  the cores the run's processes kept busy over the window, ``cores`` the box's; ``verdict``
  ``pass`` / ``fail`` against the rate's goal (``hrc.benchmarks.e2e_report``) and
  ``verdict_reason`` the goal with the numbers, or ``verdict`` null and the reason when the
  box was loaded (other work above the cores + 1).
- ``drops``: the edge's drop counters by reason from the window's start to the end of the
  run (warm-up excluded; ``ticks_skipped``: coalesced ticks, expected at ``--rate max``),
  and over the whole run the frames the sources published that the edge never received nor
  counted as dropped (``lost_on_wire``).
- Rate ``30``: cameras at 30 fps, a tick every ``stride`` frames (the fusion model's N).
  Rate ``max``: cameras at 30 fps and stride 1, so every camera is due at every frame and
  the edge judges videos as fast as it takes them (the sources' cost stays that of 30 fps).

``--json`` prints ``{"machine", "load_after", "runs": [...], "detail": [...]}``: ``machine``
(``hrc.benchmarks.common.machine()``, the load before the runs), ``runs`` one row per run,
``detail`` the same runs' other figures (capture -> cloud, worst-case reaction time, offered
rate, the sources' real rate). docs/performance.md says what each number means.

- ``--pipeline-depth 0,1``: each run once per depth, one after the other (0: the edge's
  serial worker; 1: prepare and inference overlapped, ``edge.service.runtime``).

    hrc bench e2e --models DIR [--cameras 1,2,4,8] [--rate 30,max] [--pipeline-depth 0,1]
                  [--duration 20] [--json]
"""

from __future__ import annotations

import argparse
import bisect
import json
import math
import os
import re
import secrets
import socket
import subprocess
import sys
import tempfile
import time
import urllib.request
from dataclasses import dataclass
from pathlib import Path

from hrc.benchmarks import common
from hrc.benchmarks import e2e_latency as latency
from hrc.benchmarks.e2e_report import budget, plot, table, verdict

__all__ = ["main", "run_once"]

FPS = 30.0


@dataclass
class Options:
    models: Path
    backend: str = "onnxruntime"
    precision: str = "fp32"
    ov_hint: str = "fp32"
    threads: int = 2
    duration: float = 20.0
    warmup: float = 8.0
    source: str = "synthetic"
    recording: Path | None = None
    size: str = "640x360"
    model_repeat: int = 10
    keep: Path | None = None
    cell: str = "bench-cell"
    pipeline_depth: int = 1
    #: ``hrc bench reaction``: the synthetic cameras record every capture time, and after
    #: the window the cell goes silent ``darks`` times for ``dark_for`` s every ``dark_every`` s
    times: bool = False
    darks: int = 0
    dark_every: float = 6.5
    dark_for: float = 3.5


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


#: Seconds after the window before the first silence (the window's last ticks reach the robot).
_DARK_MARGIN = 3.0


def _sources(
    opts: Options, cameras: int, endpoint: str, seconds: float, tmp: Path
) -> list[list[str]]:
    hrc = [sys.executable, "-m", "hrc", "sim"]
    common = ["--zenoh-connect", endpoint, "--realtime", "--wait-subscribers", "10"]
    if opts.recording is not None:
        return [[*hrc, "replay", str(opts.recording), "--loop", *common]]
    synthetic = cameras
    argv = []
    if opts.source == "ntu":
        from edge.sources.recordings import NTU_SKELETON, recordings_dir

        ntu = recordings_dir() / NTU_SKELETON
        argv.append(
            [
                *hrc,
                "ntu",
                str(ntu),
                "--cell",
                opts.cell,
                "--camera",
                "ntu",
                "--loop",
                "--count",
                str(int(seconds * FPS)),
                *common,
            ]
        )
        synthetic -= 1
    argv.append(
        [
            sys.executable,
            "-m",
            "hrc.benchmarks.e2e_cameras",
            "--cell",
            opts.cell,
            "--cameras",
            str(synthetic),
            "--size",
            opts.size,
            "--duration",
            f"{seconds:.1f}",
            "--zenoh-connect",
            endpoint,
        ]
    )
    if opts.times:
        argv[-1] += ["--times-out", str(tmp / "times.json")]
    if opts.darks:
        after = opts.warmup + opts.duration + _DARK_MARGIN
        argv[-1] += [
            "--darks",
            str(opts.darks),
            "--dark-after",
            f"{after:.2f}",
            "--dark-every",
            str(opts.dark_every),
            "--dark-for",
            str(opts.dark_for),
        ]
    return argv


#: Counters that are drops (or coalesced work) by reason; and the edge's own timers.
_DROPS = ("ticks_skipped_total", "tick_errors_total", "frames_received_total")
_TIMERS = (
    "preprocess_seconds_sum",
    "inference_seconds_sum",
    "tick_seconds_sum",
    "uplink_post_seconds_sum",
    "pipeline_blocked_seconds_total",
)


def _scrape(url: str) -> dict[str, float]:
    """The edge's drop counters by reason (``frames_dropped:bad_image``) and its timers'
    sums (``timer:inference:fusion``), summed over cameras."""
    from prometheus_client.parser import text_string_to_metric_families

    text = urllib.request.urlopen(url + "/metrics", timeout=10).read().decode()
    out: dict[str, float] = {}
    for family in text_string_to_metric_families(text):
        for s in family.samples:
            name = s.name.removeprefix("hrc_edge_")
            if name.endswith("_dropped_total") or name in _DROPS:
                key = name.removesuffix("_total")
                if "reason" in s.labels:
                    key += f":{s.labels['reason']}"
            elif name in _TIMERS:
                key = "timer:" + name.removesuffix("_sum").removesuffix("_total")
                key = key.removesuffix("_seconds")
                if "model" in s.labels:
                    key += f":{s.labels['model']}"
            else:
                continue
            out[key] = out.get(key, 0.0) + s.value
    return out


def _stored(db: Path) -> tuple[list[latency.Seen], int]:
    """(the predictions the cloud stored, how many said safety ``fail``)."""
    from sqlalchemy import create_engine, select

    from cloud.store import aware, predictions

    engine = create_engine(f"sqlite:///{db}")
    c = predictions.c
    with engine.connect() as conn:
        rows = conn.execute(select(c.id, c.camera_id, c.captured_at, c.received_at, c.body))
        seen, fails = [], 0
        for pid, camera, captured, received, body in rows:
            seen.append(
                latency.Seen(pid, camera, aware(captured).timestamp(), aware(received).timestamp())
            )
            fails += (json.loads(body).get("safety") or {}).get("label") == "fail"
    engine.dispose()
    return seen, fails


def _receipts(path: Path) -> list[latency.Receipt]:
    out = []
    for line in path.read_text().splitlines():
        r = json.loads(line)
        if not r["local"]:
            out.append(latency.Receipt(r["t"], r["cameras"]))
    return out


def model_only(models, batch: int, repeat: int) -> tuple[float, dict[str, float]]:
    """(videos/s of fusion + safety alone at ``batch``, their median ms per call)."""
    from hrc.benchmarks.edge import bench_models

    timed = bench_models(models, batch, repeat)
    ms = {m: timed[f"{m} batch {batch}"]["median_ms"] for m in ("fusion", "safety")}
    return batch / (sum(ms.values()) / 1000), ms


def run_once(opts: Options, models, cameras: int, rate: str) -> tuple[dict, dict]:
    """One run: (its row, its detail)."""
    from edge.processes import Child

    stride = 1 if rate == "max" else models.shapes.fusion.frames
    load_before = common.loadavg()[0]
    token = secrets.token_urlsafe(24)
    with tempfile.TemporaryDirectory(prefix="hrc-e2e-") as tmp_name:
        tmp = Path(tmp_name)
        env = common.cloud_env(tmp, token, HRC_CLOUD_TOKEN=token, PYTHONUNBUFFERED="1")
        endpoint = f"tcp/127.0.0.1:{_free_port()}"
        children: dict[str, Child] = {}
        sources: list[Child] = []
        try:
            cloud = children["cloud"] = Child(
                "cloud", [sys.executable, "-m", "hrc", "cloud", "--port", "0"], tmp, env
            )
            url = cloud.wait_for("HRC_CLOUD_URL", 60)
            edge = children["edge"] = Child(
                "edge",
                common.edge_command(
                    opts.models,
                    url,
                    endpoint,
                    tmp / "spool",
                    "--stride",
                    str(stride),
                    "--backend",
                    opts.backend,
                    "--precision",
                    opts.precision,
                    "--ov-hint",
                    opts.ov_hint,
                    "--ort-threads",
                    str(opts.threads),
                    "--pipeline-depth",
                    str(opts.pipeline_depth),
                    "--allow-untrained",  # latency does not depend on the weights' values
                ),
                tmp,
                env,
            )
            edge_http = edge.wait_for("HRC_EDGE_HTTP", 120)
            robot = children["robot"] = Child(
                "robot",
                [
                    sys.executable,
                    "-m",
                    "hrc.benchmarks.e2e_robot",
                    "--cloud-url",
                    url,
                    "--cell",
                    opts.cell,
                    "--out",
                    str(tmp / "robot.jsonl"),
                ],
                tmp,
                env,
            )
            robot.wait_for("HRC_ROBOT_READY", 60)
            seconds = opts.warmup + opts.duration + 2.0
            if opts.darks:
                seconds += _DARK_MARGIN + opts.darks * opts.dark_every
            for i, argv in enumerate(_sources(opts, cameras, endpoint, seconds, tmp)):
                sources.append(Child(f"source-{i}", argv, tmp, env))
            for s in sources:
                if "hrc.benchmarks.e2e_cameras" in s.proc.args:
                    s.wait_for("HRC_CAMERAS_READY", 120)  # rendered; the clock starts now
            started = time.monotonic()
            time.sleep(opts.warmup)
            procs = {name: [c.proc.pid] for name, c in children.items()}
            procs["sources"] = [s.proc.pid for s in sources]
            procs["bench"] = [os.getpid()]
            clock = common.CpuClock(procs)
            before = _scrape(edge_http)
            t0 = time.time()
            time.sleep(opts.duration)
            cpu = clock.percent()
            load_after = common.loadavg()[0]  # while the run's own processes still run
            t1 = time.time()
            at_t1 = _scrape(edge_http)
            rss, peak = common.memory_mb(edge.proc.pid)
            for s in sources:  # they end by themselves (--duration / --count); a replay not
                try:
                    grace = 0.0 if opts.recording is not None else 10.0
                    s.proc.wait(max(0.1, started + seconds + grace - time.monotonic()))
                except subprocess.TimeoutExpired:
                    s.stop()
            source_wall = time.monotonic() - started
            time.sleep(1.5)  # the last ticks reach the cloud and the robot
            drops = _scrape(edge_http)
            published = sum(_published(s) for s in sources)
        finally:
            for child in [*sources, *reversed(children.values())]:
                child.stop()
            if opts.keep is not None:
                _keep(tmp, opts.keep / f"c{cameras}-{rate}")
        seen, fails = _stored(tmp / "bench.db")
        receipts = _receipts(tmp / "robot.jsonl")
        stops = _stops(tmp / "robot.jsonl")
        times = json.loads((tmp / "times.json").read_text()) if opts.times else None
    received = drops.pop("frames_received", 0.0)
    dropped_in_run = _frame_drops(drops)  # the whole run's, like published and received
    drops = {k: v - before.get(k, 0.0) for k, v in drops.items()}
    timers = {k: v - before.get(k, 0.0) for k, v in at_t1.items() if k.startswith("timer:")}
    drops = {k: v for k, v in drops.items() if not k.startswith("timer:")}
    if published:
        drops["lost_on_wire"] = max(0.0, published - received - dropped_in_run)
    window = [p for p in seen if t0 <= p.received <= t1]
    measured = [p for p in seen if t0 <= p.captured <= t1]
    robot_at = latency.at_robot(seen, receipts)
    to_robot = [robot_at[p.id] - p.captured for p in measured if p.id in robot_at]
    reaction = latency.reaction_times(
        [p for p in seen if p.captured >= t0 - 2.0 and p.captured <= t1], robot_at, 1 / FPS
    )
    vps = len(window) / (t1 - t0)
    if opts.recording is not None:  # the recording's cameras, whatever --cameras said
        cameras = len({p.camera for p in seen}) or cameras
    mo_vps, model_ms = model_only(models, cameras, opts.model_repeat)
    end_to_end = common.summary_ms(to_robot)
    row = {
        "cameras": cameras,
        "rate": rate,
        "pipeline_depth": opts.pipeline_depth,
        "models": describe_models(models),
        "backend": models.fusion.backend,
        "vps": round(vps, 2),
        "model_only_vps": round(mo_vps, 2),
        "ratio": round(vps / mo_vps, 3) if mo_vps else math.nan,
        "latency_ms": {"p50": end_to_end["p50"], "p99": end_to_end["p99"]},
        "cpu": cpu,
        "rss_mb": round(rss, 1),
        "drops": {k: int(v) for k, v in sorted(drops.items()) if v},
        "load": {
            "before": load_before,
            "after": load_after,
            "own": round(sum(cpu.values()) / 100, 2),  # cores the run's processes kept busy
            "cores": common.cores(),
        },
    }
    frames = published or 0
    detail = {
        "stride": stride,
        "offered_vps": round(cameras * FPS / stride, 2),
        "window_s": round(t1 - t0, 2),
        "predictions": len(window),
        "fail_predictions": fails,
        "capture_to_cloud_ms": common.summary_ms([p.received - p.captured for p in measured]),
        "capture_to_robot_ms": end_to_end,
        "not_at_robot": len(measured) - len(to_robot),
        "reaction_ms": common.summary_ms(reaction),
        "model_ms": {k: round(v, 2) for k, v in model_ms.items()},
        "edge_peak_rss_mb": round(peak, 1),
        "per_video_ms": budget(cpu, timers, len(window), t1 - t0),
        "source_frames_per_camera_s": round(frames / cameras / source_wall, 1) if frames else None,
    }
    if times is not None:
        detail.update(_reaction(times, seen, robot_at, stops, t0, t1, opts))
    row["verdict"], row["verdict_reason"] = verdict(row, detail)
    return row, detail


def _reaction(times, seen, robot_at, stops, t0: float, t1: float, opts: Options) -> dict:
    """``hrc bench reaction``'s figures: every frame's reaction in the window, and the stop
    after each silence (perception loss) the cell had after it."""
    every, uncovered = latency.frame_reactions(times["frames"], seen, robot_at, t0, t1)
    out: dict = {
        "frames": len(every) + uncovered,
        "frames_not_at_robot": uncovered,
        "frame_reaction_ms": common.summary_ms(every),
    }
    if opts.darks:
        published = [
            t for ts in (*times["frames"].values(), *times["telemetry"].values()) for t in ts
        ]
        gaps = [g for g in latency.silences(published, opts.dark_for / 2) if g[0] > t1]
        stale = [s for s in stops if s.reason == "stale"]
        got = latency.stop_reactions(gaps, stale)
        held = [r for r in got if r is not None]
        # from the newest frame the cloud had judged (an edge that dies or stalls while its
        # cameras still run: the danger may be in any frame after it)
        ticked = sorted(p.captured for p in seen)
        from_tick = []
        for (last, _), r in zip(gaps, got, strict=True):
            i = bisect.bisect_right(ticked, last)
            if r is not None and i:
                from_tick.append(r[1].t - ticked[i - 1])
        out["loss_stop"] = {
            "silences": len(gaps),
            "stopped": len(held),
            "by_client": sum(stop.local for _, stop in held),
            "reaction_ms": common.summary_ms([dt for dt, _ in held]),
            "from_last_tick_ms": common.summary_ms(from_tick),
        }
    return out


def _stops(path: Path) -> list[latency.Stop]:
    """Every stop the robot client held, the ones it made itself included."""
    out = []
    for line in path.read_text().splitlines():
        r = json.loads(line)
        if r["command"] == "stop":
            out.append(latency.Stop(r["t"], r["reason"], r["local"]))
    return out


def _frame_drops(drops: dict[str, float]) -> float:
    return sum(v for k, v in drops.items() if k.startswith("frames_dropped"))


def _published(source) -> int:
    """Frames a finished source said it published (0 when it did not say)."""
    for line in source.log_path.read_text(errors="replace").splitlines()[::-1]:
        said = re.match(r"hrc (?:sim \w+|bench cameras): (\d+) frames,", line)
        if said:
            return int(said[1])
    return 0


def _keep(tmp: Path, dest: Path) -> None:
    import shutil

    dest.mkdir(parents=True, exist_ok=True)
    for log in tmp.glob("*.log"):
        shutil.copy(log, dest / log.name)


def describe_models(models) -> str:
    """E.g. ``fusion tiny, safety tiny, contact tiny (int8)``, or ``(fp32, untrained:
    fusion, safety)`` for random weights (the run is then a latency figure only)."""
    parts = [
        f"{m.name} {m.manifest.variant}" for m in (models.fusion, models.safety, models.contact)
    ]
    untrained = f", untrained: {', '.join(models.untrained)}" if models.untrained else ""
    return ", ".join(parts) + f" ({models.fusion.manifest.precision}{untrained})"


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="hrc bench e2e", description=__doc__.split("\n\n")[0])
    p.add_argument("--models", type=Path, default=Path("var/demo/models"))
    p.add_argument("--cameras", default="1,2,4,8", help="comma list")
    p.add_argument("--rate", default="30,max", help="comma list of 30 and/or max")
    p.add_argument("--duration", type=float, default=20.0, help="seconds measured per run")
    p.add_argument("--warmup", type=float, default=8.0, help="seconds before measuring")
    p.add_argument("--backend", choices=["onnxruntime", "openvino"], default="onnxruntime")
    p.add_argument("--precision", choices=["fp32", "int8"], default="fp32")
    p.add_argument("--ov-hint", choices=["fp32", "bf16"], default="fp32")
    p.add_argument("--threads", type=int, default=2, help="the edge's intra-op threads")
    p.add_argument(
        "--pipeline-depth", default="1", help="comma list of pipeline depths (0: serial), e.g. 0,1"
    )
    p.add_argument(
        "--source",
        choices=["synthetic", "ntu"],
        default="synthetic",
        help="ntu: the NTU clip is one of the cameras",
    )
    p.add_argument("--recording", type=Path, help="a twin recording (MCAP) instead")
    p.add_argument(
        "--cell",
        default=None,
        help="the cell the robot polls (default: the recording's, else bench-cell)",
    )
    p.add_argument("--size", default="640x360", help="synthetic cameras' JPEG size")
    p.add_argument("--model-repeat", type=int, default=10, help="model-only calls timed")
    p.add_argument("--keep-logs", type=Path, help="copy each run's process logs here")
    p.add_argument("--plot", type=Path, help="also write vps against cameras as a PNG here")
    p.add_argument("--json", action="store_true")
    return p


def main(argv: list[str]) -> int:
    from edge.errors import EdgeError
    from edge.inference.models import ModelSet

    args = _parser().parse_args(argv)
    cameras = [int(c) for c in args.cameras.split(",") if c.strip()]
    rates = [r.strip() for r in args.rate.split(",") if r.strip()]
    try:
        depths = [int(d) for d in args.pipeline_depth.split(",") if d.strip()]
    except ValueError:
        depths = []
    if not cameras or min(cameras) < 1 or set(rates) - {"30", "max"} or not rates:
        print("hrc bench e2e: --cameras must be >= 1, --rate 30 and/or max", file=sys.stderr)
        return 2
    if not depths or min(depths) < 0:
        print("hrc bench e2e: --pipeline-depth must be integers >= 0", file=sys.stderr)
        return 2
    cell = args.cell or Options.cell
    if args.recording is not None:
        # The recording fixes the cameras (one run, whatever --cameras said) and the cell the
        # robot must poll: polling another cell saw no prediction at all (not_at_robot = all).
        from edge.twin.recording import RecordingReader

        try:
            with RecordingReader(args.recording) as reader:
                cell = args.cell or reader.cell
        except (EdgeError, OSError, KeyError, ValueError) as exc:
            print(f"hrc bench e2e: {args.recording}: not a twin recording: {exc}", file=sys.stderr)
            return 2
        cameras = cameras[:1]
    opts = Options(
        models=args.models,
        backend=args.backend,
        precision=args.precision,
        ov_hint=args.ov_hint,
        threads=args.threads,
        duration=args.duration,
        warmup=args.warmup,
        source=args.source,
        recording=args.recording,
        size=args.size,
        model_repeat=args.model_repeat,
        keep=args.keep_logs,
        cell=cell,
    )
    machine = common.machine()  # the load before the runs; "load_after" the load after them
    try:
        models = ModelSet.load(
            args.models,
            threads=args.threads,
            precision=args.precision,
            backend=args.backend,
            ov_hint=args.ov_hint,
            require_trained=False,
        )
        runs, details = [], []
        for k in cameras:
            for rate in rates:
                for depth in depths:  # side by side, so a comparison sees the same load
                    opts.pipeline_depth = depth
                    row, detail = run_once(opts, models, k, rate)
                    runs.append(row)
                    details.append(detail)
                if not args.json:
                    print(table([row], [detail]).splitlines()[-1], file=sys.stderr, flush=True)
    except EdgeError as exc:
        print(f"hrc bench e2e: {exc}", file=sys.stderr)
        return 1
    if args.plot is not None:
        plot(runs, args.plot)
    if args.json:
        report = {
            "machine": machine,
            "load_after": common.loadavg(),
            "runs": runs,
            "detail": details,
        }
        print(json.dumps(report, indent=2))
    else:
        print(
            f"hrc bench e2e: {args.duration:.0f} s per run, "
            f"{runs[0]['models']} on {runs[0]['backend']}; every process on this machine"
        )
        print(f"{common.machine_line(machine)}; load after {common.loadavg()}")
        print(table(runs, details))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
