"""Whether the models keep up with the cameras, and the rule that degrades when they do not.

- **served**: videos per second the models process, model time only (fusion + safety per
  batch; ``observe_models``): an exponentially weighted average of videos over one of model
  seconds (weight ``alpha`` per batch), so batches of different sizes weigh by their work.
- **offered**: what the cameras offer at the configured stride, ``sum(fps) / stride``, each
  camera's fps measured over the last ``window_s`` from the frames the ingest accepted.
- **demand**: the same at each camera's current stride (``stride * factor``).

The rule (``update``, at most one step every ``interval_s``): while ``served < demand``, the
lowest-priority camera that may still slow down gets one more base stride (factor 1 -> 2
-> 3 ...), as long as its ticks stay at most ``max_tick_s`` apart at its measured fps (the
cloud counts a camera's prediction stale after 2 s by default). While ``served`` exceeds
``headroom`` x the demand a step back would make, the highest-priority slowed camera gets
one base stride back. Priority: the cameras ``priority`` names (``cell/camera`` or
``camera``), in that order, then the others in the order the edge first heard them; the
last is the first to slow down. When no camera may slow further, ticks coalesce in the
ingest as before (``ticks_skipped``).

``keeping_up`` is ``served >= offered`` (None until the models have run and
``window_s / 2`` of frames are counted). It changes the log once per change, never per frame.
"""

from __future__ import annotations

import collections
import logging
import math
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

__all__ = ["KeepUp", "StrideChange"]

log = logging.getLogger(__name__)

Key = tuple[str, str]  # (cell, camera)


@dataclass(frozen=True)
class StrideChange:
    cell: str
    camera: str
    stride: int  # frames between two ticks from now on


