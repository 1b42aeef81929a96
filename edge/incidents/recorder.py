"""The incident recorder: a ring buffer of what the edge saw, an MCAP file around every stop.

What it keeps, per cell: the predictions the edge made (handed to the uplink), the guard
messages it published (``hrc/{cell}/guard``) and the cloud's instructions (the uplink's
ingest replies carry the current instruction of every cell: each seq is kept once). Images
are never kept (docs/live.md: nothing of an operator's image goes to disk).

- The **ring buffer** holds the last ``before_s`` seconds (the seconds bound) and at most
  ``buffer_bytes`` of payload (the byte bound, over all cells); a message evicted by the byte
  bound while still inside the seconds bound is counted as dropped (``buffer``): that
  incident's "before" is shorter.
- A **trigger** is a cell entering a stop: a guard message with level danger or speed 0, or an
  instruction with command stop or level danger. It opens an incident (the ring's last
  ``before_s`` seconds of the cell); every stop message while it is open extends it to
  ``after_s`` past that message (overlapping triggers are one incident). It is written once
  ``after_s`` have passed without a stop message, or ``max_s`` after its trigger, or when it
  holds ``buffer_bytes`` since the trigger (then ``truncated``); a stop that persists opens no
  new incident until the cell has left the stop.
- **Never blocking**: the pipeline's threads only put into a bounded queue (full: the message
  is dropped and counted, ``queue``); one recorder thread decodes, buffers and writes.
"""

from __future__ import annotations

import contextlib
import json
import logging
import os
import queue
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from edge.errors import RecordingError
from edge.incidents.store import INCIDENT_METADATA, PART, enforce, incident_name
from edge.twin.recording import RecordingWriter
from shared.errors import GuardError, KeyExprError
from shared.guard import FIELDS, GuardMessage
from shared.keys import edge_prediction_key, guard_key
from shared.messages import Instruction, Prediction

__all__ = [
    "GUARD_SCHEMA",
    "Entry",
    "IncidentConfig",
    "IncidentRecorder",
    "RingBuffer",
    "instruction_topic",
]

log = logging.getLogger(__name__)

_NUMBER_OR_NULL = {"type": ["number", "null"]}
#: JSON Schema of a guard message (``shared.guard.GuardMessage.to_dict``).
GUARD_SCHEMA: dict[str, Any] = {
    "title": "hrc.Guard",
    "type": "object",
    "required": list(FIELDS),
    "properties": {
        "v": {"type": "integer"},
        "cell_id": {"type": "string"},
        "edge_id": {"type": "string"},
        "seq": {"type": "integer", "minimum": 0},
        "captured_at": {**_NUMBER_OR_NULL, "description": "newest frame, Unix seconds"},
        "sent_at": {"type": "number", "description": "Unix seconds"},
        "level": {"enum": ["safe", "caution", "danger"]},
        "speed_scale": {"type": "number", "minimum": 0, "maximum": 1},
        "separation_m": _NUMBER_OR_NULL,
        "protective_m": _NUMBER_OR_NULL,
        "closest": {
            "type": ["object", "null"],
            "properties": {"human_part": {"type": "string"}, "robot_link": {"type": "string"}},
        },
        "reason": {"type": "string"},
        "valid_for_s": {"type": "number"},
    },
}


def inline_refs(schema: dict[str, Any]) -> dict[str, Any]:
    """``schema`` with its local ``$ref``s (``#/$defs/...``, as pydantic writes them) replaced
    by the definitions: one self-contained object, which every JSON Schema reader (Foxglove's
    included) takes. The messages' models are not recursive."""
    defs = schema.get("$defs", {})

    def resolve(node: Any) -> Any:
        if isinstance(node, dict):
            ref = node.get("$ref")
            if isinstance(ref, str) and ref.startswith("#/$defs/"):
                rest = {k: resolve(v) for k, v in node.items() if k != "$ref"}
                return {**resolve(defs[ref.removeprefix("#/$defs/")]), **rest}
            return {k: resolve(v) for k, v in node.items() if k != "$defs"}
        if isinstance(node, list):
            return [resolve(v) for v in node]
        return node

    return resolve(schema)


_PREDICTION_SCHEMA = inline_refs(Prediction.model_json_schema(mode="serialization"))
_INSTRUCTION_SCHEMA = inline_refs(Instruction.model_json_schema(mode="serialization"))
_SCHEMAS = {
    "guard": ("hrc.Guard", GUARD_SCHEMA),
    "prediction": ("hrc.Prediction", _PREDICTION_SCHEMA),
    "instruction": ("hrc.Instruction", _INSTRUCTION_SCHEMA),
}


