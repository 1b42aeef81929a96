"""Supervision of the cloud's long-lived threads (DESIGN.md section 9).

Each watched part has a name, an ``alive`` check and, when it loops, a ``heartbeat`` (the
``time.monotonic()`` of its last turn; the engine turns at least once a second). The
supervisor thread looks every ``interval`` seconds:

- a critical part that is not alive is DEAD: the supervisor records ``failure`` ("engine:
  thread ended"), logs it once at CRITICAL and calls ``on_failure`` (``hrc cloud`` then
  shuts the server down and exits non-zero, so the orchestrator starts a fresh process);
  ``/healthz`` and ``/readyz`` name it meanwhile.
- a part alive whose heartbeat is older than ``stall_after`` is STALLED (a hang, a
  deadlock): ``/healthz`` answers 503 so a liveness probe restarts the process; it is not
  ended from inside (a long turn on a loaded box recovers by itself; the probe's own
  threshold decides).

Why exit rather than restart a thread: a thread that died on an unexpected error left the
cells' state unknown; a fresh process (state reloaded, cells claimed with a new epoch) is
the state we have tested.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

__all__ = ["Supervisor", "Watched"]

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Watched:
    name: str
    alive: Callable[[], bool]
    heartbeat: Callable[[], float] | None = None  # None: nothing that loops on a tick
    critical: bool = True


class Supervisor:
    """Watches ``Watched`` parts; see the module doc."""

    def __init__(
        self,
        *,
        stall_after: float = 10.0,
        interval: float = 0.5,
        on_failure: Callable[[str], None] | None = None,
    ) -> None:
        self.stall_after = stall_after
        self.interval = interval
        self.on_failure = on_failure
        self.parts: list[Watched] = []
        self.failure: str | None = None
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def watch(self, part: Watched) -> None:
        self.parts.append(part)

    def state(self, part: Watched, now: float) -> str | None:
        """None when the part is fine, else "thread ended" or "stalled N s"."""
        if not part.alive():
            return "thread ended"
        if part.heartbeat is not None:
            age = now - part.heartbeat()
            if age > self.stall_after:
                return f"stalled {age:.0f} s"
        return None

    def liveness(self) -> str | None:
        """For ``/healthz``: None when alive and working, else what is wrong (the recorded
        failure, or every critical part dead or stalled)."""
        now = time.monotonic()
        bad = [
            f"{part.name}: {why}"
            for part in self.parts
            if part.critical and (why := self.state(part, now)) is not None
        ]
        if self.failure is not None and self.failure not in bad:
            bad.insert(0, self.failure)
        return "; ".join(bad) or None

    def check(self) -> str | None:
        """One look: records (once) and returns the first dead critical part's failure."""
        if self.failure is not None:
            return self.failure
        for part in self.parts:
            if part.critical and not part.alive():
                self.failure = f"{part.name}: thread ended"
                log.critical("cloud: %s; exiting so that a fresh process takes over", self.failure)
                if self.on_failure is not None:
                    self.on_failure(self.failure)
                break
        return self.failure

    def start(self) -> None:
        self._thread = threading.Thread(target=self._run, name="hrc-supervisor", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(2.0)
            self._thread = None

    def _run(self) -> None:
        while not self._stop.wait(self.interval):
            try:
                self.check()
            except Exception:  # a check that raises must not end supervision
                log.exception("supervisor: a check failed")
