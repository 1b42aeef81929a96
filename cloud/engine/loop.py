"""The decision engine: the one thread that changes cell state, decides and publishes.

It never waits for the database. Requests hand it jobs through a bounded queue (bounded by
the predictions waiting: ``queue_size``; a job that does not fit is refused with
``OverloadedError``, counted, never queued). The writer thread (``cloud.engine.writer``) commits a
group of jobs at a time; only when a group's transaction has committed does the engine fold
its new predictions into the cells' states, derive, publish, and resolve the jobs' futures
(a POST is acknowledged after a durable commit, and its reply is never ahead of a read).
The engine also wakes at the earliest freshness deadline of any cell and derives from
memory: a cell whose perception goes stale gets its stop within milliseconds, published at
once, persisted best-effort (``Owed``), whether or not the database answers. A latch is the
exception: it is written at once (no linger), and the stop that latched is published when
it is stored, or after ``_LATCH_WAIT`` if the database does not answer (the cell then stays
stopped until its latch is stored; ``cloud.engine.cellbook``). A POST whose predictions
latched is answered when that stop is published.

Ownership (``cloud.engine.lease``): the engine decides only cells it owns; seq is
``epoch * 2**32 + n`` (``cloud.engine.records``), so it is strictly increasing per cell across
restarts and owners. A cell another engine owns is answered with a ``not_owner`` stop.
"""

from __future__ import annotations

import logging
import queue
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import Future, InvalidStateError
from dataclasses import dataclass, field

from cloud.cells import CellsConfig
from cloud.clock import server_now
from cloud.decide import id3
from cloud.decide.cdm import PAPER_RULES, RuleTable
from cloud.decide.decision import no_data_instruction
from cloud.decide.planner import TABLE_V, Planner
from cloud.engine import records
from cloud.engine.cellbook import CellBook
from cloud.engine.jobs import Ack, Control, Ingest, IngestResult, Versions, ack_refusal
from cloud.engine.lease import Lease, open_lease
from cloud.engine.versions import load_versions
from cloud.engine.writer import Batch, Outcome, Owed, Writer
from cloud.errors import NotOwnerError, OverloadedError
from cloud.metrics import Metrics
from cloud.settings import Settings
from cloud.store import Store
from shared.messages import Instruction, Prediction

__all__ = ["Engine", "IngestResult"]

log = logging.getLogger(__name__)
_RETRY_MIN, _RETRY_MAX = 0.2, 2.0  # seconds between retries of owed writes after a failure
_STOP_WITHIN = 4.0  # seconds a stop waits for the last writes
# Owed writes alone wait this long for a batch of requests to ride along with (one commit,
# one fsync, instead of one more per request); never longer.
_OWED_LINGER = 0.05
# How long a latching stop waits for its latch to be stored before it is published anyway
# (a slow or locked database must not delay a stop for long).
_LATCH_WAIT = 0.5
_TICK = 1.0  # seconds: the longest the thread waits for a message (its heartbeat's period)


@dataclass
class _Done:
    jobs: list
    owed: Owed
    future: Future = field(default_factory=Future)


@dataclass
class _Lease:
    lost: set[str] = field(default_factory=set)
    gained: dict[str, int] = field(default_factory=dict)
    wanted: set[str] = field(default_factory=set)  # cells another replica was heard deciding


@dataclass
class _Reload:
    rules: RuleTable
    planner: Planner


_STOP = object()


