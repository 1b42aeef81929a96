"""The guard channel: the edge's separation verdict for a cell, and the robot's client of it.

Every edge of a cell publishes, on zenoh ``hrc/{cell}/guard`` (``shared.keys.guard_key``), one
``GuardMessage`` per camera frame it processes (and at least every 100 ms when no frame
comes), computed from skeletons and telemetry only: no cloud and no model in its path. A
robot controller reads it with ``GuardClient`` and follows the minimum of the cloud
instruction's speed scale and the guard's (``min_speed``). docs/wire.md has the message,
docs/robot-client.md the rules; in short:

- The message is one JSON object (UTF-8, at most ``MAX_GUARD_BYTES``), strictly checked:
  ``v`` (1), ``cell_id``, ``edge_id``, ``seq``, ``captured_at``, ``sent_at``, ``level``,
  ``speed_scale``, ``separation_m``, ``protective_m``, ``closest``, ``reason``,
  ``valid_for_s``. Unknown or missing fields, NaN or infinity, a ``speed_scale`` outside
  [0, 1], a ``danger`` with a speed above 0 are refused.
- ``GuardClient.current()`` is the latest accepted command of every edge heard on the cell;
  an edge whose latest command is older than its ``valid_for_s`` (capped by the client's
  ``max_valid_for_s``), counted on the robot's monotonic clock from when the message was
  received (never from the sender's timestamps), is a stop (``guard_stale``); before any
  message it is a stop (``no_guard_yet``). Several edges: the most restrictive command
  wins (the lowest speed; the level is the most severe of all), and an edge once heard
  stays required until ``forget_edge``: one that goes silent stops the robot.
- A message that is not newer than the last accepted from its edge (``seq`` lower or
  equal), of another cell, undecodable or invalid never changes ``current()``; it is
  counted in ``rejected`` by reason.

This module needs only the standard library and, for ``GuardClient``, zenoh (``eclipse-zenoh``),
imported when a client opens: a robot program needs nothing else of ours. Its syntax is kept
to Python 3.10 (robot controllers run 3.10 to 3.13).
"""

from __future__ import annotations

import contextlib
import json
import math
import re
import threading
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from typing import Any

from shared.errors import GuardError, KeyExprError

__all__ = [
    "DEFAULT_VALID_FOR_S",
    "FIELDS",
    "GUARD_VERSION",
    "LEVELS",
    "MAX_GUARD_BYTES",
    "MAX_VALID_FOR_S",
    "Closest",
    "GuardClient",
    "GuardCommand",
    "GuardMessage",
    "min_speed",
]

GUARD_VERSION = 1
#: Levels from least to most severe.
LEVELS = ("safe", "caution", "danger")
#: How long an edge's command holds by default (s): a few frames at 30 fps.
DEFAULT_VALID_FOR_S = 0.2
#: The longest a message may ask to hold (s); a longer one is refused.
MAX_VALID_FOR_S = 5.0
MAX_GUARD_BYTES = 4096
#: Every field of a guard message, in wire order (each required).
FIELDS = (
    "v",
    "cell_id",
    "edge_id",
    "seq",
    "captured_at",
    "sent_at",
    "level",
    "speed_scale",
    "separation_m",
    "protective_m",
    "closest",
    "reason",
    "valid_for_s",
)
_ID = re.compile(r"^[A-Za-z0-9_.-]{1,64}$")
_REASON = re.compile(r"^[a-z0-9_]{1,64}$")
_NAME = re.compile(r"^[A-Za-z0-9_.:-]{1,64}$")
_SEVERITY = {level: i for i, level in enumerate(LEVELS)}


def _number(name: str, value: Any, low: float, high: float, *, null: bool = False) -> Any:
    if value is None and null:
        return None
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise GuardError(f"{name}: expected a number, got {type(value).__name__}")
    if not math.isfinite(value) or not low <= value <= high:
        raise GuardError(f"{name}: expected a finite number in [{low}, {high}], got {value!r}")
    return float(value)


def _text(name: str, value: Any, pattern: re.Pattern[str]) -> str:
    if not isinstance(value, str) or not pattern.match(value):
        raise GuardError(f"{name}: expected a string matching {pattern.pattern}, got {value!r}")
    return value


