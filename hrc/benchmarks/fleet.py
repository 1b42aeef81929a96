"""``hrc bench fleet``: the cloud under a fleet: M edges posting, R robot clients long-polling.

One ``hrc cloud`` (SQLite in a temporary folder) and the bare FastAPI ceiling of ``hrc bench
cloud`` (it validates the same ``PredictionBatch`` and does nothing else) run as
subprocesses on loopback. A load generator in this process (asyncio, plain HTTP/1.1
keep-alive connections) plays ``--edges`` edges, one cell each, every one posting a batch
of ``--cameras`` predictions per tick, ``--rate`` ticks per second (2: 30 fps with stride
15) or as fast as answers come (``max``), and ``--robots`` robot clients spread over the
cells, each long-polling its cell (``after=seq&wait=5``) as ``shared.robot_client`` does.

Measured per row, after ``--warmup``, for ``--duration`` seconds:
- ingestion: predictions/s accepted, POST latency p50/p99, errors (non-200 or broken);
- prediction -> robot: for every instruction a robot receives, the time from the capture
  (= creation, same clock) of the newest prediction it rests on to its arrival, p50/p99;
  and instructions received per second.

The ceiling row gets the same edges (robots have nothing to poll there), so the gap is the
decision service's own cost. The load generator shares the machine with the server. The
report carries the machine (``common.machine()``, its load before the servers start; the
table's first line).

    hrc bench fleet [--edges 50] [--robots 200] [--cameras 2] [--rate 2,max] [--duration 10]
"""

from __future__ import annotations

import argparse
import asyncio
import json
import secrets
import sys
import tempfile
import time
import uuid
from dataclasses import asdict, dataclass
from datetime import UTC, datetime
from pathlib import Path
from urllib.parse import urlsplit

from hrc.benchmarks.cloud import TEMPLATE, Connection, start_servers
from hrc.benchmarks.common import cloud_env, machine, machine_line, percentile

__all__ = ["FleetResult", "main"]


@dataclass
class FleetResult:
    target: str
    rate: str
    edges: int
    cameras: int
    robots: int
    offered_per_s: float | None
    ingested_per_s: float
    post_p50_ms: float
    post_p99_ms: float
    post_errors: int
    robot_p50_ms: float | None
    robot_p99_ms: float | None
    instructions_per_s: float | None
    robot_errors: int | None


class _Load:
    """The shared state of one row's load generator."""

    def __init__(self, duration: float, warmup: float) -> None:
        self.run = uuid.uuid4().hex[:8]
        self.captured: dict[str, float] = {}
        self.post_latency: list[float] = []
        self.accepted = 0
        self.post_errors = 0
        self.robot_latency: list[float] = []
        self.instructions = 0
        self.robot_errors = 0
        start = time.monotonic()
        self.measure_from = start + warmup
        self.end = self.measure_from + duration

    def measuring(self, t: float) -> bool:
        return self.measure_from <= t <= self.end


async def _edge(
    load: _Load,
    host: str,
    port: int,
    token: str,
    cell: str,
    cameras: int,
    period: float | None,
    offset: float,
) -> None:
    conn = Connection(host, port, token)
    tick = 0
    next_at = time.monotonic() + offset
    try:
        while True:
            if period is not None:
                await asyncio.sleep(max(0.0, next_at - time.monotonic()))
                next_at += period
            t0 = time.monotonic()
            if t0 >= load.end:
                return
            at = datetime.now(UTC).isoformat()
            items = []
            for cam in range(cameras):
                pid = f"{cell}:{tick}:{cam}"
                load.captured[pid] = t0
                items.append(TEMPLATE.format(id=pid, cell=cell, camera=cam, at=at))
            body = ('{"predictions":[' + ",".join(items) + f'],"sent_at":"{at}"}}').encode()
            tick += 1
            ok = await conn.post_ok(body)
            t1 = time.monotonic()
            if load.measuring(t0) and t1 <= load.end:
                load.post_latency.append(t1 - t0)
                if ok:
                    load.accepted += cameras
                else:
                    load.post_errors += 1
    finally:
        conn.close()


async def _robot(load: _Load, host: str, port: int, token: str, cell: str) -> None:
    conn = Connection(host, port, token)
    path = f"/v1/cells/bench-{cell}/instruction"
    seq = None
    try:
        while time.monotonic() < load.end:
            target = path if seq is None else f"{path}?after={seq}&wait=5"
            status, reply = await conn.request_or_none(b"GET", target.encode()) or (0, b"")
            got = time.monotonic()
            if status != 200:
                load.robot_errors += load.measuring(got)
                await asyncio.sleep(0.5)  # the robot client's retry interval
                continue
            ins = json.loads(reply)
            if ins["seq"] == seq:
                continue  # the wait ran out with nothing newer
            seq = ins["seq"]
            captured = [
                load.captured.get(c.get("prediction_id") or "")
                for c in ins["basis"]["cameras"].values()
            ]
            captured = [t for t in captured if t is not None]
            if captured and load.measuring(got):
                load.instructions += 1
                load.robot_latency.append(got - max(captured))
    finally:
        conn.close()


