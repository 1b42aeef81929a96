"""The disk spool: predictions waiting for the cloud, in order, surviving edge restarts.

Every prediction goes through the spool (write-ahead), not only while the cloud is away: the
uplink appends what inference handed it, sends the oldest first, and deletes what the cloud
acknowledged. So a crash or a restart loses at most what was still in the in-memory handoff,
and replay after an outage is the ordinary send loop.

Storage: one SQLite file (stdlib ``sqlite3``) in WAL mode with ``synchronous=FULL``. Chosen
over append-only segment files because one transaction gives an atomic append, delete and
drop-oldest with crash safety, the rowid gives the order, and the file can be inspected with
the ``sqlite3`` shell; segment files would need their own framing, checksums and compaction.

Bounds and drop policy (DESIGN.md section 9: bounded queues that count what they drop):
``max_items`` and ``max_bytes`` bound the pending table. When an append would exceed them the
OLDEST pending predictions are deleted, counted (``dropped``, metric ``spool_dropped``) and
logged with their ids. Why oldest: the cloud decides on the newest state (old predictions are
already stale for control: the cloud has stopped the robot for staleness meanwhile), while
refusing new ones would blind the cell after the outage. The audit trail loses the oldest
part of a very long outage; the defaults hold about a day of one busy edge.

Predictions the cloud refuses as bad (4xx, see ``edge.delivery.uplink``) are moved to the
``parked`` table with the status and the reason, bounded by ``parked_max_items`` (drop
oldest, counted).

One spool belongs to one edge process: an exclusive ``flock`` on ``LOCK`` refuses a second.
``boot`` is a counter bumped at every open, part of the prediction ids
(``edge.pipeline.predictor``), so ids of a restarted edge never collide with those of an
earlier run (a per-run random nonce beside it covers a wiped spool).

A spool file that SQLite cannot open or whose ``PRAGMA quick_check`` fails at start is moved
aside (``spool.sqlite3.corrupt-<UTC time>``, with its ``-wal``/``-shm``, kept for forensics)
and a new one is opened; ``recovered`` says what happened (the runtime counts it and shows it
in ``/readyz``). What the corrupt file held is not replayed: a human may salvage it.
SQLite errors while running (disk full, I/O error, a page gone bad) propagate as
``sqlite3.Error``; the caller keeps its data and retries (``edge.delivery.uplink``).
"""

from __future__ import annotations

import contextlib
import fcntl
import logging
import os
import sqlite3
import threading
import time
from dataclasses import dataclass
from pathlib import Path

from edge.errors import ConfigError

__all__ = ["Spool", "SpoolItem", "error_kind"]

log = logging.getLogger(__name__)

_SCHEMA = """
CREATE TABLE IF NOT EXISTS pending (
    seq INTEGER PRIMARY KEY AUTOINCREMENT,
    id TEXT NOT NULL UNIQUE,
    body BLOB NOT NULL,
    size INTEGER NOT NULL,
    enqueued_at REAL NOT NULL
);
CREATE TABLE IF NOT EXISTS parked (
    seq INTEGER PRIMARY KEY AUTOINCREMENT,
    id TEXT NOT NULL,
    body BLOB NOT NULL,
    status INTEGER NOT NULL,
    reason TEXT NOT NULL,
    parked_at REAL NOT NULL
);
CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
"""


@dataclass(frozen=True)
class SpoolItem:
    """One waiting prediction: ``seq`` orders the spool, ``id`` is the idempotency key."""

    seq: int
    id: str
    body: bytes


