"""``hrc bench reaction``: the worst-case reaction time a safety engineer can use, measured.

The same processes as ``hrc bench e2e`` at rate 30 (synthetic cameras at 30 fps, a tick
every ``stride`` frames, the edge, the real cloud, a robot client long-polling), per
``--cameras``:

- ``frame_reaction_ms``: for EVERY frame a camera published in the window (not only the
  frames a tick sampled), from its capture to the robot client holding an instruction
  resting on a prediction of that camera whose newest frame is that frame or a later one:
  the wait for the next tick (stride), inference, uplink, decision and long-poll. The
  pipeline's part, the same whatever the weights (the model's own detection delay, how many
  ticks a model needs to recognise a danger, is a property of the model and adds to it).
- ``loss_stop``: after the window the whole cell (every camera and the robot's telemetry)
  goes silent ``--darks`` times: a perception loss, the product's model-independent route
  to a stop (``cloud/decide/decision.py``: no observation for ``stale_after`` -> stop, reason
  ``stale``; the robot client also stops by itself when its instruction's deadline passes).
  From the last capture before each silence (a danger that begins right after it is seen by
  nothing) to the robot client holding that stop, the client's own stop or the cloud's,
  whichever came first (``reaction_ms``); and from the newest capture the cloud had
  judged before it (``from_last_tick_ms``: an edge that dies or stalls leaves the cloud with
  that one, and a danger may begin right after it).

The machine (``hrc.benchmarks.common.machine()``) and the load average before and after are
printed: the numbers depend on the box's load.

``--guard``: the guard channel's reaction instead (``hrc.benchmarks.reaction_guard``): every
frame's capture -> the edge's separation verdict at a ``shared.guard.GuardClient`` in a robot
process, with the cloud running, with it killed, and the stop after the edge is killed.

    hrc bench reaction --models DIR [--cameras 1,2,4] [--duration 20] [--darks 8] [--json]
    hrc bench reaction --guard --models DIR [--cameras 4] [--size 640x360] [--duration 25]
                       [--kills 3] [--json]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from hrc.benchmarks import common
from hrc.benchmarks.e2e import Options, describe_models, run_once

__all__ = ["main", "table"]


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="hrc bench reaction", description=__doc__.split("\n\n")[0])
    p.add_argument("--models", type=Path, default=Path("var/demo/models"))
    p.add_argument("--cameras", default="1,2,4", help="comma list")
    p.add_argument("--duration", type=float, default=20.0, help="seconds measured per run")
    p.add_argument("--warmup", type=float, default=8.0, help="seconds before measuring")
    p.add_argument("--darks", type=int, default=8, help="perception losses per run (0: none)")
    p.add_argument(
        "--dark-for",
        type=float,
        default=3.5,
        help="seconds each loss lasts (> the cloud's stale_after, 2 s)",
    )
    p.add_argument("--dark-every", type=float, default=6.5, help="seconds between losses")
    p.add_argument("--threads", type=int, default=2, help="the edge's intra-op threads")
    p.add_argument("--model-repeat", type=int, default=10, help="model-only calls timed")
    p.add_argument(
        "--guard",
        action="store_true",
        help="the guard channel's reaction (capture -> GuardClient), not the cloud's",
    )
    p.add_argument("--size", default="640x360", help="--guard: the cameras' JPEG size")
    p.add_argument("--kills", type=int, default=3, help="--guard: edge kills (and restarts)")
    p.add_argument("--json", action="store_true")
    return p


def main(argv: list[str]) -> int:
    from edge.errors import EdgeError
    from edge.inference.models import ModelSet

    args = _parser().parse_args(argv)
    if args.guard:
        return _guard(args)
    cameras = [int(c) for c in args.cameras.split(",") if c.strip()]
    if not cameras or min(cameras) < 1 or args.darks < 0:
        print("hrc bench reaction: --cameras must be >= 1, --darks >= 0", file=sys.stderr)
        return 2
    if args.darks and args.dark_every <= args.dark_for:
        print("hrc bench reaction: --dark-every must exceed --dark-for", file=sys.stderr)
        return 2
    opts = Options(
        models=args.models,
        threads=args.threads,
        duration=args.duration,
        warmup=args.warmup,
        model_repeat=args.model_repeat,
        times=True,
        darks=args.darks,
        dark_every=args.dark_every,
        dark_for=args.dark_for,
    )
    machine = common.machine()
    load_before = machine["load"]
    try:
        models = ModelSet.load(args.models, threads=args.threads, require_trained=False)
        runs = []
        for k in cameras:
            row, detail = run_once(opts, models, k, "30")
            runs.append(_run(row, detail))
            if not args.json:
                print(table(runs[-1:]).splitlines()[-1], file=sys.stderr, flush=True)
    except EdgeError as exc:
        print(f"hrc bench reaction: {exc}", file=sys.stderr)
        return 1
    report = {
        "models": describe_models(models),
        "machine": machine,
        "loadavg_before": load_before,
        "loadavg_after": common.loadavg(),
        "fps": 30,
        "runs": runs,
    }
    if args.json:
        print(json.dumps(report, indent=2))
    else:
        print(
            f"hrc bench reaction: load average {load_before} before, "
            f"{report['loadavg_after']} after; {report['models']}; 30 fps, "
            f"{args.duration:.0f} s per run"
        )
        print(common.machine_line(machine))
        print(table(runs))
    return 0


def _guard(args: argparse.Namespace) -> int:
    from edge.errors import EdgeError
    from edge.inference.models import ModelSet
    from hrc.benchmarks import reaction_guard as guard

    cameras = [int(c) for c in args.cameras.split(",") if c.strip()]
    if args.cameras == _parser().get_default("cameras"):
        cameras = [4]
    if len(cameras) != 1 or cameras[0] < 1 or args.kills < 1:
        print("hrc bench reaction --guard: one --cameras count >= 1, --kills >= 1", file=sys.stderr)
        return 2
    opts = guard.GuardOptions(
        models=args.models,
        cameras=cameras[0],
        size=args.size,
        duration=args.duration,
        warmup=args.warmup,
        kills=args.kills,
        threads=args.threads,
    )
    machine = common.machine()
    try:
        models = ModelSet.load(args.models, threads=args.threads, require_trained=False)
        described = describe_models(models)
        del models  # the edge loads its own; this process only names them
        result = guard.run(opts)
    except (EdgeError, RuntimeError) as exc:
        print(f"hrc bench reaction --guard: {exc}", file=sys.stderr)
        return 1
    report = {
        "target": "reaction --guard",
        "models": described,
        "machine": machine,
        "loadavg_before": machine["load"],
        "loadavg_after": common.loadavg(),
        "clock": "one machine: capture (cameras) and arrival (robot) on the same wall clock",
        **result,
    }
    if args.json:
        print(json.dumps(report, indent=2, allow_nan=False))
    else:
        print(
            f"hrc bench reaction --guard: load average {machine['load']} before, "
            f"{report['loadavg_after']} after; {described}; {opts.cameras} cameras "
            f"{opts.size} at 30 fps, {args.duration:.0f} s per row, {args.kills} kills"
        )
        print(common.machine_line(machine))
        print(guard.table(result["rows"]))
    return 0


def _run(row: dict, detail: dict) -> dict:
    return {
        "cameras": row["cameras"],
        "stride": detail["stride"],
        "vps": row["vps"],
        "frames": detail["frames"],
        "frames_not_at_robot": detail["frames_not_at_robot"],
        "frame_reaction_ms": detail["frame_reaction_ms"],
        "tick_latency_ms": detail["capture_to_robot_ms"],
        "loss_stop": detail.get("loss_stop"),
        "drops": row["drops"],
        "cpu": row["cpu"],
    }


def table(runs: list[dict]) -> str:
    head = (
        f"{'cams':>4} {'stride':>6} {'frames':>6} {'f p50':>6} {'f p99':>6} "
        f"{'f max':>6} {'losses':>6} {'stops':>5} {'s p50':>6} {'s p99':>6} "
        f"{'s max':>6} {'t max':>6}  drops"
    )
    lines = [head, "-" * len(head)]
    for r in runs:
        f = r["frame_reaction_ms"]
        loss = r["loss_stop"] or {"silences": 0, "stopped": 0, "reaction_ms": {}}
        s = {k: loss["reaction_ms"].get(k, float("nan")) for k in ("p50", "p99", "max")}
        tick_max = loss.get("from_last_tick_ms", {}).get("max", float("nan"))
        drops = " ".join(f"{k}={v}" for k, v in r["drops"].items()) or "none"
        lines.append(
            f"{r['cameras']:>4} {r['stride']:>6} {r['frames']:>6} {f['p50']:>6.0f} "
            f"{f['p99']:>6.0f} {f['max']:>6.0f} {loss['silences']:>6} {loss['stopped']:>5} "
            f"{s['p50']:>6.0f} {s['p99']:>6.0f} {s['max']:>6.0f} {tick_max:>6.0f}  {drops}"
        )
    return "\n".join(lines)


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
