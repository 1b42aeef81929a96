"""Persistence (SQLAlchemy 2 Core): the prediction audit trail, each cell's latest
instruction, every version of the CDM rules and of the planner (examples + tree), who made
each version (``config_changes``), a bounded history of instructions for the dashboard's
timeline (``instruction_history``: the last ``history_seconds``, at most ``history_max_rows``
rows; pruned by the writer as it appends, an unacknowledged latch's stop kept), and the
tables of ``cloud.engine.records`` (owner epochs, telemetry seen, latches, acknowledgements).
Predictions and history older than ``retention_days`` are deleted by
``cloud.engine.retention``; the per-cell tables are never pruned.

SQLite (WAL, ``synchronous=FULL``: a batch is acknowledged only after its commit reached the
disk) by default, PostgreSQL at scale (both tested). One engine per process, created by
``Store`` and disposed by ``close``. Writes come from the database writer thread
(``cloud.engine.writer``) in one transaction per group of requests (``transaction``); reads for
the API come from worker threads with their own connections. Driver and SQLAlchemy errors
leave this module as ``StoreError`` (cause kept). Tables are created on start; columns
added since (``_ADDED_COLUMNS``) are added to an older database then.
"""

from __future__ import annotations

import json
import re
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
    exists,
    func,
    insert,
    inspect,
    select,
    text,
    update,
)
from sqlalchemy.engine import Engine, make_url
from sqlalchemy.exc import SQLAlchemyError
from sqlalchemy.pool import StaticPool

from cloud.errors import StoreError
from shared.messages import SHA256_PREFIX, Instruction, Prediction

__all__ = [
    "PredictionRecord",
    "SessionLimits",
    "Store",
    "Stored",
    "StoredPlanner",
    "StoredRules",
    "aware",
]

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
    # why it was (not) applied: applied | late | old (NULL in rows older than the column)
    Column("status", String(16), nullable=True),
    # captured_at on the server's clock (the edge's clock offset applied)
    Column("captured_server_at", DateTime(timezone=True), nullable=True),
    # the models that made it, JSON [{name, version, sha256}] (provenance): NULL when the edge
    # named none (older edges, rows from before); a column of its own so that an incident's
    # model can be looked up without parsing every body
    Column("models", Text, nullable=True),
    Index("ix_predictions_cell_num", "cell_id", "num"),
    # retention walks the rows by age (cloud.engine.retention)
    Index("ix_predictions_received", "received_at", "num"),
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


# ---- per-cell safety records (their queries are in cloud.engine.records) -------------------------
cell_leases = Table(  # the owner epoch of every cell: the high bits of its seq
    "cell_leases",
    metadata,
    Column("cell_id", String(64), primary_key=True),
    Column("epoch", BigInteger, nullable=False),
    Column("owner", String(128), nullable=False),
    Column("acquired_at", DateTime(timezone=True), nullable=False),
)
database_owner = Table(  # SQLite: the one engine that may write the file, by epoch
    "database_owner",
    metadata,
    Column("scope", String(16), primary_key=True),
    Column("epoch", BigInteger, nullable=False),
    Column("owner", String(128), nullable=False),
    Column("acquired_at", DateTime(timezone=True), nullable=False),
)
cloud_replicas = Table(  # where each replica (lease owner) takes forwarded requests
    "cloud_replicas",
    metadata,
    Column("owner", String(128), primary_key=True),
    Column("url", String(512), nullable=False),
    Column("started_at", DateTime(timezone=True), nullable=False),
)
cell_telemetry = Table(  # cells whose robot telemetry was seen once: expected from then on
    "cell_telemetry",
    metadata,
    Column("cell_id", String(64), primary_key=True),
    Column("first_seen_at", DateTime(timezone=True), nullable=False),
)
cell_latches = Table(  # latched danger stops waiting for an acknowledgement
    "cell_latches",
    metadata,
    Column("cell_id", String(64), primary_key=True),
    Column("seq", BigInteger, nullable=False),
    Column("latched_at", DateTime(timezone=True), nullable=False),
)
acknowledgements = Table(  # audit: who released which latched stop, when
    "acknowledgements",
    metadata,
    Column("num", _BigId, primary_key=True, autoincrement=True),
    Column("cell_id", String(64), nullable=False),
    Column("by", String(128), nullable=False),
    Column("at", DateTime(timezone=True), nullable=False),
    Column("latched_seq", BigInteger, nullable=False),
    Index("ix_acknowledgements_cell", "cell_id", "num"),
)

