"""Per-cell safety records in the database: owner epochs, telemetry seen, latched stops and
their acknowledgements (tables in ``cloud.store``).

- **Owner epoch** (``cell_leases``): every time an engine takes a cell (its first claim,
  every restart, every owner change) the cell's epoch goes up by one, and that engine numbers
  the cell's instructions ``seq = epoch * 2**32 + n`` (n = 1, 2, ...). So seq is strictly
  increasing per cell across restarts and owners, even when the previous owner published
  stops it never managed to store (a locked or unreachable database): they all lie below
  the new epoch. A brand-new cell starts at epoch 0 (seq 1, 2, ...); a cell stored before
  epochs existed starts above its stored seq.
- **Telemetry seen** (``cell_telemetry``): a cell whose robot telemetry was reported once
  expects it from then on, across restarts (missing telemetry is unknown contact).
- **Latches** (``cell_latches``) and **acknowledgements** (audit) of latched danger stops.
- **Database owner** (``database_owner``, SQLite): the engine that owns the whole file and
  its epoch, taken at start (one more than the last one's); every write transaction first
  checks that the row is still its own (``holds_database``), so an engine another one took
  the file from can never write again.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from datetime import UTC, datetime

from sqlalchemy import Connection, delete, insert, select, update

from cloud.store import (
    Store,
    acknowledgements,
    aware,
    cell_instructions,
    cell_latches,
    cell_leases,
    cell_telemetry,
    database_owner,
)

__all__ = [
    "EPOCH_SHIFT",
    "Acknowledgement",
    "Claim",
    "Holder",
    "acknowledge",
    "acknowledgements_of",
    "add_telemetry_seen",
    "bump_epochs",
    "claimed_cells",
    "database_holder",
    "fenced",
    "holds_database",
    "load_latches",
    "load_telemetry_seen",
    "set_latches",
    "take_database",
]

#: seq = epoch << EPOCH_SHIFT | n: 2**32 instructions per ownership of a cell.
EPOCH_SHIFT = 32


@dataclass(frozen=True)
class Claim:
    """What an engine learns when it takes a cell: its new epoch, whether the cell's
    telemetry was seen before (so it is expected), and its latch (the seq that latched)."""

    epoch: int
    telemetry_seen: bool = False
    latched_seq: int | None = None


@dataclass(frozen=True)
class Acknowledgement:
    cell_id: str
    by: str
    at: datetime
    latched_seq: int


@dataclass(frozen=True)
class Holder:
    """Who owns a SQLite database file (``database_owner``)."""

    epoch: int
    owner: str  # host:pid:random (``cloud.engine.lease.new_owner_id``)
    acquired_at: datetime

    def describe(self) -> str:
        since = aware(self.acquired_at).isoformat(timespec="seconds")
        parts = self.owner.split(":")
        who = f"pid {parts[1]} on {parts[0]}, " if len(parts) == 3 and parts[1].isdigit() else ""
        return f"{who}owner {self.owner}, epoch {self.epoch} since {since}"


#: The ``database_owner`` row of a SQLite file's engine.
_FILE_SCOPE = "sqlite-file"


def _now() -> datetime:
    return datetime.now(UTC)


def take_database(store: Store, owner: str) -> int:
    """Make ``owner`` the database's owner with a new epoch (one more than the last; 0 for
    the first) and return it; the caller must hold the database's file lock."""
    c = database_owner.c
    with store.translate_errors("taking the database's owner epoch"):
        database_owner.create(store.engine, checkfirst=True)
        with store.engine.begin() as conn:
            row = {"owner": owner[:128], "acquired_at": _now()}
            # the UPDATE first: it takes the write lock, so the epoch read back is ours
            q = update(database_owner).where(c.scope == _FILE_SCOPE)
            if conn.execute(q.values(epoch=c.epoch + 1, **row)).rowcount == 0:
                conn.execute(insert(database_owner), [{"scope": _FILE_SCOPE, "epoch": 0, **row}])
            return int(conn.execute(select(c.epoch).where(c.scope == _FILE_SCOPE)).scalar_one())


def holds_database(conn: Connection, epoch: int, owner: str) -> bool:
    """Whether ``owner`` with ``epoch`` still owns the database: the fencing check, run first
    in every write transaction. A write (of nothing) rather than a read, so the check and
    the transaction's writes hold one write lock: no other engine can take the file between
    them."""
    c = database_owner.c
    q = update(database_owner).where(
        c.scope == _FILE_SCOPE, c.epoch == epoch, c.owner == owner[:128]
    )
    return conn.execute(q.values(epoch=c.epoch)).rowcount == 1


def database_holder(conn: Connection) -> Holder | None:
    """The database's owner (None before any engine took it)."""
    c = database_owner.c
    q = select(c.epoch, c.owner, c.acquired_at).where(c.scope == _FILE_SCOPE)
    row = conn.execute(q).first()
    return Holder(int(row[0]), row[1], aware(row[2])) if row is not None else None


