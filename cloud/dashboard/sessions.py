"""Dashboard sessions: what a signed-in browser's cookie stands for, kept in memory.

A session is created by signing in with a token (``cloud.auth.TokenTable``) and holds the
token's principal, a CSRF token and its times; the cookie carries only a random session id
(32 bytes), and the store keys sessions by the id's SHA-256 so that a lookup's timing says
nothing about other ids. Sessions end after ``idle`` seconds unused, ``max_age`` after
sign-in, on sign-out, or when more than ``max_sessions`` exist (the least recently used one
goes, counted). They are not persisted: a restart of the cloud signs everybody out, which
is the safe default for a process that also forgets perception on restart.
"""

from __future__ import annotations

import hashlib
import hmac
import secrets
import time
from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass

from cloud.auth import Principal

__all__ = ["Session", "SessionStore", "SignInLimiter"]


@dataclass
class Session:
    principal: Principal
    csrf: str
    created: float
    last_seen: float

    def csrf_matches(self, presented: str | None) -> bool:
        return presented is not None and hmac.compare_digest(presented, self.csrf)


def _key(session_id: str) -> bytes:
    return hashlib.sha256(session_id.encode("utf-8", "surrogatepass")).digest()


class SessionStore:
    """Bounded, expiring sessions; see the module docstring. Event-loop use only."""

    def __init__(
        self,
        idle: float,
        max_age: float,
        max_sessions: int,
        clock: Callable[[], float] = time.monotonic,
        on_evict: Callable[[], None] = lambda: None,
    ) -> None:
        self.idle = idle
        self.max_age = max_age
        self._max = max_sessions
        self._clock = clock
        self._sessions: OrderedDict[bytes, Session] = OrderedDict()  # least recent first
        self._on_evict = on_evict  # a session ended because the store was full

    def __len__(self) -> int:
        return len(self._sessions)

    def create(self, principal: Principal) -> tuple[str, Session]:
        """A new session for ``principal``: (the cookie's session id, the session)."""
        now = self._clock()
        session_id = secrets.token_urlsafe(32)
        session = Session(principal, secrets.token_urlsafe(32), now, now)
        self._sessions[_key(session_id)] = session
        while len(self._sessions) > self._max:
            self._sessions.popitem(last=False)
            self._on_evict()
        return session_id, session

    def get(self, session_id: str | None) -> Session | None:
        """The live session of ``session_id`` (its use renews the idle timeout), or None."""
        if not session_id:
            return None
        key = _key(session_id)
        session = self._sessions.get(key)
        if session is None:
            return None
        now = self._clock()
        if now - session.last_seen > self.idle or now - session.created > self.max_age:
            del self._sessions[key]
            return None
        session.last_seen = now
        self._sessions.move_to_end(key)
        return session

    def end(self, session_id: str | None) -> bool:
        """Sign out: forget the session. True when there was one."""
        return bool(session_id and self._sessions.pop(_key(session_id), None) is not None)


class SignInLimiter:
    """At most ``failures`` failed sign-ins per client address within ``window`` seconds;
    beyond that the address is refused (HTTP 429) until the window passes. Tokens are long
    random strings, so this only stops a guessing loop from costing the service. At most
    ``max_clients`` addresses are tracked (the oldest is forgotten first)."""

    def __init__(
        self,
        failures: int = 10,
        window: float = 60.0,
        max_clients: int = 10_000,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self._failures = failures
        self._window = window
        self._max = max_clients
        self._clock = clock
        self._seen: OrderedDict[str, list[float]] = OrderedDict()

    def _recent(self, client: str) -> list[float]:
        cutoff = self._clock() - self._window
        times = [t for t in self._seen.get(client, ()) if t > cutoff]
        if times:
            self._seen[client] = times
        else:
            self._seen.pop(client, None)
        return times

    def allowed(self, client: str) -> bool:
        return len(self._recent(client)) < self._failures

    def failed(self, client: str) -> None:
        times = self._recent(client)
        times.append(self._clock())
        self._seen[client] = times
        self._seen.move_to_end(client)
        while len(self._seen) > self._max:
            self._seen.popitem(last=False)
