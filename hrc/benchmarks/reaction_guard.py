"""``hrc bench reaction --guard``: every frame's capture -> the guard's verdict on it at a robot.

The guard channel (``hrc/{cell}/guard``, docs/wire.md) is the edge's separation verdict,
computed from skeletons and telemetry only. Here it is timed with real processes on loopback,
as ``hrc bench reaction`` times the cloud's route: ``hrc cloud``, ``hrc edge`` (the models
given, as a deployment loads them; the guard does not use them), the synthetic cameras at 30
fps with their calibrations, bodies and the robot's telemetry (``hrc.benchmarks.e2e_cameras``,
with ``--robot-calibration``: the robot's calibration too, so the monitor measures distances),
and a robot process following the guard with ``shared.guard.GuardClient``
(``hrc.benchmarks.reaction_guard_robot``). Three rows, one after the other in one run:

- ``cloud_running``: for every frame the cameras published in the window, from its capture
  time to the robot's client accepting the first guard message resting on that frame or a
  later capture (``captured_at >= t``: the message's ``captured_at`` is the newest fresh
  frame its verdict rests on). ``drops``: frames whose own capture time no accepted message
  carried (coalesced by the guard thread when it is behind, lost on the wire, or judged
  together with another camera's newer frame); a later message covers them and their time
  counts until it, as ``hrc bench reaction`` counts frames the edge dropped.
  ``not_at_robot``: frames no message covered at all.
- ``cloud_killed``: the same after the cloud is killed (SIGKILL): the guard must not care.
- ``edge_killed``: the edge killed (SIGKILL) ``--kills`` times, restarted in between: from
  the kill to the robot's control loop (polling ``current()`` every 1 ms) holding the
  client's own stop (``guard_stale``: nothing fresh within ``valid_for_s``); the goal is
  ``valid_for_s`` + 50 ms. ``from_last_message_ms``: from the last message received before
  the kill to that stop.

Capture times are the cameras' wall clock, arrival times the robot process's wall clock: the
same clock, since every process runs on this machine. Percentiles by nearest rank
(``hrc.benchmarks.common``).

    hrc bench reaction --guard --models DIR [--cameras 4] [--size 640x360] [--duration 25]
                       [--kills 3] [--json]
"""

from __future__ import annotations

import bisect
import contextlib
import json
import os
import secrets
import signal
import socket
import sys
import tempfile
import time
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

from hrc.benchmarks import common

__all__ = ["GuardOptions", "frame_latencies", "kill_stops", "moving", "run", "table"]

#: The goal: capture -> robot client p99 (ms), and the stop after an edge dies beyond valid_for_s.
GOAL_P99_MS = 100.0
GOAL_STOP_SLACK_MS = 50.0


@dataclass
class GuardOptions:
    models: Path
    cameras: int = 4
    size: str = "640x360"
    duration: float = 25.0
    warmup: float = 8.0
    kills: int = 3
    threads: int = 2
    cell: str = "bench-cell"
    #: seconds after a restarted edge's first message before the next kill
    settle: float = 3.0


def frame_latencies(
    frames: dict[str, list[float]], arrivals: list[tuple[float, float]], t0: float, t1: float
) -> dict:
    """Every frame captured in ``[t0, t1]`` against the guard messages a robot accepted
    (``arrivals``: (receipt wall time, captured_at)): the time from its capture to the first
    message resting on it or a later capture. ``{"latencies", "drops", "not_at_robot"}``."""
    by_capture = sorted((c, t) for t, c in arrivals)
    captured = [c for c, _ in by_capture]
    earliest = [0.0] * len(by_capture)  # earliest receipt among messages captured >= this one
    best = float("inf")
    for i in range(len(by_capture) - 1, -1, -1):
        best = min(best, by_capture[i][1])
        earliest[i] = best
    carried = set(captured)
    latencies, drops, uncovered = [], 0, 0
    for ts in frames.values():
        for t in ts:
            if not t0 <= t <= t1:
                continue
            drops += t not in carried
            i = bisect.bisect_left(captured, t)
            if i == len(captured):
                uncovered += 1
                continue
            latencies.append(earliest[i] - t)
    return {"latencies": latencies, "drops": drops, "not_at_robot": uncovered}