class KeepUp:
    """The keep-up state of one edge. ``observe_models`` on the inference thread, ``update``
    on one other thread, ``snapshot`` on any."""

    def __init__(
        self,
        *,
        stride: int,
        priority: Sequence[str] = (),
        degrade: bool = True,
        clock: Callable[[], float] = time.monotonic,
        alpha: float = 0.2,
        window_s: float = 5.0,
        interval_s: float = 2.0,
        max_tick_s: float = 1.0,
        headroom: float = 1.25,
    ) -> None:
        self.stride = stride
        self.priority = list(priority)
        self.degrade = degrade
        self.clock = clock
        self.alpha = alpha
        self.window_s = window_s
        self.interval_s = interval_s
        self.max_tick_s = max_tick_s
        self.headroom = headroom
        self._lock = threading.Lock()
        self._videos: float | None = None  # EWMA of videos per batch
        self._seconds: float | None = None  # EWMA of model seconds per batch
        self._samples: collections.deque[tuple[float, dict[Key, int]]] = collections.deque()
        self._fps: dict[Key, float] = {}
        self._measured = False
        self._first: dict[Key, tuple[float, int]] = {}  # when each camera was first counted
        self.factors: dict[Key, int] = {}
        self._last_step = -math.inf
        self.keeping_up: bool | None = None

    # --- inputs -------------------------------------------------------------------------------
    def observe_models(self, videos: int, seconds: float) -> None:
        """One batch the models ran: ``videos`` clips in ``seconds`` of model time."""
        if videos <= 0 or not seconds > 0:
            return
        with self._lock:
            if self._videos is None:
                self._videos, self._seconds = float(videos), seconds
            else:
                a = self.alpha
                self._videos = a * videos + (1 - a) * self._videos
                self._seconds = a * seconds + (1 - a) * self._seconds

    def update(self, frames: dict[Key, int]) -> list[StrideChange]:
        """``frames``: every camera's frames accepted so far (in the order the edge first
        heard them). Returns the strides to apply (at most one per call)."""
        now = self.clock()
        with self._lock:
            self._count(now, frames)
            served, offered, demand = self._rates()
            keeping = None if served is None or offered is None else served >= offered
            changes = self._step(now, served, demand)
        if keeping is not None and keeping != self.keeping_up:
            if keeping:
                log.info(
                    "models keep up again: %.1f videos/s served, %.1f offered", served, offered
                )
            else:
                log.warning(
                    "models cannot keep up: %.1f videos/s served (model time only), %.1f offered "
                    "by %d cameras at stride %d%s",
                    served,
                    offered,
                    len(self._fps),
                    self.stride,
                    "; slowing the lowest-priority cameras" if self.degrade else "",
                )
            self.keeping_up = keeping
        return changes

    # --- state --------------------------------------------------------------------------------
    def snapshot(self) -> dict:
        """The ``/readyz`` detail: ``keeping_up``, the rates, each camera's current stride."""
        with self._lock:
            served, offered, demand = self._rates()
            strides = {f"{c}/{k}": self.stride * self.factors.get((c, k), 1) for c, k in self._fps}
        return {
            "keeping_up": self.keeping_up,
            "served_vps": None if served is None else round(served, 2),
            "offered_vps": None if offered is None else round(offered, 2),
            "demand_vps": None if demand is None else round(demand, 2),
            "ratio": None if not (served and offered) else round(served / offered, 3),
            "strides": strides,
        }

    def ratio(self) -> float:
        """served / offered, NaN while either is unknown."""
        with self._lock:
            served, offered, _ = self._rates()
        return served / offered if served is not None and offered else math.nan

    # --- internals (lock held) ----------------------------------------------------------------
    def _count(self, now: float, frames: dict[Key, int]) -> None:
        self._samples.append((now, dict(frames)))
        while len(self._samples) > 2 and self._samples[1][0] <= now - self.window_s:
            self._samples.popleft()
        for table in (self._first, self.factors):
            for key in [k for k in table if k not in frames]:
                del table[key]  # the camera expired
        t0, old = self._samples[0]
        self._fps, self._measured = {}, False
        for key, n in frames.items():
            # from the window's start, or from when a newer camera was first counted
            t_ref, n_ref = (t0, old[key]) if key in old else self._first.setdefault(key, (now, n))
            span = now - t_ref
            # too short a span to measure a frame rate yet: 0 until it is
            self._fps[key] = (n - n_ref) / span if span >= self.window_s / 2 else 0.0
            self._measured |= span >= self.window_s / 2

    def _rates(self) -> tuple[float | None, float | None, float | None]:
        served = None if self._videos is None else self._videos / self._seconds
        if not self._fps or not self._measured:
            return served, None, None
        offered = sum(self._fps.values()) / self.stride
        demand = sum(f / (self.stride * self.factors.get(k, 1)) for k, f in self._fps.items())
        return served, offered, demand

    def _order(self) -> list[Key]:
        """Cameras, highest priority first."""

        def rank(key: Key) -> int:
            for name in (f"{key[0]}/{key[1]}", key[1]):
                if name in self.priority:
                    return self.priority.index(name)
            return len(self.priority)

        return sorted(self._fps, key=rank)  # stable: first heard first among equals

    def _step(self, now: float, served: float | None, demand: float | None) -> list[StrideChange]:
        if not self.degrade or served is None or demand is None:
            return []
        if now - self._last_step < self.interval_s:
            return []
        order = self._order()
        if served < demand:
            for key in reversed(order):
                factor = self.factors.get(key, 1) + 1
                fps = self._fps[key]
                if fps > 0 and self.stride * factor / fps <= self.max_tick_s:
                    return self._set(now, key, factor, served, demand)
            return []
        for key in order:
            factor = self.factors.get(key, 1)
            if factor > 1:
                fps = self._fps[key]
                after = demand + fps / (self.stride * (factor - 1)) - fps / (self.stride * factor)
                if served >= self.headroom * after:
                    return self._set(now, key, factor - 1, served, demand)
                return []  # the highest-priority slowed camera comes back first
        return []

    def _set(
        self, now: float, key: Key, factor: int, served: float, demand: float
    ) -> list[StrideChange]:
        slower = factor > self.factors.get(key, 1)
        if factor == 1:
            self.factors.pop(key, None)
        else:
            self.factors[key] = factor
        self._last_step = now
        stride = self.stride * factor
        (log.warning if slower else log.info)(
            "camera %s/%s: stride %d (%s; %.1f videos/s served, %.1f asked)",
            *key,
            stride,
            "slowed: the models are behind" if slower else "restored: the models have room",
            served,
            demand,
        )
        return [StrideChange(key[0], key[1], stride)]
