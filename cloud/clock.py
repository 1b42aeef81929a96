"""Per-edge clock offsets: the edge's times mapped onto the server's clock (DESIGN.md
section 8, "Time and freshness").

Each batch carries the edge's ``sent_at``. ``received - sent_at`` is the edge's clock offset
plus the network and queueing delay of that batch, and the delay is never negative, so the
*minimum* over a window of batches is the best estimate of the offset (NTP's minimum-delay
filter): a slow batch cannot make old perception look fresher than its fastest neighbour
says. ``captured_at + offset`` is then the capture time on the server's clock.

The window holds the last ``window_samples`` samples younger than ``window_seconds``. A clock
that steps *forward* lowers the minimum at once. One that steps *back* raises every new
sample above the minimum; after ``step_samples`` consecutive samples more than ``step``
above it, the window restarts from them (counted in ``steps``), so a stepped clock is
adopted within a few batches instead of a whole window (until then its predictions look
old: a stop, the safe side). Batches without ``sent_at`` are taken at offset 0 and leave the
estimate alone. At most ``max_edges`` edges are tracked (the least recently seen go).

The server's own clock (``ServerClock``, ``server_now``) is monotonic: the wall clock read
once, at start, then advanced by ``time.monotonic``. Every age and deadline in the cloud
(receipt times, mapped capture times, stale timers, ``valid_until``, ``Hrc-Valid-For``) is on
it, so a step of the server's wall clock (NTP, an operator) moves none of them: a step back
cannot keep stale perception fresh or stretch an instruction. It reads as epoch seconds and
agrees with the wall clock until the wall clock is stepped (then the wire's timestamps are
off by the step; no deadline depends on them being right, and a restart re-reads the wall).
"""

from __future__ import annotations

import threading
import time
from collections import OrderedDict, deque
from collections.abc import Callable
from dataclasses import dataclass, field

__all__ = ["SERVER_CLOCK", "EdgeClocks", "ServerClock", "server_now"]


class ServerClock:
    """Monotonic seconds on the epoch scale: ``wall()`` at construction, then ``mono()``'s
    advance. Call it for the time."""

    def __init__(
        self,
        wall: Callable[[], float] = time.time,
        mono: Callable[[], float] = time.monotonic,
    ) -> None:
        self._mono = mono
        self._anchor = wall() - mono()

    def __call__(self) -> float:
        return self._mono() + self._anchor


#: The process's clock (anchored when the cloud is imported, i.e. at start).
SERVER_CLOCK = ServerClock()


def server_now() -> float:
    """``SERVER_CLOCK()``: now on the server's clock."""
    return SERVER_CLOCK()


@dataclass
class _Edge:
    samples: deque[tuple[float, float]] = field(default_factory=deque)  # (received, offset)
    above: int = 0  # consecutive samples more than ``step`` above the minimum


class EdgeClocks:
    """Thread-safe; ``offset`` is called once per batch and edge."""

    def __init__(
        self,
        *,
        window_samples: int = 64,
        window_seconds: float = 120.0,
        step: float = 1.0,
        step_samples: int = 8,
        max_edges: int = 1024,
    ) -> None:
        self.window_samples = window_samples
        self.window_seconds = window_seconds
        self.step = step
        self.step_samples = step_samples
        self.max_edges = max_edges
        self.steps = 0  # clock steps adopted
        self._edges: OrderedDict[str, _Edge] = OrderedDict()
        self._lock = threading.Lock()

    def __len__(self) -> int:
        return len(self._edges)

    def offset(
        self, edge_id: str, sent_at: float | None, received: float, *, record: bool = True
    ) -> float:
        """Record this batch's sample (when ``sent_at`` is given) and return the seconds to
        add to the edge's times to put them on the server's clock (0 without ``sent_at``).
        ``record=False``: the offset this sample would give, the estimate left as it is (a
        batch not admitted yet must not move the clock of the edge it names)."""
        if sent_at is None:
            return 0.0
        sample = received - sent_at
        with self._lock:
            edge = self._edges.get(edge_id)
            if not record:
                copy = _Edge(deque(edge.samples), edge.above) if edge is not None else _Edge()
                return self._add(copy, received, sample)[0]
            if edge is None:
                edge = self._edges[edge_id] = _Edge()
                while len(self._edges) > self.max_edges:
                    self._edges.popitem(last=False)
            else:
                self._edges.move_to_end(edge_id)
            offset, stepped = self._add(edge, received, sample)
            self.steps += stepped
            return offset

    def _add(self, edge: _Edge, received: float, sample: float) -> tuple[float, bool]:
        """Add a sample to ``edge``'s window: (the new offset, whether a step was adopted)."""
        samples = edge.samples
        while samples and (
            len(samples) >= self.window_samples or samples[0][0] < received - self.window_seconds
        ):
            samples.popleft()
        low = min((o for _, o in samples), default=sample)
        edge.above = edge.above + 1 if sample > low + self.step else 0
        samples.append((received, sample))
        stepped = edge.above >= self.step_samples
        if stepped:
            # The edge's clock stepped back: keep only the samples since the step.
            for _ in range(len(samples) - edge.above):
                samples.popleft()
            edge.above = 0
        return min(o for _, o in samples), stepped

    def snapshot(self) -> dict[str, float]:
        """The current offset of every tracked edge (for metrics)."""
        with self._lock:
            return {e: min(o for _, o in v.samples) for e, v in self._edges.items() if v.samples}
