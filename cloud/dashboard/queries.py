"""The dashboard's reads of the store: the instruction history of a cell, predictions by
id, every version of the rules and of the planner, and who stored which one.

Reads use pooled connections (never the engine's writer) and run in worker threads;
database errors leave as ``StoreError``.
"""

from __future__ import annotations

import json
from collections.abc import Iterable
from dataclasses import dataclass
from datetime import UTC, datetime
from typing import Any

from sqlalchemy import select

from cloud.store import (
    PredictionRecord,
    Store,
    aware,  # the store's one reading of SQLite's zone-less timestamps
    cdm_rules,
    config_changes,
    instruction_history,
    planner_versions,
    predictions,
)
from shared.messages import Instruction, Prediction

__all__ = [
    "ChangeRecord",
    "VersionRecord",
    "changes",
    "history_of",
    "planner_history",
    "predictions_by_id",
    "rules_history",
]

_IN_CHUNK = 500  # ids per IN (...) list: far below every database's parameter limit


@dataclass(frozen=True)
class VersionRecord:
    """One stored version of the rules (``body``: the table) or of the planner (``body``:
    its examples), and when it was stored."""

    version: int
    body: Any
    created_at: datetime


@dataclass(frozen=True)
class ChangeRecord:
    """Who stored which version of what (``kind``: ``cdm_rules`` or ``planner_examples``)."""

    at: datetime
    actor: str
    kind: str
    version: int


def history_of(store: Store, cell_id: str, since: datetime, limit: int) -> list[Instruction]:
    """The cell's instructions issued at or after ``since`` (the newest ``limit``), oldest
    first."""
    h = instruction_history.c
    q = (
        select(h.body)
        .where(h.cell_id == cell_id, h.issued_at >= since.astimezone(UTC))
        .order_by(h.num.desc())
        .limit(limit)
    )
    with store.reading("reading the instruction history") as conn:
        bodies = conn.scalars(q).all()
    return [Instruction.model_validate_json(b) for b in reversed(bodies)]


def predictions_by_id(store: Store, ids: Iterable[str]) -> dict[str, PredictionRecord]:
    """The stored predictions among ``ids``, by id (unknown ids are left out)."""
    wanted = sorted(set(ids))
    found: dict[str, PredictionRecord] = {}
    p = predictions.c
    with store.reading("reading predictions") as conn:
        for i in range(0, len(wanted), _IN_CHUNK):
            q = select(p.body, p.received_at, p.applied).where(p.id.in_(wanted[i : i + _IN_CHUNK]))
            for body, received, applied in conn.execute(q):
                pred = Prediction.model_validate_json(body)
                found[pred.id] = PredictionRecord(pred, aware(received), bool(applied))
    return found


def changes(store: Store, limit: int) -> list[ChangeRecord]:
    """The newest ``limit`` recorded changes, newest first."""
    c = config_changes.c
    q = select(c.at, c.actor, c.kind, c.version).order_by(c.num.desc()).limit(limit)
    with store.reading("reading changes") as conn:
        rows = conn.execute(q).all()
    return [ChangeRecord(aware(at), actor, kind, v) for at, actor, kind, v in rows]


def _versions(store: Store, table, body, what: str, limit: int) -> list[VersionRecord]:
    c = table.c
    q = select(c.version, body, c.created_at).order_by(c.version.desc()).limit(limit)
    with store.reading(f"reading {what} versions") as conn:
        rows = conn.execute(q).all()
    return [VersionRecord(v, json.loads(b), aware(t)) for v, b, t in rows]


def rules_history(store: Store, limit: int) -> list[VersionRecord]:
    """The newest ``limit`` rule tables, newest first."""
    return _versions(store, cdm_rules, cdm_rules.c.rules, "rule", limit)


def planner_history(store: Store, limit: int) -> list[VersionRecord]:
    """The newest ``limit`` planner versions (their examples), newest first."""
    return _versions(store, planner_versions, planner_versions.c.examples, "planner", limit)