@dataclass(frozen=True)
class Closest:
    """The closest pair: a human body part and a robot link (names as the edge's model has)."""

    human_part: str
    robot_link: str

    def __post_init__(self) -> None:
        _text("closest.human_part", self.human_part, _NAME)
        _text("closest.robot_link", self.robot_link, _NAME)


@dataclass(frozen=True)
class GuardMessage:
    """One guard message (the wire fields; ``v`` is implied). Times are Unix seconds (float),
    as in the frame codec; ``captured_at`` is the newest frame the verdict rests on (None:
    no frame, e.g. a stop sent because no camera delivered)."""

    cell_id: str
    edge_id: str
    seq: int
    captured_at: float | None
    sent_at: float
    level: str
    speed_scale: float
    separation_m: float | None
    protective_m: float | None
    closest: Closest | None
    reason: str
    valid_for_s: float = DEFAULT_VALID_FOR_S

    def __post_init__(self) -> None:
        _text("cell_id", self.cell_id, _ID)
        _text("edge_id", self.edge_id, _ID)
        if isinstance(self.seq, bool) or not isinstance(self.seq, int):
            raise GuardError(f"seq: expected an integer, got {type(self.seq).__name__}")
        if not 0 <= self.seq < 2**63:
            raise GuardError(f"seq: expected 0 <= seq < 2**63, got {self.seq}")
        put = object.__setattr__
        put(self, "captured_at", _number("captured_at", self.captured_at, 0, 1e11, null=True))
        put(self, "sent_at", _number("sent_at", self.sent_at, 0, 1e11))
        if self.level not in _SEVERITY:
            raise GuardError(f"level: expected one of {list(LEVELS)}, got {self.level!r}")
        put(self, "speed_scale", _number("speed_scale", self.speed_scale, 0.0, 1.0))
        if self.level == "danger" and self.speed_scale > 0:
            raise GuardError(f"level danger with speed_scale {self.speed_scale}: expected 0")
        put(self, "separation_m", _number("separation_m", self.separation_m, 0, 1e3, null=True))
        put(self, "protective_m", _number("protective_m", self.protective_m, 0, 1e3, null=True))
        if self.closest is not None and not isinstance(self.closest, Closest):
            raise GuardError(f"closest: expected a Closest or None, got {self.closest!r}")
        _text("reason", self.reason, _REASON)
        valid = _number("valid_for_s", self.valid_for_s, 0, MAX_VALID_FOR_S)
        if valid <= 0:
            raise GuardError("valid_for_s: expected > 0")
        put(self, "valid_for_s", valid)

    def to_dict(self) -> dict[str, Any]:
        closest = self.closest
        return {
            "v": GUARD_VERSION,
            "cell_id": self.cell_id,
            "edge_id": self.edge_id,
            "seq": self.seq,
            "captured_at": self.captured_at,
            "sent_at": self.sent_at,
            "level": self.level,
            "speed_scale": self.speed_scale,
            "separation_m": self.separation_m,
            "protective_m": self.protective_m,
            "closest": None
            if closest is None
            else {"human_part": closest.human_part, "robot_link": closest.robot_link},
            "reason": self.reason,
            "valid_for_s": self.valid_for_s,
        }

    def encode(self) -> bytes:
        """The message as compact UTF-8 JSON."""
        return json.dumps(self.to_dict(), separators=(",", ":"), allow_nan=False).encode()

    @classmethod
    def decode(cls, data: bytes | bytearray | memoryview) -> GuardMessage:
        """Decode and check a payload; ``GuardError`` (reason ``undecodable`` or ``invalid``)
        for anything else, whatever the bytes."""
        if not isinstance(data, (bytes, bytearray, memoryview)):
            raise GuardError(f"expected bytes, got {type(data).__name__}", "undecodable")
        if len(data) > MAX_GUARD_BYTES:
            raise GuardError(f"{len(data)} bytes exceeds {MAX_GUARD_BYTES}", "undecodable")
        try:
            obj = json.loads(bytes(data).decode("utf-8"), parse_constant=_no_constant)
        except (ValueError, RecursionError) as exc:  # JSONDecodeError, UnicodeDecodeError
            raise GuardError(f"not a JSON message: {exc}", "undecodable") from None
        if not isinstance(obj, dict):
            raise GuardError(f"expected a JSON object, got {type(obj).__name__}")
        missing = [k for k in FIELDS if k not in obj]
        unknown = sorted(k for k in obj if k not in FIELDS)
        if missing or unknown:
            raise GuardError(f"fields: missing {missing}, unknown {unknown}")
        if obj["v"] != GUARD_VERSION or isinstance(obj["v"], bool):
            raise GuardError(f"v: expected {GUARD_VERSION}, got {obj['v']!r}")
        closest = obj["closest"]
        if closest is not None:
            if not isinstance(closest, dict) or set(closest) != {"human_part", "robot_link"}:
                raise GuardError(f"closest: expected {{human_part, robot_link}}, got {closest!r}")
            closest = Closest(closest["human_part"], closest["robot_link"])
        try:
            return cls(**{k: obj[k] for k in FIELDS if k not in ("v", "closest")}, closest=closest)
        except TypeError as exc:  # defensive: a field of an unhashable/odd type
            raise GuardError(str(exc)) from None