#: Columns added to existing tables after their first release: (table, column, SQL type).
_ADDED_COLUMNS = (
    ("predictions", "status", "VARCHAR(16)"),
    ("predictions", "captured_server_at", "TIMESTAMP WITH TIME ZONE"),
    ("predictions", "models", "TEXT"),
)
#: Indexes added to existing tables after their first release (created on start if missing).
_ADDED_INDEXES = ("ix_predictions_received",)


@dataclass(frozen=True)
class PredictionRecord:
    prediction: Prediction
    received_at: datetime
    applied: bool
    status: str | None = None
    captured_server_at: datetime | None = None
    num: int | None = None  # the row's insertion number: the audit trail's paging cursor


@dataclass(frozen=True)
class Stored:
    """A prediction to insert: when it was received and captured (server clock), and
    ``status`` (``applied`` until the engine says late, or ``old`` from the start)."""

    prediction: Prediction
    received_at: datetime
    captured_server_at: datetime
    status: str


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


def aware(t: datetime) -> datetime:
    """``t`` with UTC attached when it has no zone (SQLite hands timestamps back without
    one; they were written in UTC)."""
    return t if t.tzinfo is not None else t.replace(tzinfo=UTC)


def _now() -> datetime:
    return datetime.now(UTC)


@dataclass(frozen=True)
class SessionLimits:
    """What every PostgreSQL session of the service carries (``HRC_CLOUD_DATABASE_*``, the
    same defaults; seconds, 0: off), so that neither a hung replica nor a vanished peer keeps
    locks: statement, lock and idle-in-transaction timeouts; TCP keepalives at both ends
    (libpq's for a server that vanished, the server's ``tcp_keepalives_*`` for a client host
    that did: its session, and the advisory locks of its cells, end with it); and for the
    lease connection alone an idle-session timeout (its keeper pings it many times within:
    a replica that stops pinging, hung or stopped, loses the session and its cells).
    SQLite ignores them."""

    statement_timeout: float = 30.0
    lock_timeout: float = 5.0
    idle_in_transaction_timeout: float = 30.0
    keepalives_idle: int = 10
    keepalives_interval: int = 5
    keepalives_count: int = 3
    lease_idle_timeout: float = 10.0

    @classmethod
    def from_settings(cls, settings: Any) -> SessionLimits:
        """From the service's ``Settings`` (their ``database_*`` fields)."""
        return cls(
            statement_timeout=settings.database_statement_timeout,
            lock_timeout=settings.database_lock_timeout,
            idle_in_transaction_timeout=settings.database_idle_in_transaction_timeout,
            keepalives_idle=settings.database_keepalives_idle,
            keepalives_interval=settings.database_keepalives_interval,
            keepalives_count=settings.database_keepalives_count,
            lease_idle_timeout=settings.lease_idle_timeout,
        )

    def connect_args(self, options: str | None = None) -> dict[str, Any]:
        """psycopg's (libpq's) connection parameters; ``options``: the URL's own, kept."""
        server = {
            "statement_timeout": _ms(self.statement_timeout),
            "lock_timeout": _ms(self.lock_timeout),
            "idle_in_transaction_session_timeout": _ms(self.idle_in_transaction_timeout),
            "tcp_keepalives_idle": self.keepalives_idle,
            "tcp_keepalives_interval": self.keepalives_interval,
            "tcp_keepalives_count": self.keepalives_count,
        }
        mine = " ".join(f"-c {name}={value}" for name, value in server.items())
        args: dict[str, Any] = {"options": f"{options} {mine}" if options else mine}
        if self.keepalives_idle > 0:
            args.update(
                keepalives=1,
                keepalives_idle=self.keepalives_idle,
                keepalives_interval=self.keepalives_interval,
                keepalives_count=self.keepalives_count,
            )
        return args


