"""One decision engine per cell (DESIGN.md section 8): who may derive a cell's instructions.

- **SQLite** (``FileLease``): one engine per database file. An exclusive ``flock`` on the
  database file itself (so on every name of it: a symlink, a hard link) is held for the
  process's life; a second process (a second ``hrc cloud``, or ``uvicorn --workers 2``)
  fails to start with one line naming the file and the engine holding it (its
  ``database_owner`` row). Every cell belongs to the holder. The holder also takes an owner
  epoch for the file at start, and every write transaction checks it first
  (``records.holds_database``): should the lock ever fail to exclude, the engine the file
  was taken from writes nothing more, loses every cell (``not_owner`` stops) and is not
  ready; a keeper thread notices it within ``check_interval`` without a write, too.
- **PostgreSQL** (``AdvisoryLease``): a lease per cell, a session-level advisory lock
  (``pg_try_advisory_lock(lock_key(cell))``) held on one dedicated connection. PostgreSQL
  releases a session's locks when the session ends, so a killed process's cells are free as
  soon as its connection drops; a keeper thread checks the connection every
  ``check_interval`` (a lost connection loses every cell at once: the engine then answers
  them with ``not_owner`` stops) and retries the cells it wants but does not own every
  ``retry_interval`` (all of them in one query), which is how a cell is taken over. Both are
  fractions of ``stale_after``, a quarter and an eighth (docs/cloud.md, "One engine per cell",
  has the scale-out design).

Every claim takes a new owner epoch for the cell (``cloud.engine.records.bump_epochs``): the high
bits of its seq. An engine never answers a cell it does not own with anything but a stop.
"""

from __future__ import annotations

import contextlib
import fcntl
import hashlib
import logging
import os
import socket
import threading
import time
import urllib.parse
import uuid
from collections.abc import Callable, Iterable
from pathlib import Path

from sqlalchemy import Connection, create_engine, text
from sqlalchemy.engine import make_url
from sqlalchemy.exc import SQLAlchemyError

from cloud.engine import records
from cloud.errors import ConfigError, FencedError, StoreError
from cloud.store import Store

__all__ = [
    "AdvisoryLease",
    "FileLease",
    "FileLock",
    "Lease",
    "lock_key",
    "new_owner_id",
    "open_lease",
]

log = logging.getLogger(__name__)


def new_owner_id() -> str:
    """host:pid:random, stored with each epoch (who took the cell, for the audit)."""
    return f"{socket.gethostname()[:64]}:{os.getpid()}:{uuid.uuid4().hex[:8]}"


def lock_key(cell_id: str) -> int:
    """The cell's advisory lock key: 64 bits of sha256, signed (PostgreSQL's bigint)."""
    digest = hashlib.sha256(b"hrc-cell-lease\0" + cell_id.encode()).digest()
    return int.from_bytes(digest[:8], "big", signed=True)


class Lease:
    """Which cells this process owns and with which epoch. Thread-safe."""

    def __init__(self, store: Store, owner: str | None = None) -> None:
        self.store = store
        self.owner = owner or new_owner_id()
        self._claims: dict[str, records.Claim] = {}
        self._lock: threading.Lock | threading.RLock = threading.Lock()
        self.problem: str | None = None  # set while the lease cannot be trusted
        #: writes check the cells' stored epochs (``records.fenced``): where ownership can
        #: change under a running engine
        self.fencing = False

    def open(self) -> None:
        """Acquire what the process needs before it serves (``ConfigError`` if it may not)."""

    @property
    def keeper_alive(self) -> bool:
        """Whether the keeper thread runs (True where none is needed, or it was stopped)."""
        return True

    def close(self) -> None:
        with self._lock:
            self._claims.clear()

    def owns(self, cell_id: str) -> bool:
        return cell_id in self._claims

    def epoch(self, cell_id: str) -> int | None:
        claim = self._claims.get(cell_id)
        return claim.epoch if claim is not None else None

    def claim_of(self, cell_id: str) -> records.Claim | None:
        """What was learnt when the cell was taken (None: not owned)."""
        return self._claims.get(cell_id)

    def owned(self) -> set[str]:
        with self._lock:
            return set(self._claims)

    def claim(self, cells: Iterable[str]) -> dict[str, int | None]:
        """Own ``cells``: the epoch of each cell owned now (claimed now or before), None for
        each another engine owns. Raises ``StoreError`` when the database fails."""
        raise NotImplementedError

    def forget(self, cells: Iterable[str]) -> None:
        """Another engine took these cells (a write found a newer epoch): not ours."""
        with self._lock:
            for cell in cells:
                self._claims.pop(cell, None)

    def start_keeper(
        self,
        wanted: Callable[[], set[str]],
        on_lost: Callable[[set[str]], None],
        on_gained: Callable[[dict[str, int]], None],
    ) -> None:
        """Watch the lease in the background (only where ownership can change)."""


