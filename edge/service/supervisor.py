"""Supervision of the edge's long-lived threads (DESIGN.md section 9).

Every watched part has a name, an ``alive`` check and a ``heartbeat`` (the ``time.monotonic()``
of its last loop; each loop wakes at least once a second). The supervisor thread looks every
``interval`` seconds:

- a part that is not alive (its thread ended, the zenoh session closed) is DEAD: if it is
  critical the supervisor records ``failure`` ("worker: thread ended"), logs it once at
  CRITICAL and sets ``failed``; ``hrc edge`` then stops and exits non-zero so the container
  restarts it. ``/readyz`` names it meanwhile.
- a part alive whose heartbeat is older than ``stall_after_s`` is STALLED (a hung model
  call, a deadlock): ``/healthz`` answers 503 so a liveness probe restarts the process, and
  ``/readyz`` names it; the process is not ended from inside (a long tick on a loaded box
  recovers by itself; the probe's own threshold decides).

Why exit rather than restart a thread: a thread that died on an unexpected error left its
state unknown; a fresh process (spool replay, resubscribe) is the state we have tested.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

__all__ = ["Supervisor", "Watched"]

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Watched:
    name: str
    alive: Callable[[], bool]
    heartbeat: Callable[[], float] | None = None  # None: nothing that loops (a session)
    critical: bool = True


class Supervisor:
    """Watches ``Watched`` parts; see the module doc."""

    def __init__(self, *, stall_after_s: float = 30.0, interval: float = 0.5) -> None:
        self.stall_after_s = stall_after_s
        self.interval = interval
        self.parts: list[Watched] = []
        self.failed = threading.Event()
        self.failure: str | None = None
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def watch(self, part: Watched) -> None:
        self.parts.append(part)

    def state(self, part: Watched, now: float | None = None) -> tuple[bool, str]:
        """(ok, "running" | "dead" | "stalled N s") of one part."""
        if not part.alive():
            return False, "dead"
        if part.heartbeat is not None:
            age = (now or time.monotonic()) - part.heartbeat()
            if age > self.stall_after_s:
                return False, f"stalled {age:.0f} s"
        return True, "running"

    def states(self) -> dict[str, tuple[bool, str]]:
        now = time.monotonic()
        return {part.name: self.state(part, now) for part in self.parts}

    def liveness(self) -> tuple[bool, dict[str, Any]]:
        """For ``/healthz``: alive and working (no critical part dead or stalled)."""
        now = time.monotonic()
        bad = {}
        for part in self.parts:
            ok, detail = self.state(part, now)
            if part.critical and not ok:
                bad[part.name] = detail
        return not bad and self.failure is None, {"failure": self.failure, "parts": bad}

    def check(self) -> str | None:
        """One look: records and returns the first dead critical part's failure."""
        if self.failure is not None:
            return self.failure
        for part in self.parts:
            if part.critical and not part.alive():
                self.failure = f"{part.name}: dead"
                log.critical("edge: %s; exiting so the container restarts it", self.failure)
                self.failed.set()
                break
        return self.failure

    def start(self) -> None:
        self._thread = threading.Thread(target=self._run, name="supervisor", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(2.0)

    def _run(self) -> None:
        while not self._stop.wait(self.interval):
            try:
                self.check()
            except Exception:  # a check that raises must not end supervision
                log.exception("supervisor: a check failed")
