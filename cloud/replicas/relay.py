"""Replicas on one PostgreSQL: what one replica publishes, every other one hears
(``LISTEN``/``NOTIFY`` on one channel; docs/scaling.md, "Replicas").

- **Sending**: every instruction the engine issues for a cell it owns is handed to ``send``
  (any thread, never blocks) and notified by a sender thread on its own connection, at once:
  it does not wait for the instruction to be stored, so a stale stop reaches the other
  replicas as fast as it reaches this one's robots. The queue holds one instruction per
  cell, the newest; an older one replaced before it went out is counted
  (``hrc_cloud_relay_superseded_total``), never sent. An instruction too long for a
  notification (PostgreSQL's limit is 8000 bytes) is sent as a reference (cell and seq) and
  the receivers read it from the owner's stored row. A stored rules or planner version is
  announced too, so every replica decides with the newest.
- **Receiving**: a listener thread on a third connection hands each other replica's
  instructions to ``on_instructions`` (the hub shows them to long-polls and streams here;
  the engine wants those cells, so it takes them over when their owner goes) and a version
  announcement to ``on_versions``. On (re)connecting it first reads every stored
  instruction, so nothing published while it was away stays unseen.

While either connection is down ``problem`` says so (``/readyz`` fails) and both retry with
a backoff; the instructions heard so far simply expire (a stop at their ``valid_until``).
"""

from __future__ import annotations

import contextlib
import json
import logging
import threading
import time
from collections.abc import Callable

import psycopg
from pydantic import ValidationError
from sqlalchemy import select

from cloud.errors import StoreError
from cloud.metrics import Metrics
from cloud.store import Store, cell_instructions
from shared.messages import Instruction
from shared.vocab import Reason

__all__ = ["CHANNEL", "MAX_PAYLOAD", "Relay"]

log = logging.getLogger(__name__)

#: The one channel of every replica of a database.
CHANNEL = "hrc_cloud"
#: PostgreSQL refuses a notification payload of 8000 bytes or more.
MAX_PAYLOAD = 7999
_RETRY_MIN, _RETRY_MAX = 0.2, 2.0
_LISTEN_POLL = 0.2  # seconds the listener waits for notifications before it looks around
_BURST = 1000  # notifications handled as one batch at most


def _backoff(delay: float) -> float:
    return min(_RETRY_MAX, delay * 2)