class FileLock:
    """An exclusive ``flock`` on the SQLite database file itself.

    The file, not a lock file named after it: every name of the database (a symlink, a hard
    link, another relative path) is the same inode and so the same lock. The file is created
    (empty: a valid, empty SQLite database) when missing. The holder is named from the
    database's ``database_owner`` row. (Closing this descriptor drops the process's POSIX
    locks on the file, SQLite's among them: release it after the database is closed.)"""

    def __init__(self, database: str) -> None:
        self.database = database
        self.path = Path(os.path.realpath(database))
        self._fd: int | None = None

    @classmethod
    def for_url(cls, url: str) -> FileLock | None:
        """The lock of a SQLite file URL; None for other databases and in-memory SQLite."""
        parsed = make_url(url)
        if parsed.get_backend_name() != "sqlite" or parsed.database in (None, "", ":memory:"):
            return None
        return cls(parsed.database)

    def acquire(self) -> FileLock:
        """Take the lock (again a no-op); ``ConfigError`` in one line when another holds it."""
        if self._fd is not None:
            return self
        self.path.parent.mkdir(parents=True, exist_ok=True)
        try:
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        except OSError as exc:
            raise ConfigError(f"database file {self.database}: {exc.strerror}") from exc
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(fd)
            name = self.database
            if str(self.path) != os.path.abspath(name):
                name = f"{name} (that is {self.path})"
            raise ConfigError(
                f"database file {name} is in use by another engine ({self.holder()}): one "
                "engine per database file; stop that one, or share a PostgreSQL database (a "
                "lease per cell) instead"
            ) from None
        self._fd = fd
        return self

    def holder(self) -> str:
        """Who owns the file, as its ``database_owner`` row says (read-only)."""
        url = f"sqlite:///file:{urllib.parse.quote(str(self.path))}?mode=ro&uri=true"
        engine = create_engine(url)
        try:
            with engine.connect() as conn:
                found = records.database_holder(conn)
        except SQLAlchemyError:
            found = None  # (no table yet: the holder is only starting)
        finally:
            engine.dispose()
        return found.describe() if found is not None else "holder not recorded yet"

    @property
    def held(self) -> bool:
        return self._fd is not None

    def release(self) -> None:
        if self._fd is not None:
            fcntl.flock(self._fd, fcntl.LOCK_UN)
            os.close(self._fd)
            self._fd = None


