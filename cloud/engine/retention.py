"""Retention: a background thread deletes predictions and instruction history older than
``retention_days`` (docs/cloud.md, "Retention").

What stays, whatever its age: every per-cell table (each cell's latest instruction, owner
epochs, telemetry seen, latches, acknowledgements: what seq continuity, a restart and a
PostgreSQL takeover read, ``cloud.engine.records``), the rule and planner versions and who
stored them. For a cell with an unacknowledged latch, retention counts back from the latch
instead of from now: the predictions its stop rests on, and those before it, stay until it is
acknowledged; so does the history row of the stop that latched.

It never holds the engine up: its own pooled connections (never the writer's), rows found by
a read in (time, num) order on an index, then deleted by primary key in one short transaction
of at most ``batch`` rows, with ``pause`` seconds between two (the writer's transactions go
between; on SQLite they wait at most one batch for the file's write lock). On SQLite it then
gives the freed pages back in small steps where the file allows it (incremental auto_vacuum,
set in new files by ``cloud.store``); it never runs VACUUM. Replicas on one PostgreSQL
database prune one at a time (a transaction-level advisory lock per batch).
"""

from __future__ import annotations

import hashlib
import logging
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from datetime import UTC, datetime, timedelta
from typing import Any

from sqlalchemy import Column, Row, Table, delete, select, text, tuple_

from cloud.errors import StoreError
from cloud.metrics import Metrics
from cloud.settings import Settings
from cloud.store import Store, aware, cell_latches, instruction_history, predictions

__all__ = ["Pruner"]

log = logging.getLogger(__name__)

#: The advisory lock replicas share while one prunes (its own namespace, never a cell's key).
_LOCK_KEY = int.from_bytes(hashlib.sha256(b"hrc-retention\0").digest()[:8], "big", signed=True)
#: Pages given back to the file system per step on SQLite (4 KiB each by default).
_VACUUM_PAGES = 256


@dataclass(frozen=True)
class _Latch:
    seq: int
    at: datetime


@dataclass(frozen=True)
class _Walk:
    table: Table
    at: Column[Any]  # the row's age: when it was received / issued (server clock)
    keep: Callable[[Row[Any], dict[str, _Latch]], bool]


def _keep_prediction(retention: timedelta) -> Callable[[Row[Any], dict[str, _Latch]], bool]:
    def keep(row: Row[Any], latches: dict[str, _Latch]) -> bool:
        latch = latches.get(row.cell_id)
        return latch is not None and aware(row.at) >= latch.at - retention

    return keep


def _keep_history(row: Row[Any], latches: dict[str, _Latch]) -> bool:
    latch = latches.get(row.cell_id)
    return latch is not None and latch.seq == row.seq


