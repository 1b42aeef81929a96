"""``hrc bench replicas``: two real ``hrc cloud`` replicas on one PostgreSQL behind one
round-robin address (docs/scaling.md, "Replicas"), measured from outside:

- prediction -> robot across replicas: an edge posts to a cell's owner, a robot long-polls
  the *other* replica; the time from the POST to the long-poll's answer (and, for
  comparison, to the owner's own reply);
- ingestion through the one address (every request to a replica chosen round-robin, so
  about half are forwarded to the owner): predictions per second, with ``--edges`` edges
  posting at once;
- takeover: the owner of every cell is killed (SIGKILL) while the edges post; the time
  until a robot on the survivor reads a stop, and until the survivor owns each cell (an
  instruction of the next owner epoch); then every prediction the edges were told was
  accepted is looked up in the audit trail (lost ones are counted, and must be 0).

    hrc bench replicas --database-url postgresql://hrc:hrc@127.0.0.1:55432/hrc_bench

The database's tables are dropped first: give it a database of its own. The report carries
the machine (``common.machine()``, its load before the replicas start; the first line of the
text). The pieces (``RoundRobin``, ``Replica``) are what tests/cloud/replicas/test_replicas.py
runs too.
"""

from __future__ import annotations

import asyncio
import json
import signal
import subprocess
import sys
import tempfile
import threading
import time
import uuid
from collections.abc import Callable
from contextlib import ExitStack
from datetime import UTC, datetime
from pathlib import Path

import httpx
from sqlalchemy import text

from cloud.engine.lease import lock_key
from cloud.store import Store
from hrc.benchmarks.common import cloud_env, machine, machine_line, percentile

__all__ = ["Edges", "Replica", "RoundRobin", "main", "owner_pid"]

EPOCH_SHIFT = 32


