"""What the live view shows, captured from the pipeline as references (``docs/live.md``).

The edge's live view (``/live``, ``edge.service.live``) shows per camera the frames
Algorithm 1 picked at the last tick, the person crops and the safety clip the models saw and
the labels with every class's confidence; per robot the recent contact decisions. The
pipeline hands those over here as they are: the worker stores references to arrays it made
anyway (no copy, no encoding, a dict assignment under a short lock per camera and tick), the
contact thread appends one small record per run. Everything is copied or encoded only when a
viewer reads it, on the viewer's thread.

Off (``LiveCapture`` not given to the pipeline, the default) nothing is recorded at all: the
pipeline tests one ``is None``. The newest frame and the telemetry are not captured here:
the view reads them from the ingest histories and the contact ring buffers, which hold them
anyway.

Bounds: one ``TickView`` per camera (the ingest's ``max_cameras`` bounds the cameras), at
most ``decisions`` contact decisions per robot (drop-oldest: the view shows the last few
seconds, older ones are of no use to it), at most ``max_robots`` robots. Nothing is written
to disk; operators' images stay in this process's memory.
"""

from __future__ import annotations

import collections
import threading
import time
from dataclasses import dataclass

import numpy as np

from shared.messages import Prediction

__all__ = ["ContactDecision", "LiveCapture", "TickView"]


@dataclass(frozen=True, eq=False)
class TickView:
    """One camera's last tick as the models saw it. Arrays are the pipeline's own (read-only
    by contract: nobody writes into them after the tick)."""

    cell: str
    camera: str
    tick: int
    at: float  # time.monotonic() when the prediction was made
    history: int  # RGB frames in the history at the tick
    picked_seqs: tuple[int, ...]  # Algorithm 1's RGB picks: frame seq numbers, time order
    picked_indices: tuple[int, ...]  # the same picks as indices into the history
    skeleton_history: int
    skeleton_indices: tuple[int, ...]  # Algorithm 1's skeleton picks (indices)
    crops: np.ndarray | None  # uint8 [3, N, H, W]: the fusion model's person crops
    safety: np.ndarray | None  # uint8 [3, 3, 180, 320]: the safety model's clip
    body_ids: tuple[str, ...]  # skeleton slots; slot 0 is the person the crop follows
    action_probs: np.ndarray | None  # [5] fusion output (None: models not run)
    safety_probs: np.ndarray | None  # [5] safety output
    prediction: Prediction


@dataclass(frozen=True)
class ContactDecision:
    """One contact run of one robot."""

    sample_time: float  # robot time of the newest sample in the window (Unix seconds)
    received: float  # time.monotonic() when computed
    label: str | None  # None until W samples exist or when the model failed
    confidence: float | None
    probs: tuple[float, ...] | None  # every contact type's probability
    threshold: bool  # P2 eq. (1) fired on a sample of the window


class LiveCapture:
    """The latest references for the live view; thread-safe, bounded."""

    def __init__(self, *, decisions: int = 200, max_robots: int = 16) -> None:
        self.decisions = decisions
        self.max_robots = max_robots
        self._ticks: dict[tuple[str, str], TickView] = {}
        self._contact: dict[tuple[str, str], collections.deque[ContactDecision]] = {}
        self._lock = threading.Lock()
        #: Contact decisions not kept because ``max_robots`` robots are recorded already.
        self.robots_refused = 0

    # --- writers: the worker and the contact thread --------------------------------------
    def record_tick(self, view: TickView) -> None:
        with self._lock:
            self._ticks[(view.cell, view.camera)] = view

    def record_contact(self, cell: str, robot: str, decision: ContactDecision) -> None:
        key = (cell, robot)
        with self._lock:
            ring = self._contact.get(key)
            if ring is None:
                if len(self._contact) >= self.max_robots:
                    self.robots_refused += 1
                    return
                ring = self._contact[key] = collections.deque(maxlen=self.decisions)
            ring.append(decision)

    # --- readers: the view ---------------------------------------------------------------
    def ticks(self) -> dict[tuple[str, str], TickView]:
        """The last tick of every camera (a new dict; the views themselves are shared)."""
        with self._lock:
            return dict(self._ticks)

    def tick(self, cell: str, camera: str) -> TickView | None:
        with self._lock:
            return self._ticks.get((cell, camera))

    def contact(self, cell: str, robot: str, seconds: float | None = None) -> list[ContactDecision]:
        """The robot's decisions, oldest first; only those of the last ``seconds`` if given."""
        with self._lock:
            ring = list(self._contact.get((cell, robot), ()))
        if seconds is not None:
            since = time.monotonic() - seconds
            ring = [d for d in ring if d.received >= since]
        return ring
