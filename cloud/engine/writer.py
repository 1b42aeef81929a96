"""The database writer: one thread that does every write the decision engine needs, so that
a slow, locked or unreachable database never delays a decision (DESIGN.md section 8: stops
caused by staleness are published from memory).

The engine hands it a ``Batch`` at a time and gets an ``Outcome`` back (as a message on its
own queue). A batch is, in this order: the cells to claim first (``cloud.engine.lease``), the
best-effort writes still owed (``Owed``: instructions, late marks, telemetry seen, latches),
and the requests' own writes (``Work``: new predictions, a rules or planner version, an
acknowledgement), all in one transaction. When that transaction fails, the owed writes and
then every request are retried one transaction each, so one bad request fails alone.
A request's result is only handed back after its transaction committed (durably: SQLite
runs with ``synchronous=FULL``), which is when the edge may delete what it sent.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import Any

from sqlalchemy import Connection

from cloud.engine import records
from cloud.engine.lease import Lease
from cloud.errors import FencedError, NotOwnerError, StoreError
from cloud.store import Store
from shared.messages import Instruction

__all__ = ["Batch", "Outcome", "Owed", "Work", "Writer"]

log = logging.getLogger(__name__)


@dataclass
class Owed:
    """Writes the engine owes the database; lost in a crash, repaired by the next ones."""

    instructions: dict[str, Instruction] = field(default_factory=dict)
    late: list[str] = field(default_factory=list)
    telemetry: set[str] = field(default_factory=set)
    latches: dict[str, int] = field(default_factory=dict)

    def __bool__(self) -> bool:
        return bool(self.instructions or self.late or self.telemetry or self.latches)

    def take(self) -> Owed:
        """Everything owed, leaving this empty."""
        taken = Owed(self.instructions, self.late, self.telemetry, self.latches)
        self.instructions, self.late, self.telemetry, self.latches = {}, [], set(), {}
        return taken

    def restore(self, failed: Owed) -> None:
        """Put back what a failed batch did not write (newer instructions win)."""
        for cell, inst in failed.instructions.items():
            mine = self.instructions.get(cell)
            if mine is None or mine.seq < inst.seq:
                self.instructions[cell] = inst
        self.late = failed.late + self.late
        self.telemetry |= failed.telemetry
        self.latches = {**failed.latches, **self.latches}

    def write(self, store: Store, conn: Connection) -> None:
        store.save_instructions(conn, self.instructions.values())
        store.mark_late(conn, self.late)
        records.add_telemetry_seen(conn, self.telemetry)
        records.set_latches(conn, self.latches)


@dataclass
class Work:
    """One request's writes. ``cells`` must be owned (claimed) before it runs."""

    write: Callable[[Connection], Any]
    cells: frozenset[str] = frozenset()


@dataclass
class Batch:
    claims: set[str]
    owed: Owed
    works: list[Work]


@dataclass
class Outcome:
    claimed: dict[str, int | None]  # the claims' results (epoch, or None: owned elsewhere)
    owed_error: Exception | None  # None: the owed writes are stored
    results: list[Any]  # per work: its write's result, or the exception that failed it

    @property
    def failed(self) -> bool:
        return self.owed_error is not None or any(isinstance(r, StoreError) for r in self.results)


class Writer:
    """The single writer thread (a one-worker executor)."""

    def __init__(self, store: Store, lease: Lease) -> None:
        self._store = store
        self._lease = lease
        self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="hrc-writer")

    def submit(self, batch: Batch) -> Future[Outcome]:
        return self._pool.submit(self._run, batch)

    def close(self, wait: bool) -> None:
        self._pool.shutdown(wait=wait, cancel_futures=True)

    def _run(self, batch: Batch) -> Outcome:
        claimed: dict[str, int | None] = {}
        claim_error: Exception | None = None
        if batch.claims:
            try:
                claimed = self._lease.claim(batch.claims)
            except Exception as exc:
                claim_error = exc
        results: list[Any] = [None] * len(batch.works)
        runnable = []
        for i, work in enumerate(batch.works):
            refused = sorted(c for c in work.cells if claimed.get(c, 0) is None)
            if refused:
                results[i] = NotOwnerError(refused)
            elif claim_error is not None and work.cells & batch.claims:
                results[i] = claim_error
            else:
                runnable.append(i)
        writes = {i: self._fenced(batch.works[i]) for i in runnable}
        owed_error = batch_error = None
        try:
            with self._store.transaction() as conn:
                if batch.owed:
                    batch.owed.write(self._store, conn)
                done = [(i, writes[i](conn)) for i in runnable]
            for i, value in done:
                results[i] = value
        except Exception as exc:
            batch_error = exc
            if not isinstance(exc, FencedError):
                self._log(exc, "a batch")
            if batch.owed:
                owed_error = self._alone(lambda conn: batch.owed.write(self._store, conn))
                owed_error = owed_error if isinstance(owed_error, Exception) else None
            alone = len(runnable) > 1 or bool(batch.owed)  # else ``exc`` was that one's error
            for i in runnable:
                results[i] = self._alone(writes[i]) if alone else exc
        for r in [*results, owed_error, claim_error, batch_error]:  # (a fence stops any)
            if isinstance(r, FencedError):
                self._lease.forget(r.cells)
                claimed.update(dict.fromkeys(r.cells))
        return Outcome(claimed, owed_error, results)

    def _fenced(self, work: Work) -> Callable[[Connection], Any]:
        """``work.write``, first checking in its transaction that its cells are still ours
        (where the lease says ownership can change under us)."""
        if not (self._lease.fencing and work.cells):
            return work.write

        def write(conn: Connection) -> Any:
            lost = records.fenced(conn, {c: self._lease.epoch(c) for c in work.cells})
            if lost:
                raise FencedError(sorted(lost))
            return work.write(conn)

        return write

    def _alone(self, write: Callable[[Connection], Any]) -> Any:
        try:
            with self._store.transaction() as conn:
                return write(conn)
        except FencedError as exc:
            return exc
        except Exception as exc:
            self._log(exc, "a write")
            return exc

    @staticmethod
    def _log(exc: Exception, what: str) -> None:
        if isinstance(exc, StoreError):
            log.error("writer: %s failed: %s", what, exc)
        else:
            log.exception("writer: unexpected error in %s", what)