def kill_stops(kills: list[float], events: list[dict], within: float = 5.0) -> list[dict]:
    """Per kill (wall time): the robot's first own stop after it (``kind: stop``) and the last
    message it had received before it; ``stop_s`` None when no stop came ``within`` s, and
    ``already_stopped`` when the client held its own stop at the kill (no fresh message
    then: the kill changed nothing the robot could see; not a reaction)."""
    changes = sorted((e["t"], e["kind"]) for e in events if e["kind"] in ("stop", "go"))
    times = [t for t, _ in changes]
    got = sorted(e["t"] for e in events if e["kind"] == "guard")
    out = []
    for k in kills:
        i = bisect.bisect_right(times, k)
        already = i > 0 and changes[i - 1][1] == "stop"
        stop = next((t for t, kind in changes[i:] if kind == "stop"), None)
        if already or stop is None or stop - k > within:
            stop = None
        j = bisect.bisect_right(got, k)
        last = got[j - 1] if j else None
        out.append(
            {
                "killed_at": k,
                "already_stopped": already,
                "stop_s": None if stop is None else stop - k,
                "from_last_message_s": None if stop is None or last is None else stop - last,
            }
        )
    return out


def moving(events: list[dict]) -> bool:
    """Whether the client's last state change was out of its own stop (``go``)."""
    changes = [e for e in events if e["kind"] in ("stop", "go")]
    return bool(changes) and max(changes, key=lambda e: e["t"])["kind"] == "go"


def _read(path: Path) -> list[dict]:
    if not path.exists():
        return []
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


def _frame_row(name: str, frames, events, t0: float, t1: float) -> dict:
    guard = [e for e in events if e["kind"] == "guard" and e["captured_at"] is not None]
    got = frame_latencies(frames, [(e["t"], e["captured_at"]) for e in guard], t0, t1)
    window = [e for e in guard if t0 <= e["t"] <= t1]
    summary = common.summary_ms(got["latencies"])
    return {
        "row": name,
        "n": summary.pop("n"),
        **{f"{k}_ms": v for k, v in summary.items()},
        "drops": got["drops"],
        "not_at_robot": got["not_at_robot"],
        "window_s": round(t1 - t0, 2),
        "messages": len(window),
        "reasons": dict(Counter(e["reason"] for e in window).most_common()),
        "levels": dict(Counter(e["level"] for e in window).most_common()),
    }


def _kill_row(kills: list[dict], valid_for_s: float | None) -> dict:
    held = [k["stop_s"] for k in kills if k["stop_s"] is not None]
    summary = common.summary_ms(held)
    last = common.summary_ms(
        [k["from_last_message_s"] for k in kills if k["from_last_message_s"] is not None]
    )
    goal = None if valid_for_s is None else round(1000 * valid_for_s + GOAL_STOP_SLACK_MS, 1)
    return {
        "row": "edge_killed",
        "n": summary.pop("n"),
        **{f"{k}_ms": v for k, v in summary.items()},
        "drops": sum(not k["already_stopped"] and k["stop_s"] is None for k in kills),
        "already_stopped": sum(k["already_stopped"] for k in kills),
        "valid_for_s": valid_for_s,
        "goal_ms": goal,
        "within_goal": bool(held) and goal is not None and max(held) * 1000 <= goal,
        "from_last_message_ms": last,
        "kills": kills,
    }


def _kill(child) -> float:
    """SIGKILL ``child``'s process group; the wall time just before."""
    t = time.time()
    with contextlib.suppress(ProcessLookupError):
        os.killpg(child.proc.pid, signal.SIGKILL)
    child.proc.wait(10)
    return t