def _ms(seconds: float) -> int:
    return round(seconds * 1000)


class Store:
    def __init__(
        self,
        url: str,
        *,
        history_seconds: float = 600.0,
        history_max_rows: int = 100_000,
        clock: Callable[[], float] = time.time,
        session: SessionLimits | None = None,
    ) -> None:
        self.session = session or SessionLimits()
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
            if self.dialect == "postgresql":
                options = parsed.query.get("options")
                kwargs["connect_args"] = self.session.connect_args(
                    options if isinstance(options, str) else None
                )
        try:
            self.engine: Engine = create_engine(parsed, **kwargs)
        except (SQLAlchemyError, ImportError) as exc:
            raise StoreError(f"cannot open database {parsed!r}: {exc}") from exc
        if self.dialect == "sqlite":
            event.listen(self.engine, "connect", _sqlite_pragmas)
        self._writer: Connection | None = None
        #: run first in every write transaction (``transaction``, the owner epochs): raises
        #: when this process may no longer write (``cloud.engine.lease.FileLease``)
        self.fence: Callable[[Connection], None] | None = None
        # Statements built once: constructing an upsert costs more than running it.
        self._insert_new, self._upsert_instruction = _write_statements(self.dialect)

    def close(self) -> None:
        if self._writer is not None:
            self._writer.close()
            self._writer = None
        self.engine.dispose()

    @contextmanager
    def translate_errors(self, what: str) -> Iterator[None]:
        try:
            yield
        except SQLAlchemyError as exc:
            raise StoreError(f"database: {what} failed: {type(exc).__name__}: {exc}") from exc

    def create_schema(self) -> None:
        with self.translate_errors("creating tables"):
            metadata.create_all(self.engine)
            with self.engine.begin() as conn:
                have = {
                    t: {c["name"] for c in inspect(conn).get_columns(t)}
                    for t in {t for t, _, _ in _ADDED_COLUMNS}
                }
                for table, column, kind in _ADDED_COLUMNS:
                    if column not in have[table]:
                        conn.exec_driver_sql(f"ALTER TABLE {table} ADD COLUMN {column} {kind}")
                columns = {c["name"] for c in inspect(conn).get_columns("predictions")}
                for index in predictions.indexes:
                    # (where the table has its columns)
                    if index.name in _ADDED_INDEXES and {c.name for c in index.columns} <= columns:
                        index.create(conn, checkfirst=True)

    def ping(self) -> None:
        with self.translate_errors("ping"), self.engine.connect() as conn:
            conn.execute(text("SELECT 1"))

    @contextmanager
    def reading(self, what: str) -> Iterator[Connection]:
        """A connection for reads (not the writer's); errors leave as ``StoreError`` naming
        ``what``."""
        with self.translate_errors(what), self.engine.connect() as conn:
            yield conn

    @contextmanager
    def transaction(self) -> Iterator[Connection]:
        """One write transaction: committed on exit, rolled back on any exception.

        For the single writer (the engine, one transaction at a time): it keeps one
        connection open between transactions and replaces it after a database error."""
        with self.translate_errors("write transaction"):
            if self._writer is None:
                self._writer = self.engine.connect()
            conn = self._writer
            try:
                with conn.begin():
                    if self.fence is not None:
                        self.fence(conn)
                    yield conn
            except Exception:
                self._writer = None
                conn.close()
                raise

    # ---- predictions -------------------------------------------------------------------

    def insert_predictions(self, conn: Connection, items: Sequence[Stored]) -> set[str]:
        """Insert the rows whose id is new; returns the inserted ids.

        ``items`` must not repeat an id (the engine removes in-batch repeats first)."""
        if not items:
            return set()
        rows: list[dict[str, Any]] = [
            {
                "id": s.prediction.id,
                "cell_id": s.prediction.cell_id,
                "camera_id": s.prediction.camera_id,
                "edge_id": s.prediction.edge_id,
                "captured_at": s.prediction.captured_at.astimezone(UTC),
                "received_at": s.received_at,
                "applied": s.status == "applied",
                "body": s.prediction.model_dump_json(),
                "status": s.status,
                "captured_server_at": s.captured_server_at,
                "models": _models_json(s.prediction),
            }
            for s in items
        ]
        if self._insert_new is not None:
            return {r[0] for r in conn.execute(self._insert_new, rows)}
        ids = [r["id"] for r in rows]
        existing = set(conn.scalars(select(predictions.c.id).where(predictions.c.id.in_(ids))))
        new = [r for r in rows if r["id"] not in existing]
        if new:
            conn.execute(insert(predictions), new)
        return {r["id"] for r in new}

    def mark_late(self, conn: Connection, ids: Iterable[str]) -> None:
        ids = list(ids)
        if ids:
            conn.execute(
                update(predictions)
                .where(predictions.c.id.in_(ids))
                .values(applied=False, status="late")
            )

    def predictions_of(
        self,
        cell_id: str,
        limit: int,
        *,
        model_sha256: str | None = None,
        before: int | None = None,
    ) -> list[PredictionRecord]:
        """The newest ``limit`` stored predictions of a cell, newest first; with
        ``model_sha256`` (a ``ModelRef.sha256``) only those a model of that file made; with
        ``before`` only rows inserted before that ``num`` (the next page: keyset paging, so
        rows arriving meanwhile neither repeat nor hide older ones)."""
        c = predictions.c
        q = (
            select(c.body, c.received_at, c.applied, c.status, c.captured_server_at, c.num)
            .where(c.cell_id == cell_id)
            .order_by(c.num.desc())
            .limit(limit)
        )
        if before is not None:
            q = q.where(c.num < before)
        if model_sha256 is not None:
            if not re.fullmatch(f"[0-9a-f]{{{SHA256_PREFIX}}}", model_sha256):
                raise ValueError(f"model_sha256 must be {SHA256_PREFIX} lowercase hex digits")
            # the column's compact JSON (_models_json); hex digits need no LIKE escaping
            q = q.where(c.models.like(f'%"sha256":"{model_sha256}"%'))
        with self.translate_errors("reading predictions"), self.engine.connect() as conn:
            rows = conn.execute(q).all()
        return [
            PredictionRecord(
                Prediction.model_validate_json(b),
                aware(r),
                bool(a),
                st,
                aware(at) if at is not None else None,
                num,
            )
            for b, r, a, st, at, num in rows
        ]

    def count_predictions(self) -> int:
        with self.translate_errors("counting predictions"), self.engine.connect() as conn:
            return int(conn.execute(text("SELECT count(*) FROM predictions")).scalar_one())

    # ---- instructions ------------------------------------------------------------------

    def save_instructions(self, conn: Connection, items: Iterable[Instruction]) -> None:
        """Upsert each cell's instruction unless the stored one has a higher or equal seq (an
        engine that lost a cell never overwrites its new owner's row)."""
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
            where = cell_instructions.c.cell_id == r["cell_id"]
            exists = conn.execute(select(cell_instructions.c.seq).where(where)).first()
            if exists is None:
                conn.execute(insert(cell_instructions), [r])
            elif exists[0] < r["seq"]:
                conn.execute(
                    update(cell_instructions)
                    .where(where)
                    .values(seq=r["seq"], body=r["body"], updated_at=r["updated_at"])
                )

    def _append_history(self, conn: Connection, rows: list[dict[str, Any]]) -> None:
        if self._history_seconds <= 0:
            return
        conn.execute(
            insert(instruction_history),
            [
                {k: r[k] for k in ("cell_id", "seq", "body")} | {"issued_at": r["updated_at"]}
                for r in rows
            ],
        )
        now = self._clock()
        if now - self._pruned < _PRUNE_EVERY:
            return
        self._pruned = now
        cutoff = datetime.fromtimestamp(now - self._history_seconds, UTC)
        h, latch = instruction_history.c, cell_latches.c
        # an unacknowledged latch's stop stays: the record of why the cell is stopped
        unlatched = ~exists().where(latch.cell_id == h.cell_id, latch.seq == h.seq)
        conn.execute(delete(instruction_history).where(h.issued_at < cutoff, unlatched))
        newest = conn.execute(select(func.max(h.num))).scalar()
        if newest is not None and newest > self._history_max_rows:
            conn.execute(
                delete(instruction_history).where(
                    h.num <= newest - self._history_max_rows, unlatched
                )
            )

    def load_instructions(self) -> list[Instruction]:
        with self.translate_errors("loading instructions"), self.engine.connect() as conn:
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
        with self.translate_errors("loading rules"), self.engine.connect() as conn:
            row = conn.execute(q.limit(1)).first()
        return StoredRules(row[0], json.loads(row[1])) if row else None

    def add_planner(
        self, conn: Connection, version: int, examples: list[dict[str, Any]], tree: dict[str, Any]
    ) -> None:
        conn.execute(
            insert(planner_versions),
            [
                {
                    "version": version,
                    "examples": json.dumps(examples),
                    "tree": json.dumps(tree),
                    "created_at": _now(),
                }
            ],
        )

    def latest_planner(self) -> StoredPlanner | None:
        q = select(planner_versions.c.version, planner_versions.c.examples, planner_versions.c.tree)
        q = q.order_by(planner_versions.c.version.desc()).limit(1)
        with self.translate_errors("loading planner"), self.engine.connect() as conn:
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
        with self.translate_errors("listing versions"), self.engine.connect() as conn:
            r = conn.scalars(select(cdm_rules.c.version).order_by(cdm_rules.c.version)).all()
            p = conn.scalars(
                select(planner_versions.c.version).order_by(planner_versions.c.version)
            ).all()
        return list(r), list(p)