async def _fleet(url: str, token: str, target: str, rate: str, args) -> FleetResult:
    where = urlsplit(url)
    host, port = where.hostname, where.port
    load = _Load(args.duration, args.warmup)
    period = None if rate == "max" else 1.0 / float(rate)
    tasks = []
    for i in range(args.edges):
        cell = f"{load.run}-{i}"
        offset = 0.0 if period is None else period * i / args.edges  # ticks spread out
        tasks.append(_edge(load, host, port, token, cell, args.cameras, period, offset))
    robots = args.robots if target == "cloud" else 0
    for j in range(robots):
        tasks.append(_robot(load, host, port, token, f"{load.run}-{j % args.edges}"))
    await asyncio.gather(*tasks)
    post, lat = load.post_latency, load.robot_latency
    return FleetResult(
        target=target,
        rate=rate,
        edges=args.edges,
        cameras=args.cameras,
        robots=robots,
        offered_per_s=None if period is None else args.edges * args.cameras / period,
        ingested_per_s=load.accepted / args.duration,
        post_p50_ms=1000 * percentile(post, 0.5),
        post_p99_ms=1000 * percentile(post, 0.99),
        post_errors=load.post_errors,
        robot_p50_ms=1000 * percentile(lat, 0.5) if robots else None,
        robot_p99_ms=1000 * percentile(lat, 0.99) if robots else None,
        instructions_per_s=load.instructions / args.duration if robots else None,
        robot_errors=load.robot_errors if robots else None,
    )


def _fmt(value: float | None, spec: str) -> str:
    return "-" if value is None else format(value, spec)


def _table(results: list[FleetResult]) -> str:
    head = (
        f"{'target':<8} {'rate':>4} {'edges':>5} {'robots':>6} {'offered':>8} "
        f"{'ingest/s':>9} {'post p50':>8} {'post p99':>8} {'rob p50':>8} {'rob p99':>8} "
        f"{'instr/s':>8} {'errors':>6}"
    )
    rows = [head, "-" * len(head)]
    for r in results:
        errors = r.post_errors + (r.robot_errors or 0)
        rows.append(
            f"{r.target:<8} {r.rate:>4} {r.edges:>5} {r.robots:>6} "
            f"{_fmt(r.offered_per_s, '.0f'):>8} {r.ingested_per_s:>9.0f} {r.post_p50_ms:>8.1f} "
            f"{r.post_p99_ms:>8.1f} {_fmt(r.robot_p50_ms, '.1f'):>8} "
            f"{_fmt(r.robot_p99_ms, '.1f'):>8} {_fmt(r.instructions_per_s, '.0f'):>8} "
            f"{errors:>6}"
        )
    return "\n".join(rows)


def main(argv: list[str]) -> int:
    p = argparse.ArgumentParser(prog="hrc bench fleet", description=__doc__.split("\n\n")[0])
    p.add_argument("--edges", type=int, default=50, help="edges, one cell each")
    p.add_argument("--robots", type=int, default=200, help="robot clients over the cells")
    p.add_argument("--cameras", type=int, default=2, help="predictions per edge tick")
    p.add_argument("--rate", default="2,max", help="ticks/s per edge, or max; comma list")
    p.add_argument("--duration", type=float, default=10.0, help="seconds measured per row")
    p.add_argument("--warmup", type=float, default=2.0)
    p.add_argument("--targets", default="ceiling,cloud")
    p.add_argument("--json", action="store_true")
    args = p.parse_args(argv)
    rates = [r.strip() for r in args.rate.split(",") if r.strip()]
    targets = [t.strip() for t in args.targets.split(",") if t.strip()]
    try:
        bad = any(r != "max" and float(r) <= 0 for r in rates)
    except ValueError:
        bad = True
    if bad or not rates or min(args.edges, args.cameras) < 1 or args.robots < 0:
        p.error("--rate: positive numbers or max; --edges, --cameras >= 1; --robots >= 0")
    if not targets or set(targets) - {"ceiling", "cloud"}:
        p.error("--targets: ceiling,cloud")
    measured_on = machine()  # its load before the servers start
    token = secrets.token_urlsafe(24)
    results: list[FleetResult] = []
    with tempfile.TemporaryDirectory(prefix="hrc-fleet-") as tmp:
        # more waiters than robots, so a 503 is the server's limit, not the bench's setting
        # (every robot shares the bench's one token: its share is all of them)
        waiters = str(max(1000, 2 * args.robots))
        env = cloud_env(
            Path(tmp),
            token,
            HRC_CLOUD_MAX_WAITERS=waiters,
            HRC_CLOUD_MAX_WAITERS_PER_TOKEN=waiters,
        )
        servers = start_servers(targets, env)
        try:
            urls = {t: s.url() for t, s in servers.items()}
            for rate in rates:
                for target in targets:  # back to back: a change of load hits both alike
                    results.append(asyncio.run(_fleet(urls[target], token, target, rate, args)))
                    if not args.json:
                        print(_table(results[-1:]).splitlines()[-1], file=sys.stderr, flush=True)
        finally:
            for s in servers.values():
                s.stop()
    if args.json:
        print(
            json.dumps({"machine": measured_on, "results": [asdict(r) for r in results]}, indent=2)
        )
    else:
        print(machine_line(measured_on))
        print(
            f"hrc bench fleet: {args.edges} edges x {args.cameras} cameras, {args.robots} "
            f"robots, {args.duration:.0f} s per row; server and load on this machine"
        )
        print(_table(results))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