def _guard_metrics(url: str) -> dict[str, float]:
    """The edge's guard counters: ``published:frame``, ``skipped:coalesced``, ``seconds_sum``,
    ``seconds_count`` (its Prometheus text)."""
    import urllib.request

    from prometheus_client.parser import text_string_to_metric_families

    text = urllib.request.urlopen(url + "/metrics", timeout=10).read().decode()
    out: dict[str, float] = {}
    for family in text_string_to_metric_families(text):
        for sample in family.samples:
            name = sample.name.removeprefix("hrc_edge_guard_")
            if name == sample.name:
                continue
            if name in ("published_total", "frames_skipped_total"):
                label = sample.labels.get("why") or sample.labels.get("reason", "")
                key = f"{'published' if name.startswith('published') else 'skipped'}:{label}"
            elif name in ("seconds_sum", "seconds_count"):
                key = name
            else:
                continue
            out[key] = out.get(key, 0.0) + sample.value
    return out


def _edge_side(before: dict, after: dict, clock) -> dict:
    """What the edge's guard did in a window: messages by why, frames it did not evaluate by
    reason, its mean time per message (monitor to publish), and CPU (% of one core) of the
    edge and of the benchmark's processes."""
    delta = {k: after.get(k, 0.0) - before.get(k, 0.0) for k in after}
    count = delta.pop("seconds_count", 0.0)
    total = delta.pop("seconds_sum", 0.0)
    return {
        "guard": {k: int(v) for k, v in sorted(delta.items()) if v},
        "guard_ms_mean": round(1000 * total / count, 2) if count else None,
        "cpu": clock.percent(),
    }


def _pids(children: dict, edge) -> list[int]:
    return [c.proc.pid for c in children.values()] + [edge.proc.pid, os.getpid()]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _wait(predicate, timeout: float, what: str) -> None:
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            raise RuntimeError(f"hrc bench reaction --guard: no {what} within {timeout:.0f} s")
        time.sleep(0.05)