class Engine:
    """Owns the cells' states, the current rules and planner; see the module docstring."""

    def __init__(
        self,
        store: Store,
        settings: Settings,
        cells: CellsConfig,
        metrics: Metrics,
        publish: Callable[[list[Instruction]], None],
        clock: Callable[[], float] = server_now,
        lease: Lease | None = None,
    ) -> None:
        self._store = store
        self._settings = settings
        self._cells = cells
        self._metrics = metrics
        self._publish = publish
        self._clock = clock
        self.lease = lease
        self.book: CellBook | None = None  # made by start(), with the lease
        self._queue: queue.SimpleQueue = queue.SimpleQueue()
        self._pending = 0  # predictions (other jobs count 1) queued, under _lock
        self._lock = threading.Lock()
        self._thread: threading.Thread | None = None
        self._writer: Writer | None = None
        self._backlog: list = []
        self._deferred: list = []  # (job, result): answered once their cells' holds end
        self._inflight: _Done | None = None
        self._inflight_since = 0.0  # monotonic
        self._owed = Owed()
        self._retry_at = 0.0  # monotonic: owed writes wait until then after a failure
        self._owed_since: float | None = None  # monotonic: when the oldest owed write arose
        self._contested_view: frozenset[str] = frozenset()  # for the lease keeper
        self._retry_delay = _RETRY_MIN
        self.write_error: str | None = None  # the last batch failed (why, for the log)
        self.heartbeat = time.monotonic()  # the thread's last turn (the supervisor reads it)
        self.rules: RuleTable = RuleTable(1, PAPER_RULES)
        self.planner: Planner = Planner.trained(1, TABLE_V)
        #: more reasons not to be ready (e.g. the replica relay's), each None when fine
        self.problems: list[Callable[[], str | None]] = []
        #: called (engine thread, must not block) after a new rules or planner version was
        #: stored here: the replica relay tells the other replicas
        self.on_versions_stored: Callable[[], None] | None = None
        metrics.queue_depth.set_function(lambda: self._pending)
        metrics.cells.set_function(lambda: len(self.book.states) if self.book else 0)
        metrics.cells_not_owned.set_function(lambda: len(self.book.contested) if self.book else 0)
        metrics.writes_owed.set_function(lambda: len(self._owed.instructions))

    # ---- life cycle (called from the app's lifespan) ------------------------------------

    def start(self) -> list[Instruction]:
        """Load versions, claim the known cells (stored, ever claimed, configured, latched),
        give every owned cell its first instruction of the new epoch (no fresh perception
        yet: a stop), start the threads. Returns the current instruction of every known
        cell."""
        self.rules, self.planner = load_versions(self._store)
        if self.lease is None:
            self.lease = open_lease(self._store, self._settings.stale_after)
        self.book = CellBook(
            self._settings,
            self._cells,
            self.lease,
            self._metrics,
            self._owed,
            self._publish,
            lambda: (self.rules, self.planner),
            self._clock,
        )
        known = {i.cell_id for i in self._store.load_instructions()}
        known |= records.claimed_cells(self._store)
        known |= set(self._cells.named) | set(records.load_latches(self._store))
        changed = self.book.take(self.lease.claim(sorted(known)))
        with self._store.transaction() as conn:
            self._store.save_instructions(conn, changed)
        self.book.emit(changed)
        self._owed.take()  # stored just now
        self._contested_view = frozenset(self.book.contested)
        self._writer = Writer(self._store, self.lease)
        self.lease.start_keeper(self._wanted, self._on_lost, self._on_gained)
        self._thread = threading.Thread(target=self._run, name="hrc-engine", daemon=True)
        self._thread.start()
        return [*changed, *(self.current(c) for c in sorted(self.book.contested))]

    def stop(self, timeout: float = 5.0) -> None:
        """Stop the thread after one last try (within ``timeout``) to store what is owed."""
        if self._thread is not None:
            self._queue.put(_STOP)
            self._thread.join(timeout + 1)
            self._thread = None
        if self._writer is not None:
            self._writer.close(wait=False)
        if self.lease is not None:
            self.lease.close()

    @property
    def alive(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    def problem(self) -> str | None:
        """Why the engine is not ready (None: ready); never a database's own message."""
        if not self.alive:
            return "engine stopped"
        if self.lease is not None and self.lease.problem:
            return self.lease.problem
        stalled = time.monotonic() - self._inflight_since > self._settings.stale_after
        if self._inflight is not None and stalled:
            return "database writes are stalled"
        if self.write_error is not None:
            return "database writes are failing"
        return next((p for check in self.problems if (p := check())), None)

    # ---- submitting (any thread) ---------------------------------------------------------

    def _submit(self, job, weight: int) -> Future:
        with self._lock:
            if self._pending + weight > self._settings.queue_size and self._pending > 0:
                raise OverloadedError(
                    f"engine queue full ({self._pending} predictions waiting, limit "
                    f"{self._settings.queue_size}); retry later"
                )
            self._pending += weight
        self._queue.put(job)
        return job.future

    def ingest(
        self,
        predictions: Sequence[Prediction],
        captured: Sequence[float] | None = None,
        received: float | None = None,
    ) -> Future:
        """Queue a batch; ``captured`` are the capture times on the server's clock (default:
        ``received``). The future's result is an ``IngestResult``."""
        received = self._clock() if received is None else received
        captured = [received] * len(predictions) if captured is None else list(captured)
        return self._submit(Ingest(predictions, captured, received), len(predictions))

    def replace_rules(self, rules: Mapping, actor: str = "system") -> Future:
        """Queue a new CDM table; the future's result is the stored ``RuleTable``. The new
        version is recorded as made by ``actor``."""
        table = RuleTable(self.rules.version + 1, rules)
        return self._submit(Control(rules=table, actor=actor), 1)

    def replace_examples(self, examples: list[id3.Example], actor: str = "system") -> Future:
        """Queue new planner examples; the future's result is the retrained ``Planner``. The
        new version is recorded as made by ``actor``."""
        return self._submit(Control(examples=examples, actor=actor), 1)

    def acknowledge(self, cell_id: str, by: str) -> Future:
        """Queue the release of a cell's latched stop; the result is its new instruction."""
        return self._submit(Ack(cell_id, by), 1)

    def current(self, cell_id: str) -> Instruction:
        if self.book is None:
            return no_data_instruction(cell_id, self._clock(), self._settings.stale_after)
        return self.book.current(cell_id)

    # ---- lease events (the lease keeper's thread) ------------------------------------------

    def _wanted(self) -> set[str]:
        return set(self._contested_view)  # (the keeper's thread: a snapshot, never the set)

    def _on_lost(self, cells: set[str]) -> None:
        self._queue.put(_Lease(lost=set(cells)))

    def _on_gained(self, epochs: dict[str, int]) -> None:
        self._queue.put(_Lease(gained=dict(epochs)))

    # ---- other replicas (the replica relay's thread) ---------------------------------------

    def want(self, cells: set[str]) -> None:
        """Cells another replica decides: wanted here, so the lease keeper takes each one
        over when its owner goes."""
        self._queue.put(_Lease(wanted=set(cells)))

    def reload_versions(self) -> None:
        """Another replica stored a rules or planner version: read it (this thread) and
        decide with it (the engine thread) if it is newer."""
        rules, planner = load_versions(self._store)
        self._queue.put(_Reload(rules, planner))

    # ---- the thread ------------------------------------------------------------------------

    def _run(self) -> None:
        stopping, deadline = False, 0.0
        while True:
            self.heartbeat = time.monotonic()
            try:
                msgs = self._take()
            except Exception:  # a bug must not kill the thread that issues stops
                self._unexpected("taking messages")
                msgs = []
                time.sleep(0.01)  # (not a hot loop while it keeps failing)
            for msg in msgs:
                if msg is _STOP:
                    stopping, deadline = True, time.monotonic() + _STOP_WITHIN
                    continue
                try:
                    self._handle(msg)
                except Exception as exc:  # one bad message: counted, logged, answered
                    self._unexpected(f"handling {type(msg).__name__}")
                    self._fail_message(msg, exc)
            try:
                self._release_overdue()
                self.book.expire(self._clock())
                if self._contested_view != self.book.contested:
                    self._contested_view = frozenset(self.book.contested)
                if self._inflight is None:
                    self._dispatch(force=stopping)
            except Exception:  # a bug must not kill the thread that issues stops
                self._unexpected("deriving")
            if stopping:
                late = time.monotonic() > deadline
                if self._inflight is None and (not self._owed or late):
                    if self._owed:
                        n = len(self._owed.instructions)
                        log.error("engine: stopping, %d instructions not stored", n)
                    self._end_holds()
                    self._fail_backlog()
                    return
                if late:
                    log.error("engine: stopping with a database write still in flight")
                    self._end_holds()
                    self._fail_backlog()
                    return

    def _handle(self, msg) -> None:
        if isinstance(msg, _Done):
            self._finish(msg)
        elif isinstance(msg, _Lease):
            self.book.contest(msg.lost)
            self.book.gained(msg.gained)
            self.book.want(msg.wanted)
        elif isinstance(msg, _Reload):
            self._reload(msg)
        else:
            self._receive(msg)

    def _unexpected(self, what: str) -> None:
        self._metrics.engine_errors.inc()
        log.exception("engine: unexpected error %s", what)

    def _fail_message(self, msg, exc: Exception) -> None:
        """The requests of a message that raised get that error, not a wait to their
        deadline (a finished batch's jobs, or the job itself)."""
        jobs = msg.jobs if isinstance(msg, _Done) else [msg] if hasattr(msg, "future") else []
        if isinstance(msg, _Done):
            self._inflight = None
        for job in jobs:
            try:
                if not job.future.done():
                    self._resolve(job, exc=exc)
            except Exception:
                log.exception("engine: could not answer a failed request")

    def _take(self) -> list:
        timeout = _TICK  # at least one turn a second: the heartbeat the supervisor reads
        deadline = self.book.next_deadline
        if deadline is not None:
            t = max(0.0, deadline - self._clock())
            timeout = t if timeout is None else min(timeout, t)
        if self._owed and self._inflight is None:
            t = max(0.0, self._owed_due_at() - time.monotonic())
            timeout = t if timeout is None else min(timeout, t)
        if (began := self.book.hold_began) is not None:
            t = max(0.0, began + _LATCH_WAIT - time.monotonic())
            timeout = t if timeout is None else min(timeout, t)
        try:
            first = self._queue.get(timeout=timeout)
        except queue.Empty:
            return []
        msgs = [first]
        while len(msgs) < 10_000:
            try:
                msgs.append(self._queue.get_nowait())
            except queue.Empty:
                break
        return msgs

    def _receive(self, job) -> None:
        cells = job.cells()
        refused = sorted(c for c in cells if c in self.book.contested)
        if refused:
            self._resolve(job, exc=NotOwnerError(refused))
        elif isinstance(job, Ack) and (
            why := ack_refusal(
                job, self.book.states, self.book.context, self._clock(), self.book.unstored
            )
        ):
            self._resolve(job, exc=why)
        else:
            self._backlog.append(job)

    def _dispatch(self, force: bool = False) -> None:
        """Hand the writer the jobs waiting and what is owed (one batch)."""
        jobs, works, weight = [], [], 0
        seen: set[str] = set()
        versions = Versions(self.rules.version, self.planner.version)
        while self._backlog and weight < self._settings.group_max_predictions:
            job = self._backlog.pop(0)
            if not job.future.set_running_or_notify_cancel():
                self._release(job)  # the request gave up waiting before we began
                continue
            try:
                work = job.work(self._store, seen, self._settings.stale_after, versions)
            except Exception as exc:  # e.g. examples that cannot be trained
                self._resolve(job, exc=exc)
                continue
            jobs.append(job)
            works.append(work)
            weight += job.weight
        now = time.monotonic()
        # a latch goes at once: its stop waits for it
        owed_due = bool(self._owed) and (
            force
            or (
                now >= self._retry_at
                and (bool(works) or bool(self._owed.latches) or now >= self._owed_due_at())
            )
        )
        if not works and not owed_due:
            return
        owed = Owed()
        if owed_due:
            owed, self._owed_since = self._owed.take(), None
        claims = {c for w in works for c in w.cells if not self.lease.owns(c)}
        done = _Done(jobs, owed)
        self._inflight, self._inflight_since = done, time.monotonic()
        future = self._writer.submit(Batch(claims, owed, works))
        future.add_done_callback(lambda f: self._queue.put(_Done(jobs, owed, f)))

    def _owed_due_at(self) -> float:
        """When owed writes go on their own (monotonic)."""
        if self._owed_since is None:
            self._owed_since = time.monotonic()
        return max(self._retry_at, self._owed_since + _OWED_LINGER)

    def _finish(self, done: _Done) -> None:
        self._inflight = None
        self._metrics.group_seconds.observe(time.monotonic() - self._inflight_since)
        try:
            outcome: Outcome = done.future.result()
        except Exception as exc:  # the writer itself broke (a bug), or shut down
            log.exception("engine: writer failed")
            outcome = Outcome({}, exc, [exc] * len(done.jobs))
        self.book.contest({c for c, epoch in outcome.claimed.items() if epoch is None})
        if outcome.owed_error is not None:
            self._owed.restore(done.owed)
            # not storable now: the stops that waited are published, the cells stay stopped
            self.book.release(set(done.owed.latches))
        else:
            self.book.latches_stored(set(done.owed.latches))
        if outcome.failed:
            self._metrics.write_failures.inc()
            self.write_error = "database writes are failing"
            self._retry_at = time.monotonic() + self._retry_delay
            self._retry_delay = min(_RETRY_MAX, self._retry_delay * 2)
        else:
            self.write_error = None
            self._retry_delay = _RETRY_MIN
        now = self._clock()
        touched: set[str] = set()
        rederive_all = False
        for job, result in zip(done.jobs, outcome.results, strict=True):
            if isinstance(result, Exception):
                continue
            if isinstance(job, Ingest):
                touched |= self.book.apply(job, result)
            elif isinstance(job, Control):
                self.rules, self.planner = job.commit(self.rules, self.planner)
                rederive_all = True
                if self.on_versions_stored is not None:
                    self.on_versions_stored()
            elif isinstance(job, Ack) and job.cell_id in self.book.states:
                self.book.states[job.cell_id].latched_seq = None
                self._owed.latches.pop(job.cell_id, None)  # the ack deleted the row
                touched.add(job.cell_id)
        states = self.book.states
        cells = set(states) if rederive_all else touched & set(states)
        self.book.emit([i for c in sorted(cells) if (i := self.book.rederive(states[c], now))])
        held = self.book.held
        for job, result in zip(done.jobs, outcome.results, strict=True):
            if isinstance(result, Exception):
                self._resolve(job, exc=result)
            elif isinstance(job, Ingest) and job.cells() & held:
                self._deferred.append((job, result))  # its answer shows the stop it caused
            elif isinstance(job, Ingest):
                self._resolve(job, job.result(result, self.current))
            elif isinstance(job, Control):
                self._resolve(job, job.value())
            else:
                self._resolve(job, self.current(job.cell_id))

    # ---- helpers (engine thread only) -----------------------------------------------------

    def _release_overdue(self) -> None:
        """Publish the stops that waited ``_LATCH_WAIT`` for their latches to be stored (the
        latches stay owed); answer the requests that waited for them."""
        now = time.monotonic()
        began = self.book.hold_began
        if began is not None and now >= began + _LATCH_WAIT:
            self.book.release(self.book.overdue(now - _LATCH_WAIT))
        if self._deferred:
            held = self.book.held
            waiting = []
            for job, result in self._deferred:
                if job.cells() & held:
                    waiting.append((job, result))
                else:
                    self._resolve(job, job.result(result, self.current))
            self._deferred = waiting

    def _end_holds(self) -> None:
        self.book.release(self.book.held)
        self._release_overdue()

    def _reload(self, msg: _Reload) -> None:
        newer = False
        if msg.rules.version > self.rules.version:
            self.rules, newer = msg.rules, True
        if msg.planner.version > self.planner.version:
            self.planner, newer = msg.planner, True
        if newer:
            now = self._clock()
            states = self.book.states
            self.book.emit([i for c in sorted(states) if (i := self.book.rederive(states[c], now))])

    def _resolve(self, job, result=None, exc: Exception | None = None) -> None:
        try:
            if exc is not None:
                job.future.set_exception(exc)
            else:
                job.future.set_result(result)
        except InvalidStateError:
            pass  # the request gave up (its deadline) and cancelled it
        self._release(job)

    def _release(self, job) -> None:
        with self._lock:
            self._pending -= job.weight

    def _fail_backlog(self) -> None:
        for job in self._backlog:
            if job.future.set_running_or_notify_cancel():
                self._resolve(job, exc=OverloadedError("the service is shutting down; retry"))
            else:
                self._release(job)
        self._backlog.clear()
