"""``hrc bench dashboard``: what open dashboards cost the cloud's ingestion.

One ``hrc cloud`` process (SQLite in a temporary folder, the instruction history on, as
deployed) ingests the predictions of ``--cells`` cells at ``--rate`` predictions/s each, one
prediction per POST on its own keep-alive connection per cell (an open loop: each cell posts
on its own schedule, whatever the replies' delay), for the whole run. The run alternates
phases without and with ``--dashboards`` open dashboards (simulated as SSE clients of
``/dashboard/api/stream``, each signed in with its own session; ``--focus`` of them show one
cell each, the heavier cell view), in the order ABBA ABBA ... so that a drift of the box's
load hits both conditions alike. Each phase measures the POST latency after ``--warmup``
seconds; the report gives p50/p99 per phase and pooled per condition, the ratio of the
pooled p99s and the events the dashboards received. Load generator, SSE clients and server
share the machine; the report carries it (``common.machine()``, its load before the server
starts; the table's first line).

    hrc bench dashboard [--cells 50] [--rate 2] [--dashboards 5] [--focus 2]
                        [--duration 10] [--pairs 3] [--json]
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import secrets
import sys
import tempfile
import time
import uuid
from dataclasses import asdict, dataclass
from datetime import UTC, datetime
from pathlib import Path
from urllib.parse import urlsplit

import httpx

# The cloud benchmark's HTTP client and body; the server process, its environment and the
# percentile are common's.
from hrc.benchmarks.cloud import TEMPLATE, Connection
from hrc.benchmarks.common import Process, cloud_env, machine, machine_line, percentile

__all__ = ["Phase", "main"]

GOAL_RATIO = 1.10  # p99 with dashboards / p99 without, at most


@dataclass
class Phase:
    index: int
    dashboards: int
    requests: int
    errors: int
    p50_ms: float
    p99_ms: float
    events: int
    event_bytes: int
    #: the cloud process's CPU time over the phase / the phase's length (1.0 = one core);
    #: less sensitive to other load on the box than latency. None where /proc is missing.
    server_cpu: float | None


class _Dashboard:
    """One simulated dashboard: a signed-in SSE reader that counts what it receives (no
    parsing: a browser would do that on another machine)."""

    def __init__(self, host: str, port: int, cookie: str, cell: str | None) -> None:
        query = f"?cell={cell}" if cell else ""
        self._request = (
            f"GET /dashboard/api/stream{query} HTTP/1.1\r\nHost: {host}:{port}\r\n"
            f"Cookie: hrc_session={cookie}\r\nAccept: text/event-stream\r\n\r\n"
        ).encode()
        self._where = (host, port)
        self.events = 0
        self.bytes = 0

    async def run(self) -> None:
        reader, writer = await asyncio.open_connection(*self._where)
        try:
            writer.write(self._request)
            status = await reader.readline()
            if b" 200 " not in status:
                raise RuntimeError(f"dashboard stream refused: {status!r}")
            while chunk := await reader.read(65536):
                self.bytes += len(chunk)
                self.events += chunk.count(b"\nevent: ") + chunk.startswith(b"event: ")
        finally:
            writer.close()


def _sign_in(url: str, token: str, n: int) -> list[str]:
    cookies = []
    with httpx.Client(base_url=url, timeout=10) as client:
        for _ in range(n):
            r = client.post("/dashboard/api/session", json={"token": token})
            r.raise_for_status()
            cookies.append(r.cookies["hrc_session"])
            client.cookies.clear()
    return cookies


def _schedule(pairs: int) -> list[bool]:
    """ABBA ABBA ...: True = with dashboards."""
    return [with_ for _ in range(pairs) for with_ in (False, True, True, False)]


def _cpu_seconds(pid: int) -> float | None:
    """utime + stime of a process (Linux /proc), or None."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return None
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