def bump_epochs(store: Store, cells: Iterable[str], owner: str) -> dict[str, Claim]:
    """Take a new epoch for each cell (in one transaction of its own) and return the
    claims; the caller must hold the cells' leases."""
    cells = sorted(set(cells))
    if not cells:
        return {}
    out: dict[str, Claim] = {}
    with store.translate_errors("taking owner epochs"), store.engine.begin() as conn:
        if store.fence is not None:
            store.fence(conn)
        seen = set(
            conn.scalars(
                select(cell_telemetry.c.cell_id).where(cell_telemetry.c.cell_id.in_(cells))
            )
        )
        latched = dict(
            conn.execute(
                select(cell_latches.c.cell_id, cell_latches.c.seq).where(
                    cell_latches.c.cell_id.in_(cells)
                )
            ).all()
        )
        old = dict(
            conn.execute(
                select(cell_leases.c.cell_id, cell_leases.c.epoch).where(
                    cell_leases.c.cell_id.in_(cells)
                )
            ).all()
        )
        seqs = dict(
            conn.execute(
                select(cell_instructions.c.cell_id, cell_instructions.c.seq).where(
                    cell_instructions.c.cell_id.in_(cells)
                )
            ).all()
        )
        for cell in cells:
            floor = (seqs[cell] >> EPOCH_SHIFT) + 1 if cell in seqs else 0
            epoch = max(old[cell] + 1 if cell in old else 0, floor)
            row = {"epoch": epoch, "owner": owner[:128], "acquired_at": _now()}
            if cell in old:
                conn.execute(update(cell_leases).where(cell_leases.c.cell_id == cell), [row])
            else:
                conn.execute(insert(cell_leases), [{"cell_id": cell, **row}])
            out[cell] = Claim(epoch, cell in seen, latched.get(cell))
    return out


def fenced(conn: Connection, epochs: dict[str, int | None]) -> set[str]:
    """The cells whose stored epoch is not the one given (another engine took them since):
    the fencing check of a write. The rows are read ``FOR SHARE`` (PostgreSQL), so an epoch
    bump by a new owner waits until this transaction has committed."""
    if not epochs:
        return set()
    c = cell_leases.c
    q = select(c.cell_id, c.epoch).where(c.cell_id.in_(sorted(epochs))).with_for_update(read=True)
    stored = dict(conn.execute(q).all())
    return {cell for cell, epoch in epochs.items() if epoch is None or stored.get(cell) != epoch}


def claimed_cells(store: Store) -> set[str]:
    """Every cell an engine ever claimed (it has an epoch)."""
    with store.translate_errors("loading claimed cells"), store.engine.connect() as conn:
        return set(conn.scalars(select(cell_leases.c.cell_id)))


def load_telemetry_seen(store: Store) -> set[str]:
    with store.translate_errors("loading telemetry seen"), store.engine.connect() as conn:
        return set(conn.scalars(select(cell_telemetry.c.cell_id)))


def add_telemetry_seen(conn: Connection, cells: Iterable[str]) -> None:
    cells = sorted(set(cells))
    if not cells:
        return
    have = set(
        conn.scalars(select(cell_telemetry.c.cell_id).where(cell_telemetry.c.cell_id.in_(cells)))
    )
    rows = [{"cell_id": c, "first_seen_at": _now()} for c in cells if c not in have]
    if rows:
        conn.execute(insert(cell_telemetry), rows)


def load_latches(store: Store) -> dict[str, int]:
    """Cell -> the seq of the stop that latched."""
    with store.translate_errors("loading latches"), store.engine.connect() as conn:
        return dict(conn.execute(select(cell_latches.c.cell_id, cell_latches.c.seq)).all())


def set_latches(conn: Connection, latched: dict[str, int]) -> None:
    """Store latches that began (cell -> seq); an existing latch row is kept."""
    if not latched:
        return
    have = set(
        conn.scalars(select(cell_latches.c.cell_id).where(cell_latches.c.cell_id.in_(latched)))
    )
    rows = [
        {"cell_id": c, "seq": s, "latched_at": _now()} for c, s in latched.items() if c not in have
    ]
    if rows:
        conn.execute(insert(cell_latches), rows)


def acknowledge(conn: Connection, cell_id: str, by: str, latched_seq: int) -> None:
    """Release a latch and audit who did it."""
    conn.execute(delete(cell_latches).where(cell_latches.c.cell_id == cell_id))
    conn.execute(
        insert(acknowledgements),
        [{"cell_id": cell_id, "by": by[:128], "at": _now(), "latched_seq": latched_seq}],
    )


def acknowledgements_of(store: Store, cell_id: str, limit: int = 100) -> list[Acknowledgement]:
    """A cell's acknowledgements, oldest first."""
    c = acknowledgements.c
    q = select(c.cell_id, c.by, c.at, c.latched_seq).where(c.cell_id == cell_id)
    with store.translate_errors("reading acknowledgements"), store.engine.connect() as conn:
        rows = conn.execute(q.order_by(c.num).limit(limit)).all()
    return [Acknowledgement(cell, by, aware(at), seq) for cell, by, at, seq in rows]