class Spool:
    """Bounded, ordered, persistent queue of serialised predictions (see the module doc).

    Thread-safe: the uplink thread appends, peeks and removes; the health thread reads the
    depth. ``close()`` releases the directory lock.
    """

    def __init__(
        self,
        directory: Path,
        *,
        max_items: int = 200_000,
        max_bytes: int = 256 * 1024 * 1024,
        parked_max_items: int = 10_000,
    ) -> None:
        if max_items < 1 or max_bytes < 1 or parked_max_items < 1:
            raise ConfigError(
                f"spool bounds must be positive, got max_items={max_items}, "
                f"max_bytes={max_bytes}, parked_max_items={parked_max_items}"
            )
        self.directory = Path(directory)
        self.max_items = max_items
        self.max_bytes = max_bytes
        self.parked_max_items = parked_max_items
        self.dropped = 0
        self.parked_dropped = 0
        self._lock = threading.Lock()
        try:
            self.directory.mkdir(parents=True, exist_ok=True)
            self._lock_fd = os.open(self.directory / "LOCK", os.O_RDWR | os.O_CREAT, 0o644)
        except OSError as exc:
            raise ConfigError(f"cannot use spool directory {self.directory}: {exc}") from exc
        try:
            fcntl.flock(self._lock_fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as exc:
            os.close(self._lock_fd)
            raise ConfigError(
                f"spool directory {self.directory} is locked by another edge process; "
                "expected one spool per edge (give each edge its own --spool)"
            ) from exc
        self.path = self.directory / "spool.sqlite3"
        self.recovered: str | None = None
        try:
            try:
                row = self._open()
            except sqlite3.DatabaseError as exc:
                if error_kind(exc) != "corrupt":
                    raise
                self.recovered = self._move_aside(exc)
                row = self._open()
        except (sqlite3.Error, OSError) as exc:
            self._release_lock()
            raise ConfigError(f"spool {self.directory} is unusable: {exc}") from exc
        self._items, self._bytes = int(row[0]), int(row[1])
        if self._items:
            log.info("spool %s: %d predictions waiting from earlier runs", directory, self._items)

    # --- queries -----------------------------------------------------------------------------
    @property
    def depth(self) -> int:
        return self._items

    @property
    def nbytes(self) -> int:
        return self._bytes

    def parked_count(self) -> int:
        with self._lock:
            return int(self._db.execute("SELECT COUNT(*) FROM parked").fetchone()[0])

    @property
    def last_seq(self) -> int:
        """The newest seq ever given (0 for a new spool): items appended later are above it."""
        with self._lock:
            row = self._db.execute("SELECT seq FROM sqlite_sequence WHERE name = 'pending'")
            found = row.fetchone()
        return int(found[0]) if found else 0

    def peek_after(self, seq: int, n: int) -> list[SpoolItem]:
        """The ``n`` oldest waiting predictions appended after ``seq``, oldest first."""
        with self._lock:
            rows = self._db.execute(
                "SELECT seq, id, body FROM pending WHERE seq > ? ORDER BY seq LIMIT ?", (seq, n)
            ).fetchall()
        return [SpoolItem(int(s), str(i), bytes(b)) for s, i, b in rows]

    def peek(self, n: int) -> list[SpoolItem]:
        """The ``n`` oldest waiting predictions, oldest first."""
        with self._lock:
            rows = self._db.execute(
                "SELECT seq, id, body FROM pending ORDER BY seq LIMIT ?", (n,)
            ).fetchall()
        return [SpoolItem(int(s), str(i), bytes(b)) for s, i, b in rows]

    def parked(self, n: int = 100) -> list[tuple[str, int, str]]:
        """(id, status, reason) of the newest ``n`` parked predictions."""
        with self._lock:
            rows = self._db.execute(
                "SELECT id, status, reason FROM parked ORDER BY seq DESC LIMIT ?", (n,)
            ).fetchall()
        return [(str(i), int(s), str(r)) for i, s, r in rows]

    # --- changes -----------------------------------------------------------------------------
    def append(self, items: list[tuple[str, bytes]]) -> int:
        """Store ``(id, body)`` pairs at the end, in order; return how many old ones were
        dropped to stay within the bounds. An id already waiting is not stored twice."""
        if not items:
            return 0
        now = time.time()
        with self._lock:
            try:
                self._db.execute("BEGIN IMMEDIATE")
                for pid, body in items:
                    cur = self._db.execute(
                        "INSERT OR IGNORE INTO pending (id, body, size, enqueued_at) "
                        "VALUES (?, ?, ?, ?)",
                        (pid, body, len(body), now),
                    )
                    if cur.rowcount:
                        self._items += 1
                        self._bytes += len(body)
                dropped = self._enforce_bounds()
                self._db.execute("COMMIT")
            except sqlite3.Error:
                self._rollback_and_recount()
                raise
        return dropped

    def probe(self) -> None:
        """A write of a few predictions' size (raises ``sqlite3.Error`` while the spool cannot
        take that much: a full disk must not look healed by a write that fits in place)."""
        with self._lock:
            try:
                self._db.execute("BEGIN IMMEDIATE")
                self._db.execute(
                    "INSERT OR REPLACE INTO meta (key, value) VALUES ('probe', ?)", ("p" * 8192,)
                )
                self._db.execute("COMMIT")
            except sqlite3.Error:
                self._rollback_and_recount()
                raise

    def remove(self, seqs: list[int]) -> None:
        """Delete delivered predictions."""
        if not seqs:
            return
        with self._lock:
            try:
                self._db.execute("BEGIN IMMEDIATE")
                for chunk in _chunks(seqs, 500):
                    marks = ",".join("?" * len(chunk))
                    row = self._db.execute(
                        f"SELECT COUNT(*), COALESCE(SUM(size), 0) FROM pending "
                        f"WHERE seq IN ({marks})",
                        chunk,
                    ).fetchone()
                    self._db.execute(f"DELETE FROM pending WHERE seq IN ({marks})", chunk)
                    self._items -= int(row[0])
                    self._bytes -= int(row[1])
                self._db.execute("COMMIT")
            except sqlite3.Error:
                self._rollback_and_recount()
                raise

    def park(self, item: SpoolItem, status: int, reason: str) -> None:
        """Move a prediction the cloud refused from pending to parked (kept for a human)."""
        with self._lock:
            try:
                self._db.execute("BEGIN IMMEDIATE")
                self._db.execute(
                    "INSERT INTO parked (id, body, status, reason, parked_at) "
                    "VALUES (?, ?, ?, ?, ?)",
                    (item.id, item.body, status, reason[:2000], time.time()),
                )
                cur = self._db.execute("DELETE FROM pending WHERE seq = ?", (item.seq,))
                if cur.rowcount:
                    self._items -= 1
                    self._bytes -= len(item.body)
                over = self._db.execute("SELECT COUNT(*) FROM parked").fetchone()[0]
                over -= self.parked_max_items
                if over > 0:
                    self._db.execute(
                        "DELETE FROM parked WHERE seq IN "
                        "(SELECT seq FROM parked ORDER BY seq LIMIT ?)",
                        (over,),
                    )
                    self.parked_dropped += over
                    log.error("spool: parked table full, dropped the %d oldest parked", over)
                self._db.execute("COMMIT")
            except sqlite3.Error:
                self._rollback_and_recount()
                raise

    def close(self) -> None:
        with self._lock:
            try:
                self._db.close()
            finally:
                self._release_lock()

    # --- internals ---------------------------------------------------------------------------
    def _open(self) -> tuple[int, int]:
        """Connect, check, create the schema, bump ``boot``; (items, bytes) waiting."""
        self._db = sqlite3.connect(self.path, check_same_thread=False, isolation_level=None)
        try:
            check = self._db.execute("PRAGMA quick_check").fetchall()
            if check != [("ok",)]:
                raise sqlite3.DatabaseError(f"quick_check: {'; '.join(r[0] for r in check[:3])}")
            self._db.execute("PRAGMA journal_mode=WAL")
            self._db.execute("PRAGMA synchronous=FULL")
            self._db.executescript(_SCHEMA)
            self.boot = self._bump_boot()
            return self._db.execute(
                "SELECT COUNT(*), COALESCE(SUM(size), 0) FROM pending"
            ).fetchone()
        except sqlite3.Error:
            self._db.close()
            raise

    def _move_aside(self, exc: sqlite3.Error) -> str:
        stamp = time.strftime("%Y%m%dT%H%M%SZ", time.gmtime())
        aside = self.path.with_name(f"{self.path.name}.corrupt-{stamp}")
        for suffix in ("", "-wal", "-shm"):
            src = Path(f"{self.path}{suffix}")
            if src.exists():
                os.replace(src, f"{aside}{suffix}")
        message = f"spool {self.path} was unusable ({exc}); moved aside to {aside.name}"
        log.error("%s; a new spool was opened (its predictions are not replayed)", message)
        return message

    def _bump_boot(self) -> int:
        self._db.execute("BEGIN IMMEDIATE")
        row = self._db.execute("SELECT value FROM meta WHERE key = 'boot'").fetchone()
        boot = int(row[0]) + 1 if row else 1
        self._db.execute("INSERT OR REPLACE INTO meta (key, value) VALUES ('boot', ?)", (boot,))
        self._db.execute("COMMIT")
        return boot

    def _enforce_bounds(self) -> int:
        """Delete the oldest pending rows until both bounds hold (inside a transaction)."""
        dropped = 0
        first_id = last_id = None
        while self._items > self.max_items or self._bytes > self.max_bytes:
            need = max(self._items - self.max_items, 1)
            rows = self._db.execute(
                "SELECT seq, id, size FROM pending ORDER BY seq LIMIT ?", (min(need, 1000),)
            ).fetchall()
            if not rows:
                break
            take = []
            for seq, pid, size in rows:
                if self._items <= self.max_items and self._bytes <= self.max_bytes:
                    break
                take.append(seq)
                self._items -= 1
                self._bytes -= int(size)
                first_id = first_id or pid
                last_id = pid
            for chunk in _chunks(take, 500):
                marks = ",".join("?" * len(chunk))
                self._db.execute(f"DELETE FROM pending WHERE seq IN ({marks})", chunk)
            dropped += len(take)
        if dropped:
            self.dropped += dropped
            log.error(
                "spool full (%d items / %d bytes max): dropped the %d OLDEST predictions "
                "(%s .. %s); %d dropped since start",
                self.max_items,
                self.max_bytes,
                dropped,
                first_id,
                last_id,
                self.dropped,
            )
        return dropped

    def _rollback_and_recount(self) -> None:
        with contextlib.suppress(sqlite3.Error):  # no transaction may be open
            self._db.execute("ROLLBACK")
        row = self._db.execute("SELECT COUNT(*), COALESCE(SUM(size), 0) FROM pending").fetchone()
        self._items, self._bytes = int(row[0]), int(row[1])

    def _release_lock(self) -> None:
        try:
            fcntl.flock(self._lock_fd, fcntl.LOCK_UN)
        finally:
            os.close(self._lock_fd)


def error_kind(exc: sqlite3.Error) -> str:
    """A short name for what went wrong: ``disk_full``, ``io``, ``corrupt``, ``locked``,
    ``readonly``, else SQLite's own error name (``sqlite_errorname``) in lower case."""
    name = getattr(exc, "sqlite_errorname", None)
    if name is None:  # raised by us (quick_check) or a driver error without a code
        return "corrupt" if isinstance(exc, sqlite3.DatabaseError) else "error"
    for prefix, kind in _KINDS:
        if name.startswith(prefix):
            return kind
    return name.lower().removeprefix("sqlite_")


_KINDS = (
    ("SQLITE_FULL", "disk_full"),
    ("SQLITE_IOERR", "io"),
    ("SQLITE_CORRUPT", "corrupt"),
    ("SQLITE_NOTADB", "corrupt"),
    ("SQLITE_BUSY", "locked"),
    ("SQLITE_LOCKED", "locked"),
    ("SQLITE_READONLY", "readonly"),
)


def _chunks(values: list[int], size: int) -> list[list[int]]:
    return [values[i : i + size] for i in range(0, len(values), size)]