class RoundRobin:
    """A TCP proxy on 127.0.0.1 (a free port): each new connection goes to the next backend
    that accepts it (a backend that refuses is skipped, as a load balancer's health check
    would). Runs its own event loop in a thread; ``close()`` ends it."""

    def __init__(self, backends: list[tuple[str, int]]) -> None:
        self.backends = list(backends)
        self._next = 0
        self._loop = asyncio.new_event_loop()
        self._started = threading.Event()
        self._thread = threading.Thread(target=self._run, name="round-robin", daemon=True)
        self._thread.start()
        self._started.wait(10)
        self.url = f"http://127.0.0.1:{self.port}"

    def _run(self) -> None:
        asyncio.set_event_loop(self._loop)
        self._server = self._loop.run_until_complete(
            asyncio.start_server(self._pipe, "127.0.0.1", 0)
        )
        self.port = self._server.sockets[0].getsockname()[1]
        self._started.set()
        self._loop.run_forever()

    async def _pipe(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        upstream = None
        for _ in range(len(self.backends)):
            host, port = self.backends[self._next % len(self.backends)]
            self._next += 1
            try:
                upstream = await asyncio.open_connection(host, port)
                break
            except OSError:
                continue
        if upstream is None:
            writer.close()
            return
        up_reader, up_writer = upstream

        async def copy(src: asyncio.StreamReader, dst: asyncio.StreamWriter) -> None:
            try:
                while data := await src.read(65536):
                    dst.write(data)
                    await dst.drain()
            except (ConnectionError, OSError):
                pass
            finally:
                dst.close()

        await asyncio.gather(copy(reader, up_writer), copy(up_reader, writer))

    def close(self) -> None:
        def stop() -> None:
            self._server.close()
            self._loop.stop()

        self._loop.call_soon_threadsafe(stop)
        self._thread.join(5)


class Replica:
    """One ``hrc cloud`` process (``--port 0``) on ``database_url``; ``url`` once it serves."""

    def __init__(
        self,
        database_url: str,
        tokens: Path,
        stale_after: float,
        cwd: Path,
        extra_env: dict[str, str] | None = None,
    ) -> None:
        env = cloud_env(
            cwd,
            None,  # the caller's tokens file (an admin and an edge token)
            HRC_DATABASE_URL=database_url,
            HRC_CLOUD_TOKENS_FILE=str(tokens),
            HRC_CLOUD_STALE_AFTER=str(stale_after),
            PYTHONPATH=str(Path(__file__).resolve().parents[2]),  # the checkout it is in
            **(extra_env or {}),
        )
        self.log = cwd / "hrc-cloud.log"  # its stderr (uvicorn's and the service's log)
        with self.log.open("w") as err:
            self.p = subprocess.Popen(
                [sys.executable, "-m", "hrc", "cloud", "--port", "0"],
                env=env,
                cwd=cwd,
                stdout=subprocess.PIPE,
                stderr=err,
                text=True,
            )
        self.url = ""
        for line in self.p.stdout:
            if line.startswith("HRC_CLOUD_URL="):
                self.url = line.strip().split("=", 1)[1]
                break
        if not self.url:
            raise RuntimeError(f"hrc cloud exited ({self.p.wait()}) before serving")
        threading.Thread(target=self.p.stdout.read, daemon=True).start()  # drain

    @property
    def address(self) -> tuple[str, int]:
        host, port = self.url.rsplit("//", 1)[1].rsplit(":", 1)
        return host, int(port)

    def kill(self) -> None:
        """SIGKILL: no shutdown, its PostgreSQL sessions end with its sockets."""
        self.p.send_signal(signal.SIGKILL)
        self.p.wait(15)

    def stop(self) -> None:
        if self.p.poll() is None:
            self.p.terminate()
            try:
                self.p.wait(15)
            except subprocess.TimeoutExpired:
                self.kill()


def prediction(cell: str, safety: str = "passing", edge: str = "edge-1") -> dict:
    """A wire prediction captured now (unique id)."""
    return {
        "id": uuid.uuid4().hex,
        "cell_id": cell,
        "camera_id": "cam-1",
        "edge_id": edge,
        "captured_at": datetime.now(UTC).isoformat(),
        "safety": {"label": safety, "confidence": 0.9},
        "action": {"label": "part_picking", "confidence": 0.9},
        "models": [
            {"name": "fusion", "version": "edge-v1-fp32", "sha256": "f0123456789a"},
            {"name": "safety", "version": "edge-v1-fp32", "sha256": "50123456789a"},
        ],
    }


def batch(*predictions: dict) -> dict:
    return {"predictions": list(predictions), "sent_at": datetime.now(UTC).isoformat()}


def owner_pid(store: Store, cell: str) -> int | None:
    """The pid of the ``hrc cloud`` process holding ``cell``'s lease (its lease connection's
    ``application_name`` is ``hrc-lease host:pid:random``); None while nobody holds it."""
    key = lock_key(cell) & 0xFFFFFFFFFFFFFFFF
    with store.engine.connect() as conn:
        name = conn.execute(
            text(
                "SELECT a.application_name FROM pg_locks l JOIN pg_stat_activity a "
                "ON a.pid = l.pid WHERE l.locktype = 'advisory' AND l.granted "
                "AND l.classid::bigint = :hi AND l.objid::bigint = :lo AND l.objsubid = 1"
            ),
            {"hi": key >> 32, "lo": key & 0xFFFFFFFF},
        ).scalar()
    if not name or not name.startswith("hrc-lease "):
        return None
    return int(name.split(" ", 1)[1].split(":")[1])


class Edges:
    """``n`` edges posting one prediction per cell per batch through ``url`` (a new
    connection per request, so a round-robin address spreads them), until ``stop()``."""

    def __init__(
        self, url: str, token: str, cells: list[str], n: int, interval: float = 0.0
    ) -> None:
        self.interval = interval
        self.accepted: list[str] = []
        self.refused = 0
        self.posted = 0
        self._stop = threading.Event()
        self._lock = threading.Lock()
        self._threads = [
            threading.Thread(target=self._post, args=(url, token, cells), daemon=True)
            for _ in range(n)
        ]
        self.started = time.monotonic()
        for t in self._threads:
            t.start()

    def _post(self, url: str, token: str, cells: list[str]) -> None:
        headers = {"Authorization": f"Bearer {token}", "Connection": "close"}
        while not self._stop.is_set():
            preds = [prediction(c) for c in cells]
            try:
                r = httpx.post(
                    f"{url}/v1/predictions", json=batch(*preds), headers=headers, timeout=10
                )
                ok = r.status_code == 200
            except httpx.HTTPError:
                ok = False
            with self._lock:
                self.posted += len(preds)
                if ok:
                    self.accepted.extend(p["id"] for p in preds)
                else:
                    self.refused += len(preds)
            # (after a refusal: the edge's own retry backoff, shortened)
            self._stop.wait(self.interval if ok else max(self.interval, 0.1))

    def stop(self) -> float:
        self._stop.set()
        for t in self._threads:
            t.join(15)
        return time.monotonic() - self.started


def stored_ids(url: str, admin: str, cells: list[str]) -> set[str]:
    """Every prediction id the audit trail holds for ``cells`` (newest 1000 per cell)."""
    out: set[str] = set()
    for cell in cells:
        r = httpx.get(
            f"{url}/v1/cells/{cell}/predictions?limit=1000",
            headers={"Authorization": f"Bearer {admin}"},
            timeout=10,
        )
        r.raise_for_status()
        out |= {e["prediction"]["id"] for e in r.json()["predictions"]}
    return out


def wait_for(check: Callable[[], object], timeout: float, interval: float = 0.01):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if value := check():
            return value
        time.sleep(interval)
    return None


def _summary(seconds: list[float]) -> dict[str, float | None]:
    """``n`` and, in ms, the p50, p95 (nearest rank, ``common.percentile``) and max."""
    if not seconds:
        return {"n": 0, "p50_ms": None, "p95_ms": None, "max_ms": None}
    return {
        "n": len(seconds),
        "p50_ms": round(1000 * percentile(seconds, 0.50), 2),
        "p95_ms": round(1000 * percentile(seconds, 0.95), 2),
        "max_ms": round(1000 * max(seconds), 2),
    }


def _cross_latency(owner: Replica, other: Replica, token: str, cell: str, n: int) -> dict:
    """POST to the owner; a long-poll on the other replica: seconds to each answer."""
    to_reply, to_other = [], []
    headers = {"Authorization": f"Bearer {token}"}
    c, poll = httpx.Client(headers=headers, timeout=30), httpx.Client(headers=headers, timeout=30)
    with c, poll:
        seq = c.get(f"{other.url}/v1/cells/{cell}/instruction").json()["seq"]
        for k in range(n):
            got: dict = {}

            def wait(after: int = seq, got: dict = got) -> None:
                r = poll.get(
                    f"{other.url}/v1/cells/{cell}/instruction", params={"after": after, "wait": 10}
                )
                got["t"], got["seq"] = time.monotonic(), r.json()["seq"]

            t = threading.Thread(target=wait)
            t.start()
            time.sleep(0.05)  # (the long-poll is waiting on the other replica by then)
            safety = "passing" if k % 2 else "observation"
            t0 = time.monotonic()
            r = c.post(f"{owner.url}/v1/predictions", json=batch(prediction(cell, safety)))
            t1 = time.monotonic()
            t.join(15)
            seq = r.json()["instructions"][0]["seq"]
            to_reply.append(t1 - t0)
            if got.get("seq", 0) >= seq:
                to_other.append(got["t"] - t0)
    return {"to_owner_reply": _summary(to_reply), "to_long_poll_on_other": _summary(to_other)}


def _robot(url, token, cell, epoch, t0, deadline, stops: dict, taken: dict) -> None:
    """A robot long-polling ``cell`` on ``url`` from ``t0`` (a kill) until an instruction
    of an owner epoch after ``epoch``: when it first read a stop, and that instruction."""
    headers = {"Authorization": f"Bearer {token}"}
    with httpx.Client(headers=headers, timeout=30) as c:
        last = 0
        while time.monotonic() < deadline:
            inst = c.get(
                f"{url}/v1/cells/{cell}/instruction", params={"after": last, "wait": 1}
            ).json()
            now = time.monotonic() - t0
            if inst["command"]["kind"] == "stop":
                stops.setdefault(cell, now)
            if inst["seq"] >> EPOCH_SHIFT > epoch:
                taken[cell] = now
                return
            last = max(last, inst["seq"])


def _issued_after(store: Store, cells: list[str], t0: float) -> float | None:
    """Seconds from ``t0`` (epoch time) until the last of ``cells`` got the first
    instruction of its new owner (its stored ``issued_at``: the server's own clock, on
    this box; the bench's busy client threads do not delay it)."""
    q = text(
        "SELECT h.issued_at FROM instruction_history h JOIN cell_leases l "
        "ON l.cell_id = h.cell_id WHERE h.cell_id = :c AND h.seq = l.epoch * 4294967296 + 1"
    )
    out = []
    with store.engine.connect() as conn:
        for cell in cells:
            at = conn.execute(q, {"c": cell}).scalar()
            if at is None:
                return None
            out.append(at.timestamp() - t0)
    return round(max(out), 3)


def _epoch(store: Store, cell: str) -> int:
    with store.engine.connect() as conn:
        return conn.execute(
            text("SELECT epoch FROM cell_leases WHERE cell_id = :c"), {"c": cell}
        ).scalar_one()


def _seq(url: str, token: str, cell: str) -> int:
    r = httpx.get(
        f"{url}/v1/cells/{cell}/instruction",
        headers={"Authorization": f"Bearer {token}"},
        timeout=10,
    )
    return r.json()["seq"]


def main(argv: list[str]) -> int:
    import argparse

    parser = argparse.ArgumentParser(prog="hrc bench replicas", description=__doc__.split("\n")[0])
    parser.add_argument(
        "--database-url", required=True, help="a PostgreSQL database of its own (tables dropped)"
    )
    parser.add_argument("--cells", type=int, default=8)
    parser.add_argument("--edges", type=int, default=4, help="edges posting at once")
    parser.add_argument("--seconds", type=float, default=10.0, help="ingestion before the kill")
    parser.add_argument("--latency-samples", type=int, default=50)
    parser.add_argument("--stale-after", type=float, default=2.0)
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--keep", action="store_true", help="keep the replicas' logs")
    args = parser.parse_args(argv)

    from cloud.store import metadata
    from cloud.tokens_file import new_token

    store = Store(args.database_url)
    metadata.drop_all(store.engine)
    cells = [f"cell-{i}" for i in range(1, args.cells + 1)]
    report: dict = {"machine": machine()}  # its load before the replicas start
    report.update(cells=args.cells, edges=args.edges, stale_after=args.stale_after)
    with ExitStack() as stack:
        if args.keep:
            tmp = tempfile.mkdtemp(prefix="hrc-bench-replicas-")
            report["logs"] = tmp
        else:
            tmp = stack.enter_context(tempfile.TemporaryDirectory(prefix="hrc-bench-replicas-"))
        tokens = Path(tmp) / "tokens.json"
        admin = new_token(tokens, role="admin", name="admin")
        edge = new_token(tokens, role="edge", name="edge")
        reps: list[Replica] = []
        lb = None
        try:
            for name in ("a", "b"):
                (Path(tmp) / name).mkdir()
                reps.append(Replica(args.database_url, tokens, args.stale_after, Path(tmp) / name))
            a, b = reps
            for i, cell in enumerate(cells):  # half the cells each
                httpx.post(
                    f"{reps[i % 2].url}/v1/predictions",
                    json=batch(prediction(cell)),
                    headers={"Authorization": f"Bearer {edge}"},
                    timeout=10,
                )
            report["latency"] = _cross_latency(a, b, admin, cells[0], args.latency_samples)
            lb = RoundRobin([a.address, b.address])
            edges = Edges(lb.url, edge, cells, args.edges)
            time.sleep(args.seconds)
            before, t_before = len(edges.accepted), time.monotonic()
            report["ingest_predictions_per_s"] = round(before / (t_before - edges.started), 1)
            mine = [c for c in cells if owner_pid(store, c) == a.p.pid]
            epochs = {c: _seq(b.url, admin, c) >> EPOCH_SHIFT for c in mine}  # a's, seen on b
            t_kill, killed_at = time.monotonic(), time.time()
            a.kill()
            stops, taken, freed = {}, {}, {}
            deadline = t_kill + 10 * args.stale_after
            robots = [
                threading.Thread(
                    target=_robot,
                    daemon=True,
                    args=(b.url, admin, c, epochs[c], t_kill, deadline, stops, taken),
                )
                for c in mine
            ]
            for t in robots:
                t.start()
            claimed: dict[str, float] = {}  # the new owner's epoch stored
            while len(claimed) < len(mine) and time.monotonic() < deadline:
                for cell in mine:
                    holder = None if cell in claimed else owner_pid(store, cell)
                    if cell not in freed and holder != a.p.pid:
                        freed[cell] = time.monotonic() - t_kill
                    if cell not in claimed and _epoch(store, cell) > epochs[cell]:
                        claimed[cell] = time.monotonic() - t_kill
                time.sleep(0.01)
            for t in robots:
                t.join()
            time.sleep(2.0)  # ingestion goes on after the takeover
            elapsed = edges.stop()
            report["takeover"] = {
                "cells_of_killed_replica": len(mine),
                "stop_seen_s_max": round(max(stops.values()), 3) if stops else None,
                "lease_free_s_max": round(max(freed.values()), 3) if freed else None,
                "claimed_s_max": round(max(claimed.values()), 3) if claimed else None,
                "first_instruction_issued_s_max": _issued_after(store, mine, killed_at),
                "robot_read_it_s_max": round(max(taken.values()), 3) if taken else None,
                "not_taken_over": len(mine) - len(claimed),
            }
            stored = stored_ids(b.url, admin, cells)
            report["ingest"] = {
                "seconds": round(elapsed, 1),
                "posted": edges.posted,
                "accepted": len(edges.accepted),
                "refused_then_retried": edges.refused,
                "accepted_but_not_stored": len(set(edges.accepted) - stored),
            }
        finally:
            if lb is not None:
                lb.close()
            for r in reps:
                r.stop()
            store.close()
    if args.json:
        print(json.dumps(report))
    else:
        print(machine_line(report.pop("machine")))
        for key, value in report.items():
            print(f"{key}: {json.dumps(value)}")
    return 0
