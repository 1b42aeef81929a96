"""The requests the decision engine handles, each with its database work and its result.

A job is queued by a request (``cloud.engine.loop.Engine.ingest`` and friends), turned into a
``cloud.engine.writer.Work`` when the engine dispatches it, and resolved once that work committed.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import Future
from dataclasses import dataclass, field, replace
from datetime import UTC, datetime

from cloud.cells import CellState
from cloud.decide import id3
from cloud.decide.cdm import RuleTable
from cloud.decide.decision import Context, derive
from cloud.decide.planner import Planner
from cloud.engine import records
from cloud.engine.writer import Work
from cloud.errors import ConflictError
from cloud.store import Store, Stored
from shared.messages import Instruction, Prediction
from shared.vocab import Reason

__all__ = ["Ack", "Control", "Ingest", "IngestResult", "Versions", "ack_refusal"]


def _utc(t: float) -> datetime:
    return datetime.fromtimestamp(t, UTC)


@dataclass(frozen=True)
class IngestResult:
    accepted: int
    duplicates: int
    late: int
    old: int
    instructions: list[Instruction]


@dataclass
class Versions:
    """The next rules and planner versions while a batch is being built."""

    rules: int
    planner: int


@dataclass
class Ingest:
    predictions: Sequence[Prediction]
    captured: Sequence[float]  # capture times on the server's clock, one per prediction
    received: float
    future: Future = field(default_factory=Future)
    items: list[tuple[Stored, float]] = field(default_factory=list)  # (row, capture time)
    late: set[str] = field(default_factory=set)

    @property
    def weight(self) -> int:
        return len(self.predictions)

    def cells(self) -> set[str]:
        return {p.cell_id for p in self.predictions}

    def work(self, store: Store, seen: set[str], stale_after: float, versions: Versions) -> Work:
        """Insert the predictions whose id is new in this batch. One whose capture time is
        more than ``stale_after`` before it was received is stored ``old``: never applied."""
        received = _utc(self.received)
        self.items = []
        for p, at in zip(self.predictions, self.captured, strict=True):
            if p.id in seen:
                continue
            seen.add(p.id)
            status = "old" if at + stale_after <= self.received else "applied"
            self.items.append((Stored(p, received, _utc(at), status), at))
        rows = [row for row, _ in self.items]
        return Work(lambda conn: store.insert_predictions(conn, rows), frozenset(self.cells()))

    def old_count(self, inserted: set[str]) -> int:
        return sum(
            1 for row, _ in self.items if row.status == "old" and row.prediction.id in inserted
        )

    def result(self, inserted: set[str], current: Callable[[str], Instruction]) -> IngestResult:
        cells = dict.fromkeys(p.cell_id for p in self.predictions)
        return IngestResult(
            accepted=len(inserted),
            duplicates=len(self.predictions) - len(inserted),
            late=len(self.late),
            old=self.old_count(inserted),
            instructions=[current(c) for c in cells],
        )


@dataclass
class Control:
    rules: RuleTable | None = None  # its version is assigned when dispatched
    examples: list[id3.Example] | None = None
    actor: str = "system"  # who asked (the audit's "who changed what when")
    future: Future = field(default_factory=Future)
    _rules: RuleTable | None = None
    _planner: Planner | None = None
    weight: int = 1

    def cells(self) -> set[str]:
        return set()

    def work(self, store: Store, seen: set[str], stale_after: float, versions: Versions) -> Work:
        """Store the new version (trains the planner first: ``TrainingError`` if it cannot)."""
        if self.rules is not None:
            versions.rules += 1
            self._rules = RuleTable(versions.rules, self.rules.rules)
        if self.examples is not None:
            versions.planner += 1
            self._planner = Planner.trained(versions.planner, self.examples)
        new_rules, new_planner, actor = self._rules, self._planner, self.actor

        def write(conn) -> None:
            if new_rules is not None:
                store.add_rules(conn, new_rules.version, new_rules.to_wire())
                store.add_change(conn, actor, "cdm_rules", new_rules.version)
            if new_planner is not None:
                store.add_planner(
                    conn,
                    new_planner.version,
                    new_planner.examples_wire(),
                    id3.to_wire(new_planner.tree),
                )
                store.add_change(conn, actor, "planner_examples", new_planner.version)

        return Work(write)

    def commit(self, rules: RuleTable, planner: Planner) -> tuple[RuleTable, Planner]:
        return self._rules or rules, self._planner or planner

    def value(self) -> RuleTable | Planner | None:
        return self._rules if self._rules is not None else self._planner


@dataclass
class Ack:
    cell_id: str
    by: str
    future: Future = field(default_factory=Future)
    latched_seq: int = 0
    weight: int = 1

    def cells(self) -> set[str]:
        return {self.cell_id}

    def work(self, store: Store, seen: set[str], stale_after: float, versions: Versions) -> Work:
        cell, by, seq = self.cell_id, self.by, self.latched_seq
        return Work(lambda conn: records.acknowledge(conn, cell, by, seq), frozenset({cell}))


def ack_refusal(
    job: Ack,
    states: Mapping[str, CellState],
    context: Callable[[str], Context],
    now: float,
    unstored: set[str] | None = None,
) -> ConflictError | None:
    """Why ``job`` cannot release its cell's latch now (None: it can; ``job.latched_seq``
    is set). A latch the database does not have yet stays (releasing it would race the
    owed write); so does one whose cell's perception is stale (nobody can see that it is
    safe now) or still says danger."""
    state = states.get(job.cell_id)
    if state is None or state.latched_seq is None:
        return ConflictError(f"cell {job.cell_id} is not latched: nothing to acknowledge")
    if unstored and job.cell_id in unstored:
        return ConflictError(
            f"cell {job.cell_id}: its latch is not stored yet (the database is failing); "
            "the stop stays until it is, then acknowledge again"
        )
    unlatched = replace(state, latched_seq=None)
    reason = derive(unlatched, context(job.cell_id), now).basis.reason
    if reason is Reason.STALE:
        return ConflictError(
            f"cell {job.cell_id}: perception is stale (no fresh prediction within "
            "stale_after); the latch stays until fresh perception shows the cell"
        )
    if reason is Reason.DANGER:
        return ConflictError(
            f"cell {job.cell_id}: perception still says danger; the latch stays until it does not"
        )
    job.latched_seq = state.latched_seq
    return None