def instruction_topic(cell: str) -> str:
    """``hrc/{cell}/instruction``: an MCAP topic only (the cloud sends instructions over REST)."""
    return guard_key(cell).rsplit("/", 1)[0] + "/instruction"


@dataclass(frozen=True)
class IncidentConfig:
    directory: Path
    before_s: float = 10.0
    after_s: float = 5.0
    max_s: float = 60.0
    buffer_bytes: int = 16 * 1024 * 1024
    queue: int = 10_000
    max_bytes: int = 1024 * 1024 * 1024
    retention_s: float = 30 * 86400.0


@dataclass(frozen=True, eq=False)
class Entry:
    """One kept message: when the edge saw it (Unix s), its cell, channel kind and JSON."""

    t: float
    cell: str
    kind: str  # guard | prediction | instruction
    data: bytes


class RingBuffer:
    """The last ``max_seconds`` of entries, at most ``max_bytes`` of payload (oldest out
    first). ``dropped``: entries evicted by the byte bound while inside the seconds bound
    (or larger than it alone); ``expired``: entries that aged out."""

    def __init__(self, max_bytes: int, max_seconds: float) -> None:
        if max_bytes <= 0 or max_seconds <= 0:
            raise ValueError(f"ring buffer: expected bounds > 0, got {max_bytes} B {max_seconds} s")
        self.max_bytes = max_bytes
        self.max_seconds = max_seconds
        self._entries: deque[Entry] = deque()
        self.nbytes = 0
        self.dropped = 0
        self.expired = 0

    def __len__(self) -> int:
        return len(self._entries)

    def append(self, entry: Entry) -> int:
        """Keep ``entry``; returns how many were dropped for it (the byte bound)."""
        self.expire(entry.t)
        if len(entry.data) > self.max_bytes:
            self.dropped += 1
            return 1
        self._entries.append(entry)
        self.nbytes += len(entry.data)
        dropped = 0
        while self.nbytes > self.max_bytes:
            old = self._entries.popleft()
            self.nbytes -= len(old.data)
            dropped += 1
        self.dropped += dropped
        return dropped

    def expire(self, now: float) -> None:
        while self._entries and self._entries[0].t < now - self.max_seconds:
            old = self._entries.popleft()
            self.nbytes -= len(old.data)
            self.expired += 1

    def since(self, cell: str, t0: float) -> list[Entry]:
        return [e for e in self._entries if e.cell == cell and e.t >= t0]


@dataclass
class _Incident:
    cell: str
    trigger: str
    reason: str
    trigger_at: float
    end: float
    entries: list[Entry]
    nbytes: int = 0  # since the trigger
    truncated: bool = False


@dataclass
class _Stats:
    queue_dropped: int = 0
    bad: int = 0
    written: int = 0
    write_errors: int = 0
    removed: int = 0
    last_file: str | None = None


