"""The engine's book of cells: every owned cell's state, its freshness deadlines, how its
instructions are numbered, and the cells another engine owns. Engine thread only.

Numbering: seq = epoch * 2**32 + n (``cloud.engine.records``): the first instruction after the cell
was taken (a start, a takeover) is ``epoch * 2**32 + 1`` whatever was issued before, then +1
on every change. Every change is published at once and owed to the database (``Owed``), so
a decision never waits for a write, with one exception: a latch. A cell's danger stop that
latches is held back (``held``) until its latch is stored, so that no restart or takeover
forgets a latch a robot was told about; if the latch cannot be stored soon, the stop is
published anyway (a stop is never withheld for long) and the cell stays stopped, its latch
still owed (``unstored``), until it is stored and acknowledged.

Renewal: a stop that rests on no fresh perception (stale, latched without perception) is
valid ``stale_after`` from its issue. While the cell stays so, the book issues it again (the
next seq) every quarter of that, so a robot long-polling a stale cell keeps hearing a stop
the cloud serves, never one that ran out (which a robot client takes for an unreachable
cloud). A quarter, not a half: a robot client counts the validity from when it sent its
long-poll, which waited for the renewal; renewing every P leaves it stale_after - 2P of
margin. Renewals are published, not stored or counted: they repeat the decision.
"""

from __future__ import annotations

import heapq
import time
from collections.abc import Callable, Mapping

from cloud.cells import CellsConfig, CellState
from cloud.decide.cdm import RuleTable
from cloud.decide.decision import (
    Context,
    Derived,
    derive,
    issue,
    no_data_instruction,
    not_owner_instruction,
    same_decision,
)
from cloud.decide.planner import Planner
from cloud.engine import records
from cloud.engine.jobs import Ingest
from cloud.engine.lease import Lease
from cloud.engine.writer import Owed
from cloud.metrics import Metrics
from cloud.settings import Settings
from shared.messages import Instruction
from shared.vocab import Reason

__all__ = ["CellBook"]