def run(opts: GuardOptions) -> dict:
    """One run: the three rows (module docstring)."""
    from edge.processes import Child

    token = secrets.token_urlsafe(24)
    with tempfile.TemporaryDirectory(prefix="hrc-guard-") as tmp_name:
        tmp = Path(tmp_name)
        env = common.cloud_env(tmp, token, HRC_CLOUD_TOKEN=token, PYTHONUNBUFFERED="1")
        endpoint = f"tcp/127.0.0.1:{_free_port()}"
        robot_out = tmp / "robot.jsonl"
        children: dict = {}
        edges: list = []
        kills: list[float] = []

        def edge(i: int, url: str):
            child = Child(
                f"edge-{i}",
                common.edge_command(
                    opts.models,
                    url,
                    endpoint,
                    tmp / f"spool-{i}",
                    "--cell",
                    opts.cell,
                    "--ort-threads",
                    str(opts.threads),
                    "--allow-untrained",
                ),
                tmp,
                env,
            )
            edges.append(child)
            child.http = child.wait_for("HRC_EDGE_HTTP", 120)
            return child

        def heard_since(t: float) -> bool:
            return any(e["kind"] == "guard" and e["t"] > t for e in _read(robot_out))

        try:
            cloud = children["cloud"] = Child(
                "cloud", [sys.executable, "-m", "hrc", "cloud", "--port", "0"], tmp, env
            )
            url = cloud.wait_for("HRC_CLOUD_URL", 60)
            current = edge(0, url)
            robot = children["robot"] = Child(
                "robot",
                [
                    sys.executable,
                    "-m",
                    "hrc.benchmarks.reaction_guard_robot",
                    "--zenoh-connect",
                    endpoint,
                    "--cell",
                    opts.cell,
                    "--out",
                    str(robot_out),
                ],
                tmp,
                env,
            )
            robot.wait_for("HRC_GUARD_ROBOT_READY", 60)
            cameras = children["cameras"] = Child(
                "cameras",
                [
                    sys.executable,
                    "-m",
                    "hrc.benchmarks.e2e_cameras",
                    "--cell",
                    opts.cell,
                    "--cameras",
                    str(opts.cameras),
                    "--size",
                    opts.size,
                    "--duration",
                    "3600",
                    "--zenoh-connect",
                    endpoint,
                    "--times-out",
                    str(tmp / "times.json"),
                    "--robot-calibration",
                ],
                tmp,
                env,
            )
            cameras.wait_for("HRC_CAMERAS_READY", 180)
            time.sleep(opts.warmup)
            windows, inside = {}, {}
            for name in ("cloud_running", "cloud_killed"):
                if name == "cloud_killed":
                    _kill(cloud)
                    time.sleep(2.0)  # the edge's uplink finds the cloud gone
                before, clock = (
                    _guard_metrics(current.http),
                    common.CpuClock({"edge": [current.proc.pid], "all": _pids(children, current)}),
                )
                t0 = time.time()
                time.sleep(opts.duration)
                windows[name] = (t0, time.time())
                inside[name] = _edge_side(before, _guard_metrics(current.http), clock)
            time.sleep(1.0)  # the window's last frames reach the robot before the first kill
            for i in range(opts.kills):
                # kill while the robot follows the edge (not in its own stop after a gap)
                deadline = time.monotonic() + 10.0
                while not moving(_read(robot_out)) and time.monotonic() < deadline:
                    time.sleep(0.02)
                time.sleep(0.15)  # the client's state as written (flushed every 0.1 s)
                kills.append(_kill(current))
                time.sleep(1.0)  # the stop comes within valid_for_s
                current = edge(i + 1, url)
                restarted = time.time()
                _wait(lambda r=restarted: heard_since(r), 60, "guard message after a restart")
                time.sleep(opts.settle)
        finally:
            for child in [
                children.get("cameras"),
                *reversed(edges),
                children.get("robot"),
                children.get("cloud"),
            ]:
                if child is not None:
                    child.stop()
        times = json.loads((tmp / "times.json").read_text())
        events = _read(robot_out)
    rows = [
        {**_frame_row(name, times["frames"], events, *w), "edge": inside[name]}
        for name, w in windows.items()
    ]
    valid = next((e["valid_for_s"] for e in events if e["kind"] == "guard"), None)
    rows.append(_kill_row(kill_stops(kills, events), valid))
    return _strict({"rows": rows, "cameras": opts.cameras, "size": opts.size, "fps": 30})


def _strict(value):
    """``value`` with NaN (an empty summary) as None, so the report is strict JSON."""
    if isinstance(value, float) and value != value:
        return None
    if isinstance(value, dict):
        return {k: _strict(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_strict(v) for v in value]
    return value


def _ms(value: float | None) -> str:
    return "-" if value is None else f"{value:.1f}"


def table(rows: list[dict]) -> str:
    head = f"{'row':<14} {'n':>6} {'p50 ms':>7} {'p99 ms':>7} {'max ms':>7} {'drops':>6}  notes"
    lines = [head, "-" * len(head)]
    for r in rows:
        if r["row"] == "edge_killed":
            ok = "within" if r["within_goal"] else "NOT within"
            note = f"kill -> client stop; goal valid_for_s + 50 = {r['goal_ms']} ms: {ok}"
        else:
            top = ", ".join(f"{k} {v}" for k, v in list(r["reasons"].items())[:3])
            note = f"capture -> client; {r['messages']} msgs ({top})"
        ms = " ".join(f"{_ms(r[k]):>7}" for k in ("p50_ms", "p99_ms", "max_ms"))
        lines.append(f"{r['row']:<14} {r['n']:>6} {ms} {r['drops']:>6}  {note}")
    return "\n".join(lines)