async def _run(
    url: str, token: str, cookies: list[str], args, pid: int
) -> tuple[list[Phase], list[list[float]]]:
    """The phases and, per phase, its POST latencies (seconds)."""
    where = urlsplit(url)
    host, port = where.hostname, where.port
    run_id = uuid.uuid4().hex[:8]
    interval = 1.0 / args.rate
    phases = _schedule(args.pairs)
    start = time.perf_counter() + 1.0
    bounds = [
        (start + i * args.duration, start + (i + 1) * args.duration) for i in range(len(phases))
    ]
    end = bounds[-1][1]
    samples: list[list[tuple[float, float, bool]]] = [[] for _ in phases]

    def phase_of(t: float) -> int | None:
        i = int((t - start) // args.duration)
        if 0 <= i < len(phases) and t >= bounds[i][0] + args.warmup:
            return i
        return None

    async def cell(k: int) -> None:
        conn = Connection(host, port, token)
        counter = 0
        due = start - 0.9 + interval * k / args.cells  # spread the cells over the interval
        try:
            while due < end:
                await asyncio.sleep(max(0.0, due - time.perf_counter()))
                counter += 1
                body = TEMPLATE.format(
                    id=f"{run_id}-{k}-{counter}", cell=k, camera=0, at=datetime.now(UTC).isoformat()
                )
                body = ('{"predictions":[' + body + "]}").encode()
                t0 = time.perf_counter()
                ok = await conn.post_ok(body)
                t1 = time.perf_counter()
                i = phase_of(t0)
                if i is not None and t1 <= bounds[i][1]:
                    samples[i].append((t0, t1 - t0, ok))
                due += interval
        finally:
            conn.close()

    events: list[tuple[int, int]] = []
    cpu: list[float | None] = []

    def share(before: float | None, after: float | None) -> float | None:
        return None if before is None or after is None else (after - before) / args.duration

    async def dashboards() -> None:
        for i, with_ in enumerate(phases):
            await asyncio.sleep(max(0.0, bounds[i][0] - time.perf_counter()))
            used = _cpu_seconds(pid)
            if not with_:
                events.append((0, 0))
                await asyncio.sleep(max(0.0, bounds[i][1] - time.perf_counter()))
                after = _cpu_seconds(pid)
                cpu.append(
                    None if used is None or after is None else (after - used) / args.duration
                )
                continue
            boards = [
                _Dashboard(host, port, cookie, f"bench-{j}" if j < args.focus else None)
                for j, cookie in enumerate(cookies)
            ]
            tasks = [asyncio.create_task(b.run()) for b in boards]
            await asyncio.sleep(max(0.0, bounds[i][1] - time.perf_counter()))
            for t in tasks:
                t.cancel()
            after = _cpu_seconds(pid)
            await asyncio.gather(*tasks, return_exceptions=True)
            events.append((sum(b.events for b in boards), sum(b.bytes for b in boards)))
            cpu.append(share(used, after))

    await asyncio.gather(dashboards(), *(cell(k) for k in range(args.cells)))
    out, latencies = [], []
    for i, with_ in enumerate(phases):
        lat = [s[1] for s in samples[i]]
        latencies.append(lat)
        out.append(
            Phase(
                index=i,
                dashboards=len(cookies) if with_ else 0,
                requests=len(lat),
                errors=sum(1 for s in samples[i] if not s[2]),
                p50_ms=percentile(lat, 0.50) * 1000,
                p99_ms=percentile(lat, 0.99) * 1000,
                events=events[i][0],
                event_bytes=events[i][1],
                server_cpu=cpu[i],
            )
        )
    return out, latencies


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(
        prog="hrc bench dashboard", description=__doc__.split("\n\n")[0]
    )
    parser.add_argument("--cells", type=int, default=50)
    parser.add_argument("--rate", type=float, default=2.0, help="predictions/s per cell")
    parser.add_argument("--dashboards", type=int, default=5, help="open dashboards (SSE)")
    parser.add_argument("--focus", type=int, default=2, help="of them, cell views (one cell)")
    parser.add_argument("--duration", type=float, default=10.0, help="seconds per phase")
    parser.add_argument("--warmup", type=float, default=1.0, help="seconds not measured")
    parser.add_argument("--pairs", type=int, default=3, help="ABBA groups (4 phases each)")
    parser.add_argument("--json", action="store_true", help="print JSON instead of a table")
    args = parser.parse_args(argv)
    if args.cells < 1 or args.rate <= 0 or args.dashboards < 1 or args.pairs < 1:
        parser.error("--cells, --rate, --dashboards and --pairs must be positive")
    if not 0 <= args.focus <= args.dashboards or not 0 <= args.warmup < args.duration:
        parser.error("--focus must be 0..dashboards and --warmup below --duration")

    measured_on = machine()  # its load before the server starts
    token = secrets.token_urlsafe(24)
    with tempfile.TemporaryDirectory(prefix="hrc-bench-dashboard-") as tmp:
        env = cloud_env(Path(tmp), token)
        server = Process([sys.executable, "-m", "hrc", "cloud", "--port", "0"], env)
        try:
            url = server.url()
            cookies = _sign_in(url, token, args.dashboards)
            phases, latencies = asyncio.run(_run(url, token, cookies, args, server.proc.pid))
        finally:
            server.stop()
    report = _report(phases, latencies, args, measured_on)
    if args.json:
        print(json.dumps(report, indent=2))
    else:
        _print(report, args)
    return 0


def _mean(values: list[float | None]) -> float | None:
    known = [v for v in values if v is not None]
    return sum(known) / len(known) if known else None


def _report(phases: list[Phase], latencies: list[list[float]], args, measured_on: dict) -> dict:
    def pooled(with_: bool) -> dict:
        mine = [i for i, p in enumerate(phases) if (p.dashboards > 0) == with_]
        lat = [x for i in mine for x in latencies[i]]
        return {
            "phases": len(mine),
            "requests": len(lat),
            "errors": sum(phases[i].errors for i in mine),
            "p50_ms": percentile(lat, 0.50) * 1000,
            "p99_ms": percentile(lat, 0.99) * 1000,
            "server_cpu": _mean([phases[i].server_cpu for i in mine]),
        }

    without, with_ = pooled(False), pooled(True)
    ratio = with_["p99_ms"] / without["p99_ms"]
    # ABBA: each group of four phases gives one ratio of its mean p99s; their spread is the
    # box's noise, next to the pooled ratio
    groups = [phases[k : k + 4] for k in range(0, len(phases), 4)]
    per_group = [(g[1].p99_ms + g[2].p99_ms) / (g[0].p99_ms + g[3].p99_ms) for g in groups]
    seconds = args.duration * with_["phases"]
    return {
        "machine": measured_on,
        "load": {
            "cells": args.cells,
            "rate_per_cell": args.rate,
            "dashboards": args.dashboards,
            "focus": args.focus,
            "duration_s": args.duration,
            "pairs": args.pairs,
        },
        "phases": [asdict(p) for p in phases],
        "without": without,
        "with": with_,
        "p99_ratio": ratio,
        "p99_ratio_per_group": per_group,
        "dashboard_events_per_s": sum(p.events for p in phases) / seconds,
        "dashboard_bytes_per_s": sum(p.event_bytes for p in phases) / seconds,
        "goal": f"p99 with {args.dashboards} dashboards <= {GOAL_RATIO:.2f} x without: "
        f"{ratio:.3f} ({'met' if ratio <= GOAL_RATIO else 'MISSED'})",
    }


def _pct(x: float | None) -> str:
    return "-" if x is None else f"{x * 100:.1f} %"


def _print(report: dict, args) -> None:
    load = report["load"]
    print(machine_line(report["machine"]))
    print(
        f"hrc bench dashboard: {load['cells']} cells x "
        f"{load['rate_per_cell']:g} predictions/s, {load['dashboards']} dashboards "
        f"({load['focus']} cell views), {load['duration_s']:g} s phases, ABBA x "
        f"{load['pairs']}; server, load and SSE clients on this machine"
    )
    head = (
        f"{'phase':>5} {'dashboards':>10} {'requests':>9} {'errors':>6} {'p50 ms':>8} "
        f"{'p99 ms':>8} {'events':>7} {'cloud cpu':>9}"
    )
    print(head)
    print("-" * len(head))
    for p in report["phases"]:
        print(
            f"{p['index']:>5} {p['dashboards']:>10} {p['requests']:>9} {p['errors']:>6} "
            f"{p['p50_ms']:>8.2f} {p['p99_ms']:>8.2f} {p['events']:>7} "
            f"{_pct(p['server_cpu']):>9}"
        )
    for name in ("without", "with"):
        s = report[name]
        print(
            f"{name:>8} dashboards: p50 {s['p50_ms']:.2f} ms, p99 {s['p99_ms']:.2f} ms "
            f"({s['phases']} phases pooled, {s['requests']} requests, "
            f"{s['errors']} errors), cloud CPU {_pct(s['server_cpu'])} of a core"
        )
    groups = ", ".join(f"{r:.3f}" for r in report["p99_ratio_per_group"])
    print(f"p99 ratio with/without: {report['p99_ratio']:.3f} pooled; per ABBA group {groups}")
    print(
        f"dashboards received {report['dashboard_events_per_s']:.1f} events/s, "
        f"{report['dashboard_bytes_per_s'] / 1024:.1f} KiB/s in all"
    )
    print("goal " + report["goal"])


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