class IncidentRecorder:
    """See the module docstring. ``prediction``/``guard``/``instructions`` are called from the
    pipeline's threads and never block; ``start``/``stop`` own the recorder thread; ``step``
    is one round of it (tests drive it with their own ``clock``)."""

    def __init__(
        self,
        config: IncidentConfig,
        *,
        edge_id: str,
        metrics: Any = None,
        clock: Callable[[], float] = time.time,
    ) -> None:
        self.config = config
        self.edge_id = edge_id
        self.metrics = metrics
        self.clock = clock
        self.ring = RingBuffer(config.buffer_bytes, config.before_s)
        self._queue: queue.Queue[tuple[float, str, Any]] = queue.Queue(maxsize=config.queue)
        self._lock = threading.Lock()
        self.stats = _Stats()
        self._open: dict[str, _Incident] = {}
        #: (cell, kind) -> the cell is in a stop by that source (a trigger is entering one)
        self._stopped: dict[tuple[str, str], bool] = {}
        self._instruction_seq: dict[str, int] = {}
        self._stopping = threading.Event()
        self._thread: threading.Thread | None = None
        self._prepared = False
        self.heartbeat = time.monotonic()

    # --- producers (the pipeline's threads) ---------------------------------------------------
    def prediction(self, prediction: Prediction) -> None:
        self._offer("prediction", prediction)

    def guard(self, cell: str, payload: bytes) -> None:
        self._offer("guard", payload)

    def instructions(self, instructions: list[object]) -> None:
        self._offer("instructions", instructions)

    def _offer(self, kind: str, item: Any) -> None:
        try:
            self._queue.put_nowait((self.clock(), kind, item))
        except queue.Full:
            with self._lock:
                self.stats.queue_dropped += 1
            self._count_drop("queue")

    # --- the recorder thread -------------------------------------------------------------------
    def prepare(self) -> None:
        """Create the directory and apply the cap and the retention; ``OSError`` if it cannot
        be (the edge refuses to start: a recorder that cannot write is no recorder)."""
        self.config.directory.mkdir(parents=True, exist_ok=True)
        self._removed(enforce(self.config.directory, **self._caps()))
        self._prepared = True

    def start(self) -> None:
        if not self._prepared:
            self.prepare()
        self._thread = threading.Thread(target=self._run, name="incidents", daemon=True)
        self._thread.start()

    def stop(self, timeout: float = 5.0) -> None:
        """End the thread; open incidents are written with what they have (``truncated``)."""
        self._stopping.set()
        if self._thread is not None:
            self._thread.join(timeout)
            self._thread = None
        else:
            self.flush()

    def alive(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    def _run(self) -> None:
        while not self._stopping.is_set():
            self.heartbeat = time.monotonic()
            try:
                self.step(0.2)
            except Exception:  # a recorder bug must not end the recording of later incidents
                log.exception("incident recorder step failed")
        self.flush()

    def step(self, wait_s: float = 0.0) -> int:
        """Take what is queued (waiting up to ``wait_s`` for the first), then write the
        incidents that are due; returns the files written."""
        try:
            items = [self._queue.get(timeout=wait_s) if wait_s > 0 else self._queue.get_nowait()]
        except queue.Empty:
            items = []
        while True:
            try:
                items.append(self._queue.get_nowait())
            except queue.Empty:
                break
        for t, kind, item in items:
            for entry, stop, reason in self._entries(t, kind, item):
                self._keep(entry, stop, reason)
        return self._close_due(self.clock())

    def flush(self) -> int:
        """Write every open incident now (the edge stops)."""
        self.step()
        written = 0
        for cell in list(self._open):
            incident = self._open.pop(cell)
            incident.truncated = True
            written += self._write(incident)
        return written

    # --- decoding ------------------------------------------------------------------------------
    def _entries(self, t: float, kind: str, item: Any) -> list[tuple[Entry, bool, str]]:
        """(entry, is it a stop, its reason) of one queued item; bad ones are counted."""
        try:
            if kind == "prediction":
                return [(Entry(t, item.cell_id, kind, item.model_dump_json().encode()), False, "")]
            if kind == "guard":
                message = GuardMessage.decode(item)
                stop = message.level == "danger" or message.speed_scale == 0.0
                return [(Entry(t, message.cell_id, kind, bytes(item)), stop, message.reason)]
            return [e for obj in item if (e := self._instruction(t, obj)) is not None]
        except (GuardError, KeyExprError, TypeError, ValueError, AttributeError) as exc:
            self._bad(f"{kind}: {exc}")
            return []

    def _instruction(self, t: float, obj: object) -> tuple[Entry, bool, str] | None:
        """An instruction of an ingest reply: kept once per (cell, seq); only the fields the
        trigger needs are checked here (a newer cloud may say more)."""
        cell = obj.get("cell_id") if isinstance(obj, dict) else None
        seq = obj.get("seq") if isinstance(obj, dict) else None
        command = obj.get("command") if isinstance(obj, dict) else None
        if (
            not isinstance(cell, str)
            or isinstance(seq, bool)
            or not isinstance(seq, int)
            or not isinstance(command, dict)
        ):
            self._bad(f"instruction: expected cell_id, seq and command, got {obj!r:.120}")
            return None
        assert isinstance(obj, dict)
        try:
            guard_key(cell)  # the id rules of every key
        except KeyExprError as exc:
            self._bad(f"instruction: {exc}")
            return None
        if self._instruction_seq.get(cell) == seq:
            return None  # the same instruction again: each reply carries it
        self._instruction_seq[cell] = seq
        kind = command.get("kind")
        stop = kind == "stop" or obj.get("safety_level") == "danger"
        data = json.dumps(obj, separators=(",", ":"), allow_nan=False).encode()
        return Entry(t, cell, "instruction", data), stop, f"{obj.get('safety_level')} {kind}"

    def _bad(self, what: str) -> None:
        with self._lock:
            self.stats.bad += 1
        self._count_drop("bad")
        log.warning("incident recorder: dropped %s", what)

    # --- incidents -----------------------------------------------------------------------------
    def _keep(self, entry: Entry, stop: bool, reason: str) -> None:
        dropped = self.ring.append(entry)
        if dropped:
            self._count_drop("buffer", dropped)
        c = self.config
        incident = self._open.get(entry.cell)
        if incident is not None:
            incident.entries.append(entry)
            incident.nbytes += len(entry.data)
        was = self._stopped.get((entry.cell, entry.kind), False)
        if entry.kind != "prediction":
            self._stopped[(entry.cell, entry.kind)] = stop
        if not stop:
            return
        if incident is not None:
            incident.end = max(incident.end, entry.t + c.after_s)
        elif not was:  # entering a stop: a new incident with the ring's "before"
            self._open[entry.cell] = _Incident(
                cell=entry.cell,
                trigger=entry.kind,
                reason=reason,
                trigger_at=entry.t,
                end=entry.t + c.after_s,
                entries=self.ring.since(entry.cell, entry.t - c.before_s),
            )

    def _close_due(self, now: float) -> int:
        written = 0
        c = self.config
        for cell, incident in list(self._open.items()):
            over = now >= incident.trigger_at + c.max_s or incident.nbytes >= c.buffer_bytes
            if now >= incident.end or over:
                incident.truncated = over and now < incident.end
                del self._open[cell]
                written += self._write(incident)
        return written

    def _write(self, incident: _Incident) -> int:
        c = self.config
        entries = sorted(incident.entries, key=lambda e: e.t)  # stable: offers race a little
        start = entries[0].t if entries else incident.trigger_at
        end = max(incident.trigger_at, entries[-1].t if entries else incident.trigger_at)
        name = incident_name(incident.trigger_at, incident.cell, incident.trigger)
        final = c.directory / name
        part = final.with_name(name + PART)
        topics = {
            "guard": guard_key(incident.cell),
            "prediction": edge_prediction_key(incident.cell, self.edge_id),
            "instruction": instruction_topic(incident.cell),
        }
        try:
            c.directory.mkdir(parents=True, exist_ok=True)
            with RecordingWriter(
                part,
                cell=incident.cell,
                metadata={"cell": incident.cell, "source": "incident"},
                labels=False,
                library="hrc-edge-incidents",
            ) as writer:
                writer.add_metadata(
                    INCIDENT_METADATA,
                    {
                        "cell": incident.cell,
                        "edge_id": self.edge_id,
                        "trigger": incident.trigger,
                        "reason": incident.reason,
                        "trigger_at": repr(incident.trigger_at),
                        "start": repr(start),
                        "end": repr(end),
                        "before_s": repr(c.before_s),
                        "after_s": repr(c.after_s),
                        "truncated": "true" if incident.truncated else "false",
                        "images": "false",
                    },
                )
                for entry in entries:
                    schema_name, schema = _SCHEMAS[entry.kind]
                    writer.write_record(
                        topics[entry.kind],
                        entry.t,
                        entry.data,
                        schema_name=schema_name,
                        schema=schema,
                    )
            os.replace(part, final)
        except (RecordingError, OSError) as exc:
            with self._lock:
                self.stats.write_errors += 1
            self._count_drop("write")
            log.error("incident of %s not written: %s", incident.cell, exc)
            with contextlib.suppress(OSError):  # the directory itself may be what failed
                part.unlink(missing_ok=True)
            return 0
        with self._lock:
            self.stats.written += 1
            self.stats.last_file = name
        if self.metrics is not None:
            self.metrics.incidents_written.labels(incident.trigger).inc()
        log.warning(
            "incident of %s (%s: %s) written: %s, %d messages over %.1f s",
            incident.cell,
            incident.trigger,
            incident.reason,
            final,
            len(entries),
            end - start,
        )
        try:
            self._removed(enforce(c.directory, **self._caps()))
        except OSError as exc:  # the file is written; the cap is enforced on the next one
            log.error("incident directory %s: cap not enforced: %s", c.directory, exc)
        return 1

    def _caps(self) -> dict[str, Any]:
        return {"max_bytes": self.config.max_bytes, "retention_s": self.config.retention_s}

    def _removed(self, removed: list[Any]) -> None:
        for r in removed:
            log.info("incident file %s removed (%s)", r.path.name, r.why)
            if self.metrics is not None:
                self.metrics.incidents_removed.labels(r.why).inc()
        with self._lock:
            self.stats.removed += len(removed)

    def _count_drop(self, reason: str, n: int = 1) -> None:
        if self.metrics is not None:
            self.metrics.incidents_dropped.labels(reason).inc(n)

    def snapshot(self) -> dict[str, Any]:
        """For /readyz (never failing): the bounds, the buffer and the counters."""
        c, s = self.config, self.stats
        return {
            "directory": str(c.directory),
            "before_s": c.before_s,
            "after_s": c.after_s,
            "buffer": {
                "messages": len(self.ring),
                "bytes": self.ring.nbytes,
                "max_bytes": c.buffer_bytes,
                "max_seconds": c.before_s,
                "dropped": self.ring.dropped,
            },
            "queue_dropped": s.queue_dropped,
            "bad": s.bad,
            "open": sorted(self._open),
            "written": s.written,
            "write_errors": s.write_errors,
            "removed": s.removed,
            "last_file": s.last_file,
        }
