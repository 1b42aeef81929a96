"""Persistence (SQLAlchemy 2 Core): the prediction audit trail, each cell's latest
instruction, every version of the CDM rules and of the planner (examples + tree), who made
each version (``config_changes``), and a bounded history of instructions for the
dashboard's timeline (``instruction_history``: the last ``history_seconds``, at most
``history_max_rows`` rows; pruned by the writer as it appends).

SQLite (WAL, ``synchronous=NORMAL``) by default, any SQLAlchemy URL otherwise; PostgreSQL is
tested. One engine per process, created by ``Store`` and disposed by ``close``. Writes come
from the decision engine's thread in one transaction per group of requests
(``transaction``); reads for the API come from worker threads with their own connections.
Driver and SQLAlchemy errors leave this module as ``StoreError`` (cause kept).
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable, Iterable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from sqlalchemy import (
    BigInteger,
    Boolean,
    Column,
    Connection,
    DateTime,
    Index,
    Integer,
    MetaData,
    String,
    Table,
    Text,
    create_engine,
    delete,
    event,
    func,
    insert,
    select,
    text,
    update,
)
from sqlalchemy.engine import Engine, make_url
from sqlalchemy.exc import SQLAlchemyError
from sqlalchemy.pool import StaticPool

from cloud.errors import StoreError
from shared.messages import Instruction, Prediction

__all__ = ["PredictionRecord", "Store", "StoredPlanner", "StoredRules"]

metadata = MetaData()
_BigId = BigInteger().with_variant(Integer, "sqlite")  # SQLite autoincrements INTEGER only

predictions = Table(
    "predictions",
    metadata,
    Column("num", _BigId, primary_key=True, autoincrement=True),
    Column("id", String(128), nullable=False, unique=True),
    Column("cell_id", String(64), nullable=False),
    Column("camera_id", String(64), nullable=False),
    Column("edge_id", String(64), nullable=False),
    Column("captured_at", DateTime(timezone=True), nullable=False),
    Column("received_at", DateTime(timezone=True), nullable=False),
    Column("applied", Boolean, nullable=False),
    Column("body", Text, nullable=False),
    Index("ix_predictions_cell_num", "cell_id", "num"),
)
cell_instructions = Table(
    "cell_instructions",
    metadata,
    Column("cell_id", String(64), primary_key=True),
    Column("seq", BigInteger, nullable=False),
    Column("body", Text, nullable=False),
    Column("updated_at", DateTime(timezone=True), nullable=False),
)
cdm_rules = Table(
    "cdm_rules",
    metadata,
    Column("version", Integer, primary_key=True, autoincrement=False),
    Column("rules", Text, nullable=False),
    Column("created_at", DateTime(timezone=True), nullable=False),
)
instruction_history = Table(
    "instruction_history",
    metadata,
    Column("num", _BigId, primary_key=True, autoincrement=True),
    Column("cell_id", String(64), nullable=False),
    Column("seq", BigInteger, nullable=False),
    Column("issued_at", DateTime(timezone=True), nullable=False),
    Column("body", Text, nullable=False),
    Index("ix_history_cell_num", "cell_id", "num"),
    Index("ix_history_issued", "issued_at"),
)
config_changes = Table(
    "config_changes",
    metadata,
    Column("num", _BigId, primary_key=True, autoincrement=True),
    Column("at", DateTime(timezone=True), nullable=False),
    Column("actor", String(128), nullable=False),
    Column("kind", String(32), nullable=False),
    Column("version", Integer, nullable=False),
)
planner_versions = Table(
    "planner_versions",
    metadata,
    Column("version", Integer, primary_key=True, autoincrement=False),
    Column("examples", Text, nullable=False),
    Column("tree", Text, nullable=False),
    Column("created_at", DateTime(timezone=True), nullable=False),
)


@dataclass(frozen=True)
class PredictionRecord:
    prediction: Prediction
    received_at: datetime
    applied: bool


@dataclass(frozen=True)
class StoredRules:
    version: int
    rules: dict[str, dict[str, str]]


@dataclass(frozen=True)
class StoredPlanner:
    version: int
    examples: list[dict[str, Any]]
    tree: dict[str, Any]


#: Seconds between two prunings of the instruction history (each one deletes what aged out).
_PRUNE_EVERY = 1.0


def _aware(t: datetime) -> datetime:
    # SQLite hands timestamps back without a zone; they were written in UTC.
    return t if t.tzinfo is not None else t.replace(tzinfo=UTC)


def _now() -> datetime:
    return datetime.now(UTC)


class Store:
    def __init__(
        self,
        url: str,
        *,
        history_seconds: float = 600.0,
        history_max_rows: int = 100_000,
        clock: Callable[[], float] = time.time,
    ) -> None:
        self._history_seconds = history_seconds
        self._history_max_rows = history_max_rows
        self._clock = clock
        self._pruned = 0.0
        try:
            parsed = make_url(url)
        except SQLAlchemyError as exc:
            raise StoreError(f"HRC_DATABASE_URL {url!r} is not a SQLAlchemy URL") from exc
        self.dialect = parsed.get_backend_name()
        kwargs: dict[str, Any] = {}
        if self.dialect == "sqlite":
            kwargs["connect_args"] = {"check_same_thread": False}
            if parsed.database in (None, "", ":memory:"):
                kwargs["poolclass"] = StaticPool  # one shared in-memory database (tests)
            else:
                Path(parsed.database).parent.mkdir(parents=True, exist_ok=True)
        else:
            kwargs["pool_pre_ping"] = True
        try:
            self.engine: Engine = create_engine(parsed, **kwargs)
        except (SQLAlchemyError, ImportError) as exc:
            raise StoreError(f"cannot open database {parsed!r}: {exc}") from exc
        if self.dialect == "sqlite":
            event.listen(self.engine, "connect", _sqlite_pragmas)
        self._writer: Connection | None = None
        # Statements built once: constructing an upsert costs more than running it.
        self._insert_new, self._upsert_instruction = _write_statements(self.dialect)

    def close(self) -> None:
        if self._writer is not None:
            self._writer.close()
            self._writer = None
        self.engine.dispose()

    @contextmanager
    def _errors(self, what: str) -> Iterator[None]:
        try:
            yield
        except SQLAlchemyError as exc:
            raise StoreError(f"database: {what} failed: {type(exc).__name__}: {exc}") from exc

    def create_schema(self) -> None:
        with self._errors("creating tables"):
            metadata.create_all(self.engine)

    def ping(self) -> None:
        with self._errors("ping"), self.engine.connect() as conn:
            conn.execute(text("SELECT 1"))

    @contextmanager
    def reading(self, what: str) -> Iterator[Connection]:
        """A connection for reads (not the writer's); errors leave as ``StoreError`` naming
        ``what``."""
        with self._errors(what), self.engine.connect() as conn:
            yield conn

    @contextmanager
    def transaction(self) -> Iterator[Connection]:
        """One write transaction: committed on exit, rolled back on any exception.

        For the single writer (the engine, one transaction at a time): it keeps one
        connection open between transactions and replaces it after a database error."""
        with self._errors("write transaction"):
            if self._writer is None:
                self._writer = self.engine.connect()
            conn = self._writer
            try:
                with conn.begin():
                    yield conn
            except Exception:
                self._writer = None
                conn.close()
                raise

    # ---- predictions -------------------------------------------------------------------

    def insert_predictions(
        self, conn: Connection, items: Sequence[tuple[Prediction, datetime]]
    ) -> set[str]:
        """Insert (prediction, received_at) rows whose id is new; returns the inserted ids.

        ``items`` must not repeat an id (the engine removes in-batch repeats first)."""
        if not items:
            return set()
        rows = [
            {
                "id": p.id,
                "cell_id": p.cell_id,
                "camera_id": p.camera_id,
                "edge_id": p.edge_id,
                "captured_at": p.captured_at.astimezone(UTC),
                "received_at": received,
                "applied": True,
                "body": p.model_dump_json(),
            }
            for p, received in items
        ]
        if self._insert_new is not None:
            return {r[0] for r in conn.execute(self._insert_new, rows)}
        ids = [r["id"] for r in rows]
        existing = set(conn.scalars(select(predictions.c.id).where(predictions.c.id.in_(ids))))
        new = [r for r in rows if r["id"] not in existing]
        if new:
            conn.execute(insert(predictions), new)
        return {r["id"] for r in new}

    def mark_not_applied(self, conn: Connection, ids: Iterable[str]) -> None:
        ids = list(ids)
        if ids:
            conn.execute(update(predictions).where(predictions.c.id.in_(ids)).values(applied=False))

    def predictions_of(self, cell_id: str, limit: int) -> list[PredictionRecord]:
        """The newest ``limit`` stored predictions of a cell, newest first."""
        q = (
            select(predictions.c.body, predictions.c.received_at, predictions.c.applied)
            .where(predictions.c.cell_id == cell_id)
            .order_by(predictions.c.num.desc())
            .limit(limit)
        )
        with self._errors("reading predictions"), self.engine.connect() as conn:
            rows = conn.execute(q).all()
        return [
            PredictionRecord(Prediction.model_validate_json(b), _aware(r), bool(a))
            for b, r, a in rows
        ]

    def count_predictions(self) -> int:
        with self._errors("counting predictions"), self.engine.connect() as conn:
            return int(conn.execute(text("SELECT count(*) FROM predictions")).scalar_one())

    # ---- instructions ------------------------------------------------------------------

    def save_instructions(self, conn: Connection, items: Iterable[Instruction]) -> None:
        rows = [
            {
                "cell_id": i.cell_id,
                "seq": i.seq,
                "body": i.model_dump_json(),
                "updated_at": i.issued_at,
            }
            for i in items
        ]
        if not rows:
            return
        self._append_history(conn, rows)
        if self._upsert_instruction is not None:
            conn.execute(self._upsert_instruction, rows)
            return
        for r in rows:
            done = conn.execute(
                update(cell_instructions)
                .where(cell_instructions.c.cell_id == r["cell_id"])
                .values(seq=r["seq"], body=r["body"], updated_at=r["updated_at"])
            )
            if done.rowcount == 0:
                conn.execute(insert(cell_instructions), [r])

    def _append_history(self, conn: Connection, rows: list[dict[str, Any]]) -> None:
        if self._history_seconds <= 0:
            return
        conn.execute(
            insert(instruction_history),
            [{k: r[k] for k in ("cell_id", "seq", "body")} | {"issued_at": r["updated_at"]}
             for r in rows],
        )  # fmt: skip
        now = self._clock()
        if now - self._pruned < _PRUNE_EVERY:
            return
        self._pruned = now
        cutoff = datetime.fromtimestamp(now - self._history_seconds, UTC)
        conn.execute(delete(instruction_history).where(instruction_history.c.issued_at < cutoff))
        newest = conn.execute(select(func.max(instruction_history.c.num))).scalar()
        if newest is not None and newest > self._history_max_rows:
            conn.execute(
                delete(instruction_history).where(
                    instruction_history.c.num <= newest - self._history_max_rows
                )
            )

    def load_instructions(self) -> list[Instruction]:
        with self._errors("loading instructions"), self.engine.connect() as conn:
            bodies = conn.scalars(select(cell_instructions.c.body)).all()
        return [Instruction.model_validate_json(b) for b in bodies]

    # ---- versions of rules and planner -------------------------------------------------

    def add_rules(self, conn: Connection, version: int, rules: dict[str, dict[str, str]]) -> None:
        conn.execute(
            insert(cdm_rules),
            [{"version": version, "rules": json.dumps(rules), "created_at": _now()}],
        )

    def latest_rules(self) -> StoredRules | None:
        q = select(cdm_rules.c.version, cdm_rules.c.rules).order_by(cdm_rules.c.version.desc())
        with self._errors("loading rules"), self.engine.connect() as conn:
            row = conn.execute(q.limit(1)).first()
        return StoredRules(row[0], json.loads(row[1])) if row else None

    def add_planner(
        self, conn: Connection, version: int, examples: list[dict[str, Any]], tree: dict[str, Any]
    ) -> None:
        conn.execute(
            insert(planner_versions),
            [{"version": version, "examples": json.dumps(examples), "tree": json.dumps(tree),
              "created_at": _now()}],
        )  # fmt: skip

    def latest_planner(self) -> StoredPlanner | None:
        q = select(planner_versions.c.version, planner_versions.c.examples, planner_versions.c.tree)
        q = q.order_by(planner_versions.c.version.desc()).limit(1)
        with self._errors("loading planner"), self.engine.connect() as conn:
            row = conn.execute(q).first()
        return StoredPlanner(row[0], json.loads(row[1]), json.loads(row[2])) if row else None

    def add_change(self, conn: Connection, actor: str, kind: str, version: int) -> None:
        """Record that ``actor`` stored ``version`` of ``kind`` (in the same transaction)."""
        conn.execute(
            insert(config_changes),
            [{"at": _now(), "actor": actor[:128], "kind": kind, "version": version}],
        )

    def versions(self) -> tuple[list[int], list[int]]:
        """All stored rule versions and planner versions (ascending)."""
        with self._errors("listing versions"), self.engine.connect() as conn:
            r = conn.scalars(select(cdm_rules.c.version).order_by(cdm_rules.c.version)).all()
            p = conn.scalars(
                select(planner_versions.c.version).order_by(planner_versions.c.version)
            ).all()
        return list(r), list(p)


def _write_statements(dialect: str):
    """(insert-if-new returning id, upsert of an instruction) for dialects with ON CONFLICT;
    (None, None) for others, which take the portable path."""
    if dialect == "sqlite":
        from sqlalchemy.dialects.sqlite import insert as dialect_insert
    elif dialect == "postgresql":
        from sqlalchemy.dialects.postgresql import insert as dialect_insert
    else:
        return None, None
    insert_new = (
        dialect_insert(predictions)
        .on_conflict_do_nothing(index_elements=["id"])
        .returning(predictions.c.id)
    )
    upsert = dialect_insert(cell_instructions)
    upsert = upsert.on_conflict_do_update(
        index_elements=["cell_id"],
        set_={c: getattr(upsert.excluded, c) for c in ("seq", "body", "updated_at")},
    )
    return insert_new, upsert


def _sqlite_pragmas(dbapi_conn, _record) -> None:
    cur = dbapi_conn.cursor()
    try:
        # WAL lets API readers run beside the engine's writes; NORMAL skips the fsync per
        # commit (a power cut may lose the last commits, never corrupt the file).
        cur.execute("PRAGMA journal_mode=WAL")
        cur.execute("PRAGMA synchronous=NORMAL")
        cur.execute("PRAGMA busy_timeout=5000")
    finally:
        cur.close()
