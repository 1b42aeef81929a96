"""The decision engine: the one thread that changes cell state, decides, and writes.

Requests hand it jobs through a bounded queue (bounded by the predictions waiting:
``queue_size``; a job that does not fit is refused with ``OverloadedError``, counted, never
queued). The thread takes every job waiting (up to ``group_max_predictions``) and handles
them as one group in one database transaction: insert the predictions whose id is new,
fold them into clones of the cells' states, derive the instructions, save the changed ones,
commit; only then do the clones become the live state and the changes get published. It
also wakes at the earliest freshness deadline of any cell, so a cell whose perception goes
stale is given its stop within milliseconds even when nobody posts or reads.
"""

from __future__ import annotations

import heapq
import logging
import queue
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import Future
from dataclasses import dataclass, field
from datetime import UTC, datetime

from cloud import id3
from cloud.cdm import PAPER_RULES, RuleTable, softened
from cloud.cells import CellsConfig, CellState
from cloud.decision import Context, derive, issue, no_data_instruction, same_decision
from cloud.errors import OverloadedError, StoreError
from cloud.metrics import Metrics
from cloud.planner import TABLE_V, Planner
from cloud.settings import Settings
from cloud.store import Store
from shared.messages import Instruction, Prediction

__all__ = ["Engine", "IngestResult"]

log = logging.getLogger(__name__)
_RETRY_AFTER_ERROR = 0.2  # seconds before deadlines missed by a failed commit are retried


@dataclass(frozen=True)
class IngestResult:
    accepted: int
    duplicates: int
    late: int
    instructions: list[Instruction]


@dataclass
class _Ingest:
    predictions: Sequence[Prediction]
    received: float
    future: Future = field(default_factory=Future)