class FileLease(Lease):
    """SQLite: the whole database file, by ``FileLock`` (none for an in-memory database) and
    by an owner epoch (``records.take_database``) that fences every write transaction: an
    engine the file was taken from (its lock failed to exclude the other) writes nothing
    more, gives up its cells and reports the problem."""

    def __init__(
        self,
        store: Store,
        lock: FileLock | None,
        owner: str | None = None,
        *,
        check_interval: float = 0.5,
    ) -> None:
        super().__init__(store, owner)
        self.lock = lock
        self.check_interval = check_interval
        self._lock = threading.RLock()  # (the fence runs inside claim's own transaction)
        self.database_epoch: int | None = None
        self._taken = False
        self._releases = False
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def open(self) -> None:
        # A lock the caller holds already is the caller's to release (after the database is
        # closed: ``hrc cloud``); one taken here goes with the lease.
        self._releases = self.lock is not None and not self.lock.held
        if self.lock is not None:
            self.lock.acquire()
        try:
            self.database_epoch = records.take_database(self.store, self.owner)
            # Into the main file, out of the write-ahead log: a second engine reads who holds
            # the file through any name of it (a hard link has a log of its own name).
            with self.store.translate_errors("checkpoint"), self.store.engine.connect() as conn:
                conn.exec_driver_sql("PRAGMA wal_checkpoint(TRUNCATE)")
        except BaseException:
            if self.lock is not None and self._releases:
                self.lock.release()
            raise
        self.store.fence = self._fence

    def close(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(5)
        super().close()
        if self.lock is not None and self._releases:
            self.lock.release()

    def _fence(self, conn: Connection) -> None:
        """Raise ``FencedError`` (naming the cells lost now) unless the file is still ours."""
        if not self._taken and records.holds_database(
            conn,
            self.database_epoch,  # type: ignore[arg-type]  # open() set it before the fence
            self.owner,
        ):
            return
        raise FencedError(sorted(self._lose(records.database_holder(conn))))

    def _lose(self, holder: records.Holder | None) -> set[str]:
        """The file was taken: every cell is lost (returned once); nothing more is claimed."""
        with self._lock:
            if not self._taken:
                self._taken = True
                who = holder.describe() if holder is not None else "its owner row is gone"
                # (/readyz shows the problem without a token: the holder goes to the log)
                self.problem = "another engine took the database file"
                log.error("lease: %s (%s): this engine writes nothing more", self.problem, who)
            lost = set(self._claims)
            self._claims.clear()
            return lost

    def claim(self, cells: Iterable[str]) -> dict[str, int | None]:
        cells = list(cells)
        with self._lock:
            if self._taken:
                return dict.fromkeys(cells)
            new = sorted({c for c in cells if c not in self._claims})
            if new:
                try:
                    self._claims.update(records.bump_epochs(self.store, new, self.owner))
                except FencedError as exc:  # the cells it lost are not ours either
                    return dict.fromkeys([*exc.cells, *cells])
            return {c: self._claims[c].epoch for c in cells}

    def check(self) -> set[str]:
        """The cells lost when another engine has taken the file since (else none)."""
        try:
            with self.store.reading("checking the database's owner") as conn:
                holder = records.database_holder(conn)
        except StoreError:
            return set()  # unreadable: the next write finds out (and fails, fenced or not)
        ours = holder is not None and (holder.epoch, holder.owner) == (
            self.database_epoch,
            self.owner[:128],
        )
        return set() if ours and not self._taken else self._lose(holder)

    def start_keeper(self, wanted, on_lost, on_gained) -> None:
        # Writes are fenced; this notices a taken file while no write happens, too.
        interval = self.check_interval

        def keep() -> None:
            while not self._stop.wait(interval):
                lost = self.check()
                if lost:
                    on_lost(lost)

        self._thread = threading.Thread(target=keep, name="hrc-file-lease", daemon=True)
        self._thread.start()


class AdvisoryLease(Lease):
    """PostgreSQL: a session-level advisory lock per cell on one dedicated connection."""

    def __init__(
        self,
        store: Store,
        owner: str | None = None,
        *,
        check_interval: float = 0.5,
        retry_interval: float = 1.0,
    ) -> None:
        super().__init__(store, owner)
        self.fencing = True
        self.check_interval = check_interval
        self.retry_interval = retry_interval
        self._conn: Connection | None = None
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def open(self) -> None:
        with self._lock:
            self._connect()

    @property
    def keeper_alive(self) -> bool:
        thread = self._thread
        return thread is None or thread.is_alive() or self._stop.is_set()

    def _connect(self) -> None:
        try:
            conn = self.store.engine.connect().execution_options(isolation_level="AUTOCOMMIT")
            conn.execute(
                text("SELECT set_config('application_name', :n, false)"),
                {"n": f"hrc-lease {self.owner}"[:63]},
            )
            idle = self.store.session.lease_idle_timeout
            # The keeper pings this session many times within: when it stops (the process
            # hangs or is stopped, its TCP connection still up) the server ends the session
            # and its advisory locks, and another replica takes the cells.
            version = int(conn.execute(text("SHOW server_version_num")).scalar_one())
            if idle > 0 and version >= 140000:  # (older servers have no such timeout)
                conn.execute(
                    text("SELECT set_config('idle_session_timeout', :ms, false)"),
                    {"ms": str(round(idle * 1000))},
                )
        except SQLAlchemyError as exc:
            self.problem = "cannot reach the database for cell leases"
            raise StoreError(f"database: lease connection failed: {exc}") from exc
        self._conn = conn
        self.problem = None

    def close(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(5)
        with self._lock:
            self._claims.clear()
            if self._conn is not None:
                # (an error: the session is gone already, and its locks with it)
                with contextlib.suppress(SQLAlchemyError):
                    self._conn.execute(text("SELECT pg_advisory_unlock_all()"))
                self._drop_connection()
            self.problem = None

    def claim(self, cells: Iterable[str]) -> dict[str, int | None]:
        cells = list(cells)
        with self._lock:
            new = sorted({c for c in cells if c not in self._claims})
            granted = []
            try:
                if new and self._conn is None:
                    self._connect()
                if new:  # one round trip for every cell (the keeper retries them often)
                    keys = [lock_key(c) for c in new]
                    got = (
                        self._conn.execute(  # type: ignore[union-attr]  # _connect() set it
                            text(
                                "SELECT pg_try_advisory_lock(k) FROM unnest(CAST(:ks AS bigint[]))"
                                " WITH ORDINALITY AS t(k, n) ORDER BY n"
                            ),
                            {"ks": keys},
                        )
                        .scalars()
                        .all()
                    )
                    granted = [c for c, ok in zip(new, got, strict=True) if ok]
                if granted:
                    self._claims.update(records.bump_epochs(self.store, granted, self.owner))
            except (SQLAlchemyError, StoreError) as exc:
                self._drop_connection()
                raise StoreError(f"database: claiming cells failed: {exc}") from exc
            return {c: self.epoch(c) for c in cells}

    def check(self) -> set[str]:
        """Whether the lease connection is alive; the cells lost if it is not."""
        with self._lock:
            try:
                if self._conn is None:
                    self._connect()
                else:
                    self._conn.execute(text("SELECT 1"))
                return set()
            except (SQLAlchemyError, StoreError):
                lost = set(self._claims)
                self._drop_connection()
                return lost

    def _drop_connection(self) -> None:
        # Without the session its locks are gone: nothing here is owned any more.
        self._claims.clear()
        self.problem = "the cell lease connection was lost"
        if self._conn is not None:
            with contextlib.suppress(SQLAlchemyError):
                self._conn.invalidate()  # closes the session, never back into the pool
                self._conn.close()
            self._conn = None

    def start_keeper(self, wanted, on_lost, on_gained) -> None:
        def keep() -> None:
            next_retry = 0.0
            while not self._stop.is_set():
                lost = self.check()
                if lost:
                    log.error("lease: the lease connection dropped; lost %d cells", len(lost))
                    on_lost(lost)
                if self._conn is not None and time.monotonic() >= next_retry:
                    next_retry = time.monotonic() + self.retry_interval
                    missing = wanted() - self.owned()
                    if missing:
                        try:
                            got = {c: e for c, e in self.claim(missing).items() if e is not None}
                        except StoreError as exc:
                            log.error("lease: %s", exc)
                            got = {}
                        if got:
                            log.warning("lease: took over %d cells: %s", len(got), sorted(got))
                            on_gained(got)
                self._stop.wait(min(self.check_interval, self.retry_interval))

        self._thread = threading.Thread(target=keep, name="hrc-lease", daemon=True)
        self._thread.start()


def open_lease(
    store: Store, stale_after: float, lock: FileLock | None = None, owner: str | None = None
) -> Lease:
    """The lease for ``store``'s database, opened (``ConfigError`` when another engine holds
    the SQLite file; other databases than SQLite and PostgreSQL cannot keep one engine per
    cell and are refused). ``lock``: a ``FileLock`` the caller already holds."""
    if store.dialect == "sqlite":
        lock = lock or FileLock.for_url(str(store.engine.url))
        lease: Lease = FileLease(store, lock, owner, check_interval=stale_after / 4)
    elif store.dialect == "postgresql":
        lease = AdvisoryLease(
            store, owner, check_interval=stale_after / 4, retry_interval=stale_after / 8
        )
    else:
        raise ConfigError(
            f"database {store.dialect}: one engine per cell needs SQLite (a file lock) or "
            "PostgreSQL (advisory locks)"
        )
    lease.open()
    return lease
