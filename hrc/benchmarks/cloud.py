"""``hrc bench cloud``: ingestion throughput and latency against a real server process.

Two servers run as subprocesses on loopback with the same uvicorn settings: the cloud
(``hrc cloud``, SQLite in a temporary folder) and the ceiling, a bare FastAPI endpoint that
validates the same ``PredictionBatch`` body and does nothing else. For each mode
(``single``: one prediction per POST; ``batch``: ``--batch`` per POST) and number of
concurrent clients, both are measured back to back: an asyncio load generator in this
process (plain HTTP/1.1 keep-alive connections, one per client) posts unique predictions
for ``--duration`` seconds after a warm-up and reports predictions/s and the p50/p99 request
latency. The load generator shares the machine with the servers, as it would on a 2-core
box; the ceiling pays the same client costs, so the gap between the two rows is the
decision service's own cost. Last, it measures how long after ``valid_until`` a waiting
long-poll receives the cloud's stale stop. The report carries the machine
(``common.machine()``, its load before the servers start; the table's first line).

    hrc bench cloud [--duration 3] [--clients 1,8,64] [--batch 100] [--json]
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

from hrc.benchmarks.common import Process, cloud_env, machine, machine_line, percentile
from shared.messages import PredictionBatch

__all__ = [
    "TEMPLATE",
    "Connection",
    "Result",
    "main",
    "start_servers",
]

GOAL_BATCH_RATE = 2000.0  # predictions/s, batched
GOAL_SINGLE_P99_MS = 50.0  # single-prediction posts at 8 clients


@dataclass
class Result:
    target: str
    mode: str
    clients: int
    requests: int
    predictions: int
    seconds: float
    predictions_per_s: float
    p50_ms: float
    p99_ms: float
    errors: int


def _ceiling_app():
    from fastapi import FastAPI

    app = FastAPI()

    @app.post("/v1/predictions")
    async def predictions(batch: PredictionBatch) -> dict[str, int]:
        return {"accepted": len(batch.predictions), "duplicates": 0}

    @app.get("/readyz")
    async def ready() -> dict[str, str]:
        return {"status": "ready"}

    return app


def _serve_ceiling() -> int:
    from cloud.serve import Server, bind, server_config, url_of
    from cloud.settings import Settings

    sock = bind("127.0.0.1", 0)
    config = server_config(_ceiling_app(), Settings())
    print(f"HRC_CLOUD_URL={url_of(sock)}", flush=True)
    Server(config).run(sockets=[sock])
    return 0


TEMPLATE = (
    '{{"id":"{id}","cell_id":"bench-{cell}","camera_id":"cam-{camera}","edge_id":"bench",'
    '"captured_at":"{at}","action":{{"label":"part_picking","confidence":0.9}},'
    '"safety":{{"label":"passing","confidence":0.8}},'
    '"contact":{{"label":"no_contact","confidence":0.95}},'
    '"operator_position":[1.0,2.0,0.9],"contact_threshold":false,'
    # the provenance a current edge sends with these three outputs
    '"models":[{{"name":"fusion","version":"edge-v1-int8","sha256":"f0123456789a"}},'
    '{{"name":"safety","version":"edge-v1-int8","sha256":"50123456789a"}},'
    '{{"name":"contact","version":"edge-v1-fp32","sha256":"c0123456789a"}}]}}'
)


def _body(run: str, counter: list[int], n: int, cells: int) -> bytes:
    at = datetime.now(UTC).isoformat()
    items = []
    for _ in range(n):
        i = counter[0]
        counter[0] += 1
        items.append(TEMPLATE.format(id=f"{run}-{i}", cell=i % cells, camera=i % 2, at=at))
    return ('{"predictions":[' + ",".join(items) + "]}").encode()


class Connection:
    """A minimal HTTP/1.1 keep-alive client on asyncio streams. httpx costs the load
    generator more CPU per request than the server it measures; this costs little, so the
    numbers are about the server."""

    def __init__(self, host: str, port: int, token: str) -> None:
        self._host, self._port = host, port
        self._headers = (
            f"Host: {host}:{port}\r\nAuthorization: Bearer {token}\r\n"
            "Content-Type: application/json\r\n"
        ).encode()
        self._reader: asyncio.StreamReader | None = None
        self._writer: asyncio.StreamWriter | None = None

    async def post(self, body: bytes) -> tuple[int, bytes]:
        return await self.request(b"POST", b"/v1/predictions", body)

    async def request(self, method: bytes, target: bytes, body: bytes = b"") -> tuple[int, bytes]:
        """(status, body) of one request; raises ``OSError``/``IncompleteReadError`` on a
        broken connection (the caller makes a new one)."""
        if self._writer is None:
            self._reader, self._writer = await asyncio.open_connection(self._host, self._port)
        head = method + b" " + target + b" HTTP/1.1\r\n" + self._headers
        self._writer.write(head + b"Content-Length: %d\r\n\r\n" % len(body) + body)
        status = int((await self._reader.readline()).split()[1])
        length = 0
        while (line := await self._reader.readline()) not in (b"\r\n", b""):
            name, _, value = line.partition(b":")
            if name.strip().lower() == b"content-length":
                length = int(value)
        return status, await self._reader.readexactly(length)

    async def request_or_none(
        self, method: bytes, target: bytes, body: bytes = b""
    ) -> tuple[int, bytes] | None:
        """``request``, or None when the connection broke (the next request opens a new one:
        a load generator counts the error and goes on)."""
        try:
            return await self.request(method, target, body)
        except (OSError, ValueError, IndexError, asyncio.IncompleteReadError):
            self.close()
            return None

    async def post_ok(self, body: bytes, expect: bytes = b"") -> bool:
        """True when the POST was answered 200 with ``expect`` in its body."""
        answer = await self.request_or_none(b"POST", b"/v1/predictions", body)
        return answer is not None and answer[0] == 200 and expect in answer[1]

    def close(self) -> None:
        if self._writer is not None:
            self._writer.close()
        self._reader = self._writer = None


async def _load(
    url: str, token: str, clients: int, per_post: int, duration: float, warmup: float, cells: int
) -> tuple[list[float], int, int, float]:
    from urllib.parse import urlsplit

    where = urlsplit(url)
    run = uuid.uuid4().hex[:8]
    counter = [0]
    latencies: list[float] = []
    done = [0, 0]  # predictions accepted, errors
    expect = b'"accepted":%d' % per_post
    start = time.perf_counter()
    measure_from = start + warmup
    end = measure_from + duration

    async def worker() -> None:
        conn = Connection(where.hostname, where.port, token)
        try:
            while True:
                body = _body(run, counter, per_post, cells)
                t0 = time.perf_counter()
                if t0 >= end:
                    return
                ok = await conn.post_ok(body, expect)
                t1 = time.perf_counter()
                if t0 >= measure_from and t1 <= end:
                    latencies.append(t1 - t0)
                    if ok:
                        done[0] += per_post
                    else:
                        done[1] += 1
        finally:
            conn.close()

    await asyncio.gather(*(worker() for _ in range(clients)))
    return latencies, done[0], done[1], duration


def _measure(target: str, url: str, token: str, mode: str, clients: int, args) -> Result:
    per_post = 1 if mode == "single" else args.batch
    lat, accepted, errors, seconds = asyncio.run(
        _load(url, token, clients, per_post, args.duration, args.warmup, args.cells)
    )
    return Result(
        target=target,
        mode=mode,
        clients=clients,
        requests=len(lat),
        predictions=accepted,
        seconds=seconds,
        predictions_per_s=accepted / seconds,
        p50_ms=percentile(lat, 0.50) * 1000,
        p99_ms=percentile(lat, 0.99) * 1000,
        errors=errors,
    )


def _staleness(url: str, token: str, trials: int) -> list[float]:
    """Milliseconds from a cell's valid_until to a waiting long-poll receiving its stale
    stop (nobody posts or reads in between: the engine's deadline timer does it)."""
    import httpx

    lags = []
    with httpx.Client(base_url=url, headers={"Authorization": f"Bearer {token}"}, timeout=30) as c:
        for k in range(trials):
            cell = f"stale-{uuid.uuid4().hex[:8]}-{k}"
            body = TEMPLATE.format(
                id=uuid.uuid4().hex, cell=0, camera=0, at=datetime.now(UTC).isoformat()
            )
            body = body.replace('"bench-0"', f'"{cell}"')
            r = c.post(
                "/v1/predictions",
                content='{"predictions":[' + body + "]}",
                headers={"Content-Type": "application/json"},
            )
            first = r.json()["instructions"][0]
            nxt = c.get(
                f"/v1/cells/{cell}/instruction", params={"after": first["seq"], "wait": 30}
            ).json()
            got = datetime.now(UTC)
            if nxt["basis"]["reason"] == "stale":
                until = datetime.fromisoformat(first["valid_until"])
                lags.append((got - until).total_seconds() * 1000)
    return lags


def _table(results: list[Result]) -> str:
    head = (
        f"{'target':<8} {'mode':<7} {'clients':>7} {'requests':>9} {'pred/s':>9} "
        f"{'p50 ms':>8} {'p99 ms':>8} {'errors':>6}"
    )
    rows = [head, "-" * len(head)]
    for r in results:
        rows.append(
            f"{r.target:<8} {r.mode:<7} {r.clients:>7} {r.requests:>9} "
            f"{r.predictions_per_s:>9.0f} {r.p50_ms:>8.2f} {r.p99_ms:>8.2f} {r.errors:>6}"
        )
    return "\n".join(rows)


def _goals(results: list[Result]) -> list[str]:
    lines = []
    batched = [r for r in results if r.target == "cloud" and r.mode == "batch"]
    if batched:
        best = max(r.predictions_per_s for r in batched)
        ok = "met" if best >= GOAL_BATCH_RATE else "MISSED"
        lines.append(f"goal >= {GOAL_BATCH_RATE:.0f} predictions/s batched: {best:.0f} ({ok})")
    single8 = [r for r in results if r.target == "cloud" and r.mode == "single" and r.clients == 8]
    for r in single8:
        ok = "met" if r.p99_ms < GOAL_SINGLE_P99_MS else "MISSED"
        lines.append(
            f"goal p99 < {GOAL_SINGLE_P99_MS:.0f} ms single at 8 clients: {r.p99_ms:.1f} ms ({ok})"
        )
    return lines


def start_servers(targets: list[str], env: dict[str, str]) -> dict[str, Process]:
    """``ceiling`` (the bare FastAPI endpoint) and/or ``cloud`` (``hrc cloud``) started with
    ``env``, by name; ``url()`` of each waits until it listens."""
    commands = {
        "ceiling": [sys.executable, "-m", "hrc", "bench", "cloud", "--serve-ceiling"],
        "cloud": [sys.executable, "-m", "hrc", "cloud", "--port", "0"],
    }
    return {t: Process(commands[t], env) for t in targets}


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="hrc bench cloud", description=__doc__.split("\n\n")[0])
    parser.add_argument("--duration", type=float, default=3.0, help="seconds measured per row")
    parser.add_argument("--warmup", type=float, default=0.5, help="seconds before measuring")
    parser.add_argument("--clients", default="1,8,64", help="concurrent clients, comma list")
    parser.add_argument("--batch", type=int, default=100, help="predictions per batched POST")
    parser.add_argument("--cells", type=int, default=8, help="cells the predictions spread over")
    parser.add_argument("--modes", default="single,batch")
    parser.add_argument("--targets", default="ceiling,cloud")
    parser.add_argument("--json", action="store_true", help="print JSON instead of a table")
    parser.add_argument(
        "--stale-after",
        type=float,
        default=1.0,
        help="the cloud's stale_after in this run (seconds)",
    )
    parser.add_argument(
        "--stale-trials",
        type=int,
        default=5,
        help="times to measure the stale stop's push delay (0: skip)",
    )
    parser.add_argument("--serve-ceiling", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.serve_ceiling:
        return _serve_ceiling()
    clients = [int(c) for c in args.clients.split(",") if c.strip()]
    modes = [m.strip() for m in args.modes.split(",") if m.strip()]
    targets = [t.strip() for t in args.targets.split(",") if t.strip()]
    if not clients or any(c < 1 for c in clients) or not 1 <= args.batch <= 1000:
        parser.error("clients must be >= 1 and --batch in 1..1000")
    if set(modes) - {"single", "batch"} or set(targets) - {"ceiling", "cloud"}:
        parser.error("modes: single,batch; targets: ceiling,cloud")

    measured_on = machine()  # its load before the servers start
    token = secrets.token_urlsafe(24)
    results: list[Result] = []
    lags: list[float] = []
    with tempfile.TemporaryDirectory(prefix="hrc-bench-") as tmp:
        env = cloud_env(Path(tmp), token, HRC_CLOUD_STALE_AFTER=str(args.stale_after))
        # Both servers run for the whole benchmark (an idle one costs nothing) and each row
        # measures them back to back, so a change in the machine's load hits both alike.
        servers = start_servers(targets, env)
        try:
            urls = {t: server.url() for t, server in servers.items()}
            for mode in modes:
                for n in clients:
                    for target in targets:
                        results.append(_measure(target, urls[target], token, mode, n, args))
                        if not args.json:
                            print(_table(results[-1:]).splitlines()[-1], file=sys.stderr)
            if "cloud" in urls and args.stale_trials:
                lags = sorted(_staleness(urls["cloud"], token, args.stale_trials))
        finally:
            for server in servers.values():
                server.stop()
    results.sort(key=lambda r: targets.index(r.target))
    stale = None
    if lags:
        stale = {
            "trials": len(lags),
            "p50_ms": percentile(lags, 0.5),
            "max_ms": lags[-1],
            "stale_after_s": args.stale_after,
        }
    if args.json:
        print(
            json.dumps(
                {
                    "machine": measured_on,
                    "duration_s": args.duration,
                    "batch": args.batch,
                    "results": [asdict(r) for r in results],
                    "staleness": stale,
                    "goals": _goals(results),
                },
                indent=2,
            )
        )
    else:
        print(machine_line(measured_on))
        print(
            f"hrc bench cloud: {args.duration:.1f} s per row, batch {args.batch}, "
            "server and load generator on this machine"
        )
        print(_table(results))
        if stale:
            print(
                f"stale stop reaches a waiting long-poll {stale['p50_ms']:.1f} ms (p50), "
                f"{stale['max_ms']:.1f} ms (max) after valid_until, {stale['trials']} trials"
            )
        for line in _goals(results):
            print(line)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