class CellBook:
    def __init__(
        self,
        settings: Settings,
        cells: CellsConfig,
        lease: Lease,
        metrics: Metrics,
        owed: Owed,
        publish: Callable[[list[Instruction]], None],
        versions: Callable[[], tuple[RuleTable, Planner]],
        clock: Callable[[], float],
    ) -> None:
        self._settings = settings
        self._cells = cells
        self._lease = lease
        self._metrics = metrics
        self._owed = owed
        self._publish = publish
        self._versions = versions
        self._clock = clock
        self.states: dict[str, CellState] = {}
        self.contested: set[str] = set()  # cells we want but another engine owns
        self._heap: list[tuple[float, str]] = []
        #: cells latched in memory whose latch the database does not have yet
        self.unstored: set[str] = set()
        #: cells whose instructions wait for their latch to be stored: what robots were
        #: shown before (None: nothing), when the hold began (monotonic), the newest held
        self._shown: dict[str, Instruction | None] = {}
        self._held_since: dict[str, float] = {}
        self._held: dict[str, Instruction] = {}
        self._renewed: set[str] = set()  # cells whose last rederive only renewed a stop

    @property
    def next_deadline(self) -> float | None:
        return self._heap[0][0] if self._heap else None

    @property
    def held(self) -> set[str]:
        """Cells whose instructions wait for their latch to be stored."""
        return set(self._held_since)

    @property
    def hold_began(self) -> float | None:
        """When the oldest hold began (monotonic; None: no hold)."""
        return min(self._held_since.values(), default=None)

    def current(self, cell_id: str) -> Instruction:
        s = self._settings.stale_after
        if cell_id in self.contested:
            return not_owner_instruction(cell_id, self._clock(), s)
        state = self.states.get(cell_id)
        if cell_id in self._held_since:  # what robots were shown: never ahead of them
            shown = self._shown.get(cell_id)
            return shown if shown is not None else no_data_instruction(cell_id, self._clock(), s)
        if state is None or state.instruction is None:
            return no_data_instruction(cell_id, self._clock(), s)
        return state.instruction

    def overdue(self, began_before: float) -> set[str]:
        """Cells held since before ``began_before`` (monotonic)."""
        return {c for c, t in self._held_since.items() if t <= began_before}

    def latches_stored(self, cells: set[str]) -> None:
        """These cells' latches are in the database now: publish what waited for them."""
        self.unstored -= cells
        self.release(cells)

    def release(self, cells: set[str]) -> None:
        """Publish the instructions held for these cells (their latches stored, or not
        storable soon: a stop is not withheld longer)."""
        held = [self._held.pop(c) for c in sorted(cells) if c in self._held]
        for cell in cells:
            self._held_since.pop(cell, None)
            self._shown.pop(cell, None)
        self.emit(held)

    def take(self, claimed: Mapping[str, int | None]) -> list[Instruction]:
        """Cells just claimed (None: owned elsewhere): the first instructions of the owned."""
        now = self._clock()
        for cell, epoch in claimed.items():
            if epoch is None:
                self.contested.add(cell)
            else:
                self.states[cell] = self._new_state(cell)
        return [
            i
            for c, e in claimed.items()
            if e is not None and (i := self.rederive(self.states[c], now))
        ]

    def state(self, cell: str) -> CellState | None:
        """The cell's state; a new one for a cell owned since (None: not owned)."""
        state = self.states.get(cell)
        if state is None and self._lease.owns(cell):
            state = self.states[cell] = self._new_state(cell)
        return state

    def _new_state(self, cell: str) -> CellState:
        """A cell just taken: no perception; telemetry expectation and latch from the claim."""
        claim = self._lease.claim_of(cell)
        if claim is None:
            return CellState(cell)
        return CellState(cell, telemetry_seen=claim.telemetry_seen, latched_seq=claim.latched_seq)

    def apply(self, job: Ingest, inserted: set[str]) -> set[str]:
        """Fold a committed job's new predictions into the states; the cells touched."""
        touched = set()
        for row, at in job.items:
            p = row.prediction
            if p.id not in inserted or row.status != "applied":
                continue
            state = self.state(p.cell_id)
            if state is None:
                continue
            if CellState.carries_telemetry(p) and not state.telemetry_seen:
                state.telemetry_seen = True
                self._owed.telemetry.add(p.cell_id)
            if not state.apply(p, at):
                job.late.add(p.id)
                self._owed.late.append(p.id)
            touched.add(p.cell_id)
        m = self._metrics.predictions
        m.labels("accepted").inc(len(inserted))
        m.labels("duplicate").inc(len(job.predictions) - len(inserted))
        m.labels("late").inc(len(job.late))
        m.labels("old").inc(job.old_count(inserted))
        return touched

    def expire(self, now: float) -> None:
        """Cells whose freshness deadline passed: derived from memory, published now."""
        due = set()
        while self._heap and self._heap[0][0] <= now:
            t, cell = heapq.heappop(self._heap)
            state = self.states.get(cell)
            if state is not None and state.next_change == t:
                due.add(cell)
        self.emit([i for c in sorted(due) if (i := self.rederive(self.states[c], now))])

    def gained(self, cells: dict[str, int]) -> None:
        """The lease keeper took these contested cells: they start over, stopped."""
        taken = {c: e for c, e in cells.items() if c in self.contested and self._lease.owns(c)}
        self.contested -= set(taken)
        self.emit(self.take(taken))

    def want(self, cells: set[str]) -> None:
        """Cells another engine decides (heard from the replica relay): contested here, so
        the lease keeper retries them; no stop is published (the hub shows the owner's)."""
        self.contested |= {c for c in cells if c not in self.states and not self._lease.owns(c)}

    def contest(self, cells: set[str]) -> None:
        """These cells are (now) another engine's: forget them, answer them with stops."""
        if not cells:
            return
        now = self._clock()
        for cell in cells:
            self.states.pop(cell, None)
            self._owed.instructions.pop(cell, None)
            self.contested.add(cell)
            self._held.pop(cell, None)
            self._held_since.pop(cell, None)
            self._shown.pop(cell, None)
            self.unstored.discard(cell)
        stops = [not_owner_instruction(c, now, self._settings.stale_after) for c in sorted(cells)]
        self._publish(stops)

    def context(self, cell_id: str) -> Context:
        s = self._settings
        rules, planner = self._versions()
        return Context(
            rules=rules,
            planner=planner,
            cell=self._cells.for_cell(cell_id),
            stale_after=s.stale_after,
            communication_ttl=s.communication_ttl,
            caution_speed_scale=s.caution_speed_scale,
            contact_threshold_caution=s.contact_threshold_caution,
        )

    def rederive(self, state: CellState, now: float) -> Instruction | None:
        """Derive the cell now; its new instruction, or None when nothing changed."""
        epoch = self._lease.epoch(state.cell_id)
        if epoch is None:
            return None  # not ours (any more): the lease keeper's message follows
        ctx = self.context(state.cell_id)
        derived = derive(state, ctx, now)
        base = epoch << records.EPOCH_SHIFT
        current = state.instruction
        prev = current.seq if current else 0
        renewing = False
        if current is not None and prev >= base and same_decision(current, derived):
            if derived.valid_until is not None or now < self._renewal(current):
                self._schedule(state, derived, current)
                return None
            renewing = True  # the same resting stop, due for renewal: the next seq
        seq = prev + 1 if prev >= base else base + 1
        if (
            ctx.cell.latch_danger
            and state.latched_seq is None
            and derived.basis.reason is Reason.DANGER
        ):
            state.latched_seq = seq
            self._owed.latches[state.cell_id] = seq
            self.unstored.add(state.cell_id)
            self._shown[state.cell_id] = state.instruction
            self._held_since[state.cell_id] = time.monotonic()
        state.instruction = issue(state.cell_id, seq, derived, now, self._settings.stale_after)
        self._schedule(state, derived, state.instruction)
        if renewing:
            self._renewed.add(state.cell_id)
        else:
            self._renewed.discard(state.cell_id)
        return state.instruction

    def _renewal(self, inst: Instruction) -> float:
        """When a resting stop is issued again: a quarter of stale_after after its issue."""
        return inst.valid_until.timestamp() - 0.75 * self._settings.stale_after

    def _schedule(self, state: CellState, derived: Derived, current: Instruction) -> None:
        """Derive the cell again at its next freshness deadline, or at the current stop's
        renewal when it rests on no fresh perception (``derived.valid_until`` None)."""
        at = derived.next_change
        if derived.valid_until is None:
            renew = self._renewal(current)
            at = renew if at is None else min(at, renew)
        state.next_change = at
        if at is not None:
            heapq.heappush(self._heap, (at, state.cell_id))

    def emit(self, changed: list[Instruction]) -> None:
        """Publish now; persist best-effort with the next batch. A cell's instructions
        while its latch is being stored wait (the newest is published on ``release``)."""
        waiting = [i for i in changed if i.cell_id in self._held_since]
        for inst in waiting:
            self._held[inst.cell_id] = inst
        changed = [i for i in changed if i.cell_id not in self._held_since]
        if not changed:
            return
        for inst in changed:
            state = self.states.get(inst.cell_id)
            if inst.cell_id in self._renewed and state is not None and inst is state.instruction:
                continue  # a renewed stop: the stored one says the same
            self._owed.instructions[inst.cell_id] = inst
            self._metrics.instructions.labels(inst.basis.reason.value).inc()
            self._metrics.observe_sources(inst, self._cells.for_cell(inst.cell_id))
        self._publish(changed)