@dataclass
class _Control:
    rules: RuleTable | None = None  # version is assigned by the engine
    examples: list[id3.Example] | None = None
    future: Future = field(default_factory=Future)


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
        clock: Callable[[], float] = time.time,
    ) -> None:
        self._store = store
        self._settings = settings
        self._cells = cells
        self._metrics = metrics
        self._publish = publish
        self._clock = clock
        self._states: dict[str, CellState] = {}
        self._queue: queue.SimpleQueue = queue.SimpleQueue()
        self._pending = 0  # predictions (control jobs count 1) queued, under _lock
        self._lock = threading.Lock()
        self._heap: list[tuple[float, str]] = []
        self._thread: threading.Thread | None = None
        self.rules: RuleTable = RuleTable(1, PAPER_RULES)
        self.planner: Planner = Planner.trained(1, TABLE_V)
        metrics.queue_depth.set_function(lambda: self._pending)
        metrics.cells.set_function(lambda: len(self._states))

    # ---- life cycle (called from the app's lifespan) ------------------------------------

    def start(self) -> list[Instruction]:
        """Load versions and every cell's last instruction, re-derive them (after a restart
        a cell has no fresh perception: a stop, with seq continuing), start the thread.
        Returns the current instruction of every known cell."""
        stored_rules = self._store.latest_rules()
        stored_planner = self._store.latest_planner()
        hardened = None
        if stored_rules is not None:
            parsed = RuleTable.parse_wire(stored_rules.rules)
            if softened(parsed):
                # Stored before incidental contact had to be danger: decide with a corrected
                # copy, stored as the next version, never with the softer one.
                hardened = RuleTable(stored_rules.version + 1, RuleTable.hardened(parsed))
                log.error(
                    "engine: CDM rules version %d had incidental contact below danger at %s; "
                    "stored the corrected table as version %d",
                    stored_rules.version,
                    [f"{c.value}/{s.value}" for c, s in softened(parsed)],
                    hardened.version,
                )
                self.rules = hardened
            else:
                self.rules = RuleTable(stored_rules.version, parsed)
        if stored_planner is not None:
            self.planner = Planner(
                stored_planner.version,
                tuple(Planner.examples_from_wire(stored_planner.examples)),
                id3.from_wire(stored_planner.tree),
            )
        for inst in self._store.load_instructions():
            self._states[inst.cell_id] = CellState(inst.cell_id, instruction=inst)
        now = self._clock()
        with self._store.transaction() as conn:
            if stored_rules is None or hardened is not None:
                self._store.add_rules(conn, self.rules.version, self.rules.to_wire())
            if stored_planner is None:
                self._store.add_planner(
                    conn, self.planner.version, self.planner.examples_wire(),
                    id3.to_wire(self.planner.tree),
                )  # fmt: skip
            changed = [
                i
                for s in self._states.values()
                if (i := self._rederive(s, now, self.rules, self.planner))
            ]
            self._store.save_instructions(conn, changed)
        self._count(changed)
        self._thread = threading.Thread(target=self._run, name="hrc-engine", daemon=True)
        self._thread.start()
        return [s.instruction for s in self._states.values() if s.instruction is not None]

    def stop(self, timeout: float = 5.0) -> None:
        if self._thread is not None:
            self._queue.put(_STOP)
            self._thread.join(timeout)
            self._thread = None

    @property
    def alive(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    # ---- submitting (any thread) ---------------------------------------------------------

    def _submit(self, job: _Ingest | _Control, weight: int) -> Future:
        with self._lock:
            if self._pending + weight > self._settings.queue_size and self._pending > 0:
                raise OverloadedError(
                    f"engine queue full ({self._pending} predictions waiting, limit "
                    f"{self._settings.queue_size}); retry later"
                )
            self._pending += weight
        self._queue.put(job)
        return job.future

    def ingest(self, predictions: Sequence[Prediction], received: float | None = None) -> Future:
        """Queue a batch; the future's result is an ``IngestResult``."""
        received = self._clock() if received is None else received
        return self._submit(_Ingest(predictions, received), len(predictions))

    def replace_rules(self, rules: Mapping) -> Future:
        """Queue a new CDM table; the future's result is the stored ``RuleTable``."""
        return self._submit(_Control(rules=RuleTable(self.rules.version + 1, rules)), 1)

    def replace_examples(self, examples: list[id3.Example]) -> Future:
        """Queue new planner examples; the future's result is the retrained ``Planner``."""
        return self._submit(_Control(examples=examples), 1)

    def current(self, cell_id: str) -> Instruction:
        state = self._states.get(cell_id)
        if state is None or state.instruction is None:
            return no_data_instruction(cell_id, self._clock(), self._settings.stale_after)
        return state.instruction

    # ---- the thread ------------------------------------------------------------------------

    def _run(self) -> None:
        while True:
            jobs = self._take()
            stop = any(j is _STOP for j in jobs)
            jobs = [j for j in jobs if j is not _STOP]
            weight = sum(len(j.predictions) if isinstance(j, _Ingest) else 1 for j in jobs)
            try:
                self._process(jobs)
            except Exception:  # a bug must not kill the thread that issues stops
                log.exception("engine: unexpected error; the group's requests failed")
                for j in jobs:
                    if not j.future.done():
                        j.future.set_exception(RuntimeError("engine error"))
            finally:
                with self._lock:
                    self._pending -= weight
            if stop:
                return

    def _take(self) -> list:
        timeout = None
        if self._heap:
            timeout = max(0.0, self._heap[0][0] - self._clock())
        try:
            first = self._queue.get(timeout=timeout)
        except queue.Empty:
            return []
        jobs, n = [first], 0
        while n < self._settings.group_max_predictions:
            try:
                job = self._queue.get_nowait()
            except queue.Empty:
                break
            jobs.append(job)
            n += len(job.predictions) if isinstance(job, _Ingest) else 1
        return jobs

    def _due(self, now: float) -> set[str]:
        due = set()
        while self._heap and self._heap[0][0] <= now:
            t, cell = heapq.heappop(self._heap)
            state = self._states.get(cell)
            if state is not None and state.next_change == t:
                due.add(cell)
        return due

    def _process(self, jobs: list) -> None:
        started = time.perf_counter()
        for job in jobs:
            if isinstance(job, _Control) and job.future.set_running_or_notify_cancel():
                self._control(job)
        ingests = [
            j for j in jobs if isinstance(j, _Ingest) and j.future.set_running_or_notify_cancel()
        ]
        now = self._clock()
        due = self._due(now)
        if ingests or due:
            failed = self._group(ingests, due, now)
            if failed is not None and len(ingests) > 1:
                # One bad request must not fail the others it was grouped with: redo them
                # one transaction each, so only the culprit gets the error.
                for job in ingests:
                    self._group([job], set(), self._clock())
            self._metrics.group_seconds.observe(time.perf_counter() - started)

    def _group(self, jobs: list[_Ingest], due: set[str], now: float) -> Exception | None:
        """One transaction for ``jobs`` and the ``due`` cells. Resolves the jobs' futures on
        success; on failure returns the exception, changes nothing and resolves nothing
        (except for a single job, whose future gets the exception)."""
        seen: set[str] = set()
        fresh: list[list[Prediction]] = []
        items: list[tuple[Prediction, datetime]] = []
        for job in jobs:
            mine = []
            when = datetime.fromtimestamp(job.received, UTC)
            for p in job.predictions:
                if p.id not in seen:
                    seen.add(p.id)
                    mine.append(p)
                    items.append((p, when))
            fresh.append(mine)
        working: dict[str, CellState] = {}
        late: list[str] = []
        try:
            with self._store.transaction() as conn:
                inserted = self._store.insert_predictions(conn, items)
                for job, mine in zip(jobs, fresh, strict=True):
                    for p in mine:
                        if p.id in inserted and not self._working(working, p.cell_id).apply(
                            p, job.received
                        ):
                            late.append(p.id)
                self._store.mark_not_applied(conn, late)
                for cell in due:
                    self._working(working, cell)
                changed = [
                    i
                    for s in working.values()
                    if (i := self._rederive(s, now, self.rules, self.planner))
                ]
                self._store.save_instructions(conn, changed)
        except Exception as exc:
            if isinstance(exc, StoreError):
                log.error("engine: %s", exc)
            else:
                log.exception("engine: unexpected error in a group of %d requests", len(jobs))
            self._metrics.engine_errors.inc()
            for cell in due:  # the stop is still owed: try again shortly
                heapq.heappush(self._heap, (now + _RETRY_AFTER_ERROR, cell))
                self._states[cell].next_change = now + _RETRY_AFTER_ERROR
            if len(jobs) == 1:
                jobs[0].future.set_exception(exc)
            return exc
        self._commit(working, changed)
        accepted_total = 0
        for job, mine in zip(jobs, fresh, strict=True):
            accepted = sum(1 for p in mine if p.id in inserted)
            accepted_total += accepted
            cells = dict.fromkeys(p.cell_id for p in job.predictions)
            job.future.set_result(
                IngestResult(
                    accepted=accepted,
                    duplicates=len(job.predictions) - accepted,
                    late=sum(1 for p in mine if p.id in late),
                    instructions=[self.current(c) for c in cells],
                )
            )
        self._metrics.predictions.labels("accepted").inc(accepted_total)
        self._metrics.predictions.labels("duplicate").inc(
            sum(len(j.predictions) for j in jobs) - accepted_total
        )
        self._metrics.predictions.labels("late").inc(len(late))
        return None

    def _control(self, job: _Control) -> None:
        rules, planner = self.rules, self.planner
        try:
            if job.rules is not None:
                rules = RuleTable(self.rules.version + 1, job.rules.rules)
            if job.examples is not None:
                planner = Planner.trained(self.planner.version + 1, job.examples)
        except Exception as exc:
            job.future.set_exception(exc)
            return
        now = self._clock()
        working = {c: s.clone() for c, s in self._states.items()}
        try:
            with self._store.transaction() as conn:
                if rules is not self.rules:
                    self._store.add_rules(conn, rules.version, rules.to_wire())
                if planner is not self.planner:
                    self._store.add_planner(
                        conn, planner.version, planner.examples_wire(), id3.to_wire(planner.tree)
                    )
                changed = [
                    i for s in working.values() if (i := self._rederive(s, now, rules, planner))
                ]
                self._store.save_instructions(conn, changed)
        except StoreError as exc:
            self._metrics.engine_errors.inc()
            job.future.set_exception(exc)
            return
        self.rules, self.planner = rules, planner
        self._commit(working, changed)
        job.future.set_result(rules if job.rules is not None else planner)

    # ---- helpers (engine thread only) -----------------------------------------------------

    def _working(self, working: dict[str, CellState], cell: str) -> CellState:
        state = working.get(cell)
        if state is None:
            live = self._states.get(cell)
            state = working[cell] = live.clone() if live else CellState(cell)
        return state

    def _rederive(
        self, state: CellState, now: float, rules: RuleTable, planner: Planner
    ) -> Instruction | None:
        s = self._settings
        ctx = Context(
            rules, planner, self._cells.for_cell(state.cell_id), s.stale_after,
            s.communication_ttl, s.caution_speed_scale, s.contact_threshold_caution,
        )  # fmt: skip
        derived = derive(state, ctx, now)
        state.next_change = derived.next_change
        if same_decision(state.instruction, derived):
            return None
        seq = (state.instruction.seq if state.instruction else 0) + 1
        state.instruction = issue(state.cell_id, seq, derived, now, s.stale_after)
        return state.instruction

    def _commit(self, working: dict[str, CellState], changed: list[Instruction]) -> None:
        for cell, state in working.items():
            old = self._states.get(cell)
            self._states[cell] = state
            if state.next_change is not None and (
                old is None or old.next_change != state.next_change
            ):
                heapq.heappush(self._heap, (state.next_change, cell))
        self._count(changed)
        if changed:
            self._publish(changed)

    def _count(self, changed: list[Instruction]) -> None:
        for i in changed:
            self._metrics.instructions.labels(i.basis.reason.value).inc()