class Relay:
    """See the module docstring. ``owner`` is this replica's lease owner id (its own
    notifications are ignored); ``stale_after`` bounds how long a reference is looked for."""

    def __init__(
        self,
        store: Store,
        owner: str,
        metrics: Metrics,
        on_instructions: Callable[[list[Instruction]], None],
        on_versions: Callable[[], None],
        stale_after: float,
    ) -> None:
        self._store = store
        self._dsn = store.engine.url.set(drivername="postgresql").render_as_string(
            hide_password=False
        )
        # (the store's keepalives and timeouts: a half-open connection must not listen on)
        options = store.engine.url.query.get("options")
        self._connect_args = store.session.connect_args(
            options if isinstance(options, str) else None
        )
        self.owner = owner
        self._metrics = metrics
        self._on_instructions = on_instructions
        self._on_versions = on_versions
        self._stale_after = stale_after
        self._cond = threading.Condition()
        self._pending: dict[str, Instruction] = {}
        self._versions = False
        self._stop = threading.Event()
        self._threads: list[threading.Thread] = []
        self._send_problem: str | None = None
        self._listen_problem: str | None = "instruction relay: not listening yet"
        self._refs: dict[str, tuple[int, float]] = {}  # cell -> (seq, monotonic when heard)

    @property
    def problem(self) -> str | None:
        return self._send_problem or self._listen_problem

    def start(self) -> None:
        for target, name in (
            (self._send_loop, "hrc-relay-send"),
            (self._listen_loop, "hrc-relay-listen"),
        ):
            thread = threading.Thread(target=target, name=name, daemon=True)
            thread.start()
            self._threads.append(thread)

    def close(self) -> None:
        self._stop.set()
        with self._cond:
            self._cond.notify_all()
        for thread in self._threads:
            thread.join(5)

    # ---- sending (any thread) -------------------------------------------------------------

    def send(self, instructions: list[Instruction]) -> None:
        """Queue the newest instruction of each cell for the other replicas (never blocks;
        ``not_owner`` stops are this replica's own view and are not sent)."""
        with self._cond:
            for inst in instructions:
                if inst.basis.reason is Reason.NOT_OWNER:
                    continue
                old = self._pending.get(inst.cell_id)
                if old is not None:
                    if old.seq >= inst.seq:
                        continue
                    self._metrics.relay_superseded.inc()
                self._pending[inst.cell_id] = inst
            self._cond.notify()

    def versions_changed(self) -> None:
        """A rules or planner version was stored: the other replicas reload."""
        with self._cond:
            self._versions = True
            self._cond.notify()

    def _payload(self, inst: Instruction) -> str:
        body = inst.model_dump_json()
        payload = f'{{"o":{json.dumps(self.owner)},"i":{body}}}'
        if len(payload.encode()) <= MAX_PAYLOAD:
            return payload
        self._metrics.relay_references.inc()
        return json.dumps({"o": self.owner, "r": inst.cell_id, "s": inst.seq})

    def _send_loop(self) -> None:
        conn: psycopg.Connection | None = None
        delay = _RETRY_MIN
        while not self._stop.is_set():
            with self._cond:
                while not (self._pending or self._versions or self._stop.is_set()):
                    self._cond.wait()
                taken, self._pending = self._pending, {}
                versions, self._versions = self._versions, False
            if self._stop.is_set():
                break
            payloads = [self._payload(i) for i in taken.values()]
            if versions:
                payloads.append(json.dumps({"o": self.owner, "v": True}))
            try:
                if conn is None:
                    conn = psycopg.connect(
                        self._dsn, autocommit=True, connect_timeout=5, **self._connect_args
                    )
                conn.execute(
                    "SELECT pg_notify(%s, p) FROM unnest(%s::text[]) AS p", (CHANNEL, payloads)
                )
            except psycopg.Error as exc:
                self._metrics.relay_failures.inc()
                if self._send_problem is None:
                    log.error("relay: cannot notify the other replicas: %s", exc)
                self._send_problem = "instruction relay: cannot notify the other replicas"
                _drop(conn)
                conn = None
                self._restore(taken, versions)
                self._stop.wait(delay)
                delay = _backoff(delay)
                continue
            self._metrics.relay_messages.labels("sent").inc(len(payloads))
            self._send_problem, delay = None, _RETRY_MIN
        _drop(conn)

    def _restore(self, taken: dict[str, Instruction], versions: bool) -> None:
        with self._cond:
            for cell, inst in taken.items():
                mine = self._pending.get(cell)
                if mine is None or mine.seq < inst.seq:
                    self._pending[cell] = inst
            self._versions = self._versions or versions

    # ---- receiving (the listener thread) ---------------------------------------------------

    def _listen_loop(self) -> None:
        delay = _RETRY_MIN
        while not self._stop.is_set():
            conn = None
            try:
                conn = psycopg.connect(
                    self._dsn, autocommit=True, connect_timeout=5, **self._connect_args
                )
                conn.execute(f"LISTEN {CHANNEL}")
                self._sync()  # what was published while nobody here listened
                self._listen_problem, delay = None, _RETRY_MIN
                while not self._stop.is_set():
                    # The first one as soon as it comes, then what is there already (one
                    # batch): waiting for a full burst would delay every instruction.
                    got = [n.payload for n in conn.notifies(timeout=_LISTEN_POLL, stop_after=1)]
                    if got:
                        got += [n.payload for n in conn.notifies(timeout=0, stop_after=_BURST)]
                    self._handle(got)
                    self._resolve_refs()
            except (psycopg.Error, OSError, StoreError) as exc:
                self._metrics.relay_failures.inc()
                if self._listen_problem is None:
                    log.error("relay: lost the listening connection: %s", exc)
                self._listen_problem = "instruction relay: not listening to the other replicas"
            except Exception:  # a bug must not silence the replicas for good
                self._metrics.relay_failures.inc()
                log.exception("relay: unexpected error in the listener")
                self._listen_problem = "instruction relay: not listening to the other replicas"
            finally:
                _drop(conn)
            self._stop.wait(delay)
            delay = _backoff(delay)

    def _handle(self, payloads: list[str]) -> None:
        if not payloads:
            return
        newest: dict[str, Instruction] = {}
        versions = False
        for payload in payloads:
            try:
                msg = json.loads(payload)
                if msg.get("o") == self.owner:
                    continue
                if msg.get("v"):
                    versions = True
                elif "r" in msg:
                    self._refs[str(msg["r"])] = (int(msg["s"]), time.monotonic())
                else:
                    inst = Instruction.model_validate(msg["i"])
                    old = newest.get(inst.cell_id)
                    if old is None or old.seq < inst.seq:
                        newest[inst.cell_id] = inst
            except (ValueError, KeyError, TypeError, ValidationError, AttributeError):
                self._metrics.relay_messages.labels("invalid").inc()
                log.warning("relay: ignored an invalid notification (%d bytes)", len(payload))
                continue
            self._metrics.relay_messages.labels("received").inc()
        if newest:
            self._on_instructions(list(newest.values()))
        if versions:
            self._on_versions()

    def _sync(self) -> None:
        self._on_instructions(self._stored())

    def _stored(self, cells: list[str] | None = None) -> list[Instruction]:
        q = select(cell_instructions.c.body)
        if cells is not None:
            q = q.where(cell_instructions.c.cell_id.in_(cells))
        with self._store.reading("reading stored instructions") as conn:
            bodies = conn.scalars(q).all()
        out = []
        for body in bodies:
            with contextlib.suppress(ValidationError):
                out.append(Instruction.model_validate_json(body))
        return out

    def _resolve_refs(self) -> None:
        """Instructions heard of by reference: read once their owner has stored them."""
        if not self._refs:
            return
        stored = {i.cell_id: i for i in self._stored(sorted(self._refs))}
        now = time.monotonic()
        found = []
        for cell, (seq, heard) in list(self._refs.items()):
            inst = stored.get(cell)
            if inst is not None and inst.seq >= seq:
                found.append(inst)
                del self._refs[cell]
            elif now - heard > self._stale_after:  # it has expired by now anyway
                del self._refs[cell]
        if found:
            self._on_instructions(found)


def _drop(conn: psycopg.Connection | None) -> None:
    if conn is not None:
        with contextlib.suppress(psycopg.Error):
            conn.close()