def _models_json(p: Prediction) -> str | None:
    if p.models is None:
        return None
    return json.dumps([m.model_dump(mode="json") for m in p.models], separators=(",", ":"))


def _write_statements(dialect: str):
    """(insert-if-new returning id, upsert of an instruction) for dialects with ON CONFLICT;
    (None, None) for others, which take the portable path."""
    dialect_insert: Callable[..., Any]  # the sqlite or the postgresql one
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
        where=cell_instructions.c.seq < upsert.excluded.seq,
    )
    return insert_new, upsert


def _sqlite_pragmas(dbapi_conn, _record) -> None:
    cur = dbapi_conn.cursor()
    try:
        # Incremental: pages freed by retention's deletes can be given back to the file
        # system in small steps (cloud.engine.retention). Takes effect only in a new file
        # (before its first table); an older file reuses its free pages instead.
        cur.execute("PRAGMA auto_vacuum=INCREMENTAL")
        # WAL lets API readers run beside the engine's writes. FULL syncs every commit: the
        # edge deletes what we acknowledged, so an acknowledged batch must survive a power
        # cut (group commit keeps the cost to one fsync per group).
        cur.execute("PRAGMA journal_mode=WAL")
        cur.execute("PRAGMA synchronous=FULL")
        cur.execute("PRAGMA busy_timeout=5000")
    finally:
        cur.close()