def _no_constant(name: str) -> Any:
    raise ValueError(f"{name} is not a number this wire accepts")


@dataclass(frozen=True)
class GuardCommand:
    """What the robot should do now by the guard: ``speed_scale`` in [0, 1] (0: stop) and the
    ``level``; ``edge_id``, ``seq`` and the rest come from the deciding message (None for a
    stop the client made itself: ``no_guard_yet``, ``guard_stale``). ``age_s`` is how long ago
    the deciding message was received (robot clock)."""

    level: str
    speed_scale: float
    reason: str
    edge_id: str | None = None
    seq: int | None = None
    separation_m: float | None = None
    protective_m: float | None = None
    closest: Closest | None = None
    captured_at: float | None = None
    age_s: float | None = None

    @property
    def stopped(self) -> bool:
        return self.speed_scale <= 0.0

    @property
    def local(self) -> bool:
        """True for a stop the client made (no fresh message), not an edge's verdict."""
        return self.seq is None


def _stop(reason: str, edge_id: str | None = None, age_s: float | None = None) -> GuardCommand:
    return GuardCommand("danger", 0.0, reason, edge_id=edge_id, age_s=age_s)


def min_speed(instruction_speed: float, guard: GuardCommand) -> float:
    """The speed scale a robot follows: the cloud instruction's and the guard's minimum
    (a NaN or out-of-range instruction speed counts as 0)."""
    speed = float(instruction_speed)
    if not math.isfinite(speed):
        speed = 0.0
    return max(0.0, min(speed, guard.speed_scale, 1.0))


@dataclass
class _Latest:
    message: GuardMessage
    received_at: float


@dataclass
class _Counters:
    accepted: int = 0
    rejected: dict[str, int] = field(default_factory=dict)