class Pruner:
    """Prunes ``store`` every ``every`` seconds (``start``); ``prune`` is one pass."""

    def __init__(
        self,
        store: Store,
        metrics: Metrics,
        *,
        retention: float,
        batch: int = 1000,
        pause: float = 0.05,
        every: float = 3600.0,
        clock: Callable[[], float] = time.time,
    ) -> None:
        if batch < 1:
            raise ValueError(f"batch must be at least 1 row, got {batch}")
        self._store = store
        self._metrics = metrics
        self.retention = retention  # seconds; 0 keeps everything
        self.batch = batch
        self.pause = pause
        self.every = every
        self._clock = clock
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        delta = timedelta(seconds=retention)
        self._walks = (
            _Walk(predictions, predictions.c.received_at, _keep_prediction(delta)),
            _Walk(instruction_history, instruction_history.c.issued_at, _keep_history),
        )

    @classmethod
    def from_settings(cls, store: Store, metrics: Metrics, settings: Settings) -> Pruner:
        return cls(
            store,
            metrics,
            retention=settings.retention_days * 86400.0,
            batch=settings.retention_batch,
            pause=settings.retention_pause,
            every=settings.retention_every,
        )

    # ---- the thread ----------------------------------------------------------------------

    def start(self) -> None:
        if self.retention <= 0 or self._thread is not None:
            return
        self._thread = threading.Thread(target=self._run, name="hrc-retention", daemon=True)
        self._thread.start()

    def close(self, timeout: float = 5.0) -> None:
        """Stop after the batch in progress (if any)."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout)
            self._thread = None

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                self.prune()
            except StoreError as exc:
                self._metrics.prune_failures.inc()
                log.error("retention: pruning stopped, retried in %.0f s: %s", self.every, exc)
            except Exception:  # a bug must not end pruning for the process's life
                self._metrics.prune_failures.inc()
                log.exception("retention: unexpected error")
            self._stop.wait(self.every)

    # ---- one pass ------------------------------------------------------------------------

    def prune(self) -> dict[str, int]:
        """Delete what aged out; the rows deleted per table. ``StoreError`` when the database
        fails (what was deleted until then stays deleted)."""
        if self.retention <= 0:
            return {}
        cutoff = datetime.fromtimestamp(self._clock() - self.retention, UTC)
        latches = self._latches()
        done: dict[str, int] = {}
        for walk in self._walks:
            n = self._walk(walk, cutoff, latches)
            if n is None:
                log.info("retention: another replica is pruning; this pass ends")
                break
            done[walk.table.name] = n
        if done.get("predictions") or done.get("instruction_history"):
            log.info("retention: pruned %s (older than %s)", done, cutoff.isoformat())
            if self._store.dialect == "sqlite":
                self._give_pages_back()
        return done

    def _latches(self) -> dict[str, _Latch]:
        c = cell_latches.c
        with self._store.reading("reading latches for retention") as conn:
            rows = conn.execute(select(c.cell_id, c.seq, c.latched_at)).all()
        return {cell: _Latch(seq, aware(at)) for cell, seq, at in rows}

    def _walk(self, walk: _Walk, cutoff: datetime, latches: dict[str, _Latch]) -> int | None:
        """Delete ``walk.table``'s rows older than ``cutoff`` that need not stay, oldest first,
        one batch per transaction; None when another replica holds the pruning lock."""
        c = walk.table.c
        columns = [c.num, c.cell_id, walk.at.label("at")]
        if "seq" in c:
            columns.append(c.seq)
        total = 0
        after: tuple[datetime, int] | None = None
        while not self._stop.is_set():
            q = select(*columns).where(walk.at < cutoff)
            if after is not None:  # past the rows kept or deleted so far
                q = q.where(tuple_(walk.at, c.num) > tuple_(*after))
            q = q.order_by(walk.at, c.num).limit(self.batch)
            with self._store.reading(f"reading old {walk.table.name}") as conn:
                rows = conn.execute(q).all()
            if not rows:
                break
            after = (rows[-1].at, rows[-1].num)
            doomed = [r.num for r in rows if not walk.keep(r, latches)]
            if doomed:
                n = self._delete(walk.table, doomed)
                if n is None:
                    return None
                total += n
                self._metrics.pruned.labels(walk.table.name).inc(n)
            if len(rows) < self.batch:
                break
            self._stop.wait(self.pause)
        return total

    def _delete(self, table: Table, nums: list[int]) -> int | None:
        what = f"pruning {table.name}"
        with self._store.translate_errors(what), self._store.engine.begin() as conn:
            if self._store.dialect == "postgresql":
                got = conn.execute(
                    text("SELECT pg_try_advisory_xact_lock(:k)"), {"k": _LOCK_KEY}
                ).scalar()
                if not got:
                    return None
            if self._store.fence is not None:  # a fenced-off engine deletes nothing either
                self._store.fence(conn)
            return int(conn.execute(delete(table).where(table.c.num.in_(nums))).rowcount)

    def _give_pages_back(self) -> None:
        """Truncate the SQLite file by its free pages, a few at a time, where the file was
        made with incremental auto_vacuum (an older file keeps them for its next rows)."""
        steps: int | None = None  # bounded by the free pages at the start
        with self._store.translate_errors("giving pages back"):
            while not self._stop.is_set() and (steps is None or steps > 0):
                with self._store.engine.connect() as conn:
                    if conn.exec_driver_sql("PRAGMA auto_vacuum").scalar() != 2:
                        return
                    free = int(conn.exec_driver_sql("PRAGMA freelist_count").scalar() or 0)
                    if not free:
                        return
                    if steps is None:
                        steps = -(-free // _VACUUM_PAGES)
                    steps -= 1
                    # as a script: a plain execute() steps the pragma once, one page
                    raw: Any = conn.connection.dbapi_connection  # sqlite3's own connection
                    raw.executescript(f"PRAGMA incremental_vacuum({_VACUUM_PAGES});")
                self._stop.wait(self.pause)