class GuardClient:
    """Subscribes ``hrc/{cell}/guard``; ``current()`` says what the guard allows now.

    ``session_or_config`` is an open ``zenoh.Session`` (left open on ``close()``) or a
    ``zenoh.Config`` (a session is opened and closed with the client). ``clock`` is the
    robot's monotonic clock (injected by tests). ``edges`` lists the edge ids expected on the
    cell: each must be fresh (one never heard is ``no_guard_yet``), others are refused
    (``unknown_edge``); without it every edge heard becomes required. ``max_valid_for_s``
    caps how long any message holds on this robot.
    """

    def __init__(
        self,
        session_or_config: Any,
        cell: str,
        *,
        clock: Callable[[], float] = time.monotonic,
        edges: Iterable[str] | None = None,
        max_valid_for_s: float = 1.0,
    ) -> None:
        self.cell = _text("cell", cell, _ID)
        self.clock = clock
        self.expected = None if edges is None else tuple(_text("edge", e, _ID) for e in edges)
        if not 0 < max_valid_for_s <= MAX_VALID_FOR_S:
            raise ValueError(f"max_valid_for_s: expected 0 < s <= {MAX_VALID_FOR_S}")
        self.max_valid_for_s = float(max_valid_for_s)
        self._lock = threading.Lock()
        self._latest: dict[str, _Latest] = {}
        self._counters = _Counters()
        self._session: Any = None
        self._own_session = False
        self._subscriber: Any = None
        if session_or_config is not None:
            self._open(session_or_config)

    def _open(self, session_or_config: Any) -> None:
        import zenoh  # only here: the codec above needs nothing but the standard library

        from shared.keys import guard_key

        if isinstance(session_or_config, zenoh.Config):
            self._session, self._own_session = zenoh.open(session_or_config), True
        else:
            self._session = session_or_config
        self._subscriber = self._session.declare_subscriber(guard_key(self.cell), self._on_sample)

    # --- receiving (zenoh's thread: decode a few hundred bytes, compare, store) ------------
    def _on_sample(self, sample: Any) -> None:
        try:
            self.receive(sample.payload.to_bytes(), str(sample.key_expr))
        except Exception:  # never let a bug escape into zenoh's thread; counted
            self._reject("internal")

    def receive(self, payload: bytes, key_expr: str | None = None) -> bool:
        """Offer one payload (what the subscriber does; tests call it directly). True if it
        was accepted."""
        now = self.clock()
        if key_expr is not None:
            from shared.keys import parse_guard_key

            try:
                if parse_guard_key(key_expr) != self.cell:
                    return self._reject("other_cell")
            except KeyExprError:
                return self._reject("bad_key")
        try:
            message = GuardMessage.decode(payload)
        except GuardError as exc:
            return self._reject(exc.reason)
        if message.cell_id != self.cell:
            return self._reject("other_cell")
        if self.expected is not None and message.edge_id not in self.expected:
            return self._reject("unknown_edge")
        with self._lock:
            last = self._latest.get(message.edge_id)
            if last is not None and message.seq <= last.message.seq:
                self._counters.rejected["old_seq"] = self._counters.rejected.get("old_seq", 0) + 1
                return False
            self._latest[message.edge_id] = _Latest(message, now)
            self._counters.accepted += 1
        return True

    def _reject(self, reason: str) -> bool:
        with self._lock:
            self._counters.rejected[reason] = self._counters.rejected.get(reason, 0) + 1
        return False

    # --- reading --------------------------------------------------------------------------
    def current(self) -> GuardCommand:
        """The guard's command now (see the module doc); never raises."""
        now = self.clock()
        with self._lock:
            latest = dict(self._latest)
        edges = self.expected if self.expected is not None else tuple(latest)
        if not edges:
            return _stop("no_guard_yet")
        commands = []
        for edge in edges:
            entry = latest.get(edge)
            if entry is None:
                commands.append(_stop("no_guard_yet", edge))
                continue
            age = now - entry.received_at
            m = entry.message
            if not 0 <= age <= min(m.valid_for_s, self.max_valid_for_s):
                commands.append(_stop("guard_stale", edge, age))
                continue
            commands.append(
                GuardCommand(
                    m.level,
                    m.speed_scale,
                    m.reason,
                    m.edge_id,
                    m.seq,
                    m.separation_m,
                    m.protective_m,
                    m.closest,
                    m.captured_at,
                    age,
                )
            )
        decided = min(commands, key=lambda c: (c.speed_scale, -_SEVERITY[c.level]))
        worst = max(commands, key=lambda c: _SEVERITY[c.level]).level
        if worst != decided.level:
            decided = GuardCommand(worst, *_rest(decided))
        return decided

    def forget_edge(self, edge_id: str) -> None:
        """Stop requiring ``edge_id`` (a decommissioned edge); its next message is new again."""
        with self._lock:
            self._latest.pop(edge_id, None)

    @property
    def accepted(self) -> int:
        return self._counters.accepted

    @property
    def rejected(self) -> dict[str, int]:
        """Refused payloads by reason: ``undecodable``, ``invalid``, ``other_cell``,
        ``old_seq``, ``unknown_edge``, ``bad_key``, ``internal``."""
        with self._lock:
            return dict(self._counters.rejected)

    def edges(self) -> dict[str, int]:
        """The last accepted ``seq`` of every edge heard."""
        with self._lock:
            return {edge: entry.message.seq for edge, entry in self._latest.items()}

    # --- lifecycle ------------------------------------------------------------------------
    def close(self) -> None:
        subscriber, self._subscriber = self._subscriber, None
        if subscriber is not None:
            import zenoh  # imported already: the subscriber is zenoh's

            with contextlib.suppress(zenoh.ZError):  # the session may be closed
                subscriber.undeclare()
        if self._own_session and self._session is not None:
            self._session.close()
        self._session = None

    def __enter__(self) -> GuardClient:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _rest(c: GuardCommand) -> tuple[Any, ...]:
    return (
        c.speed_scale,
        c.reason,
        c.edge_id,
        c.seq,
        c.separation_m,
        c.protective_m,
        c.closest,
        c.captured_at,
        c.age_s,
    )
