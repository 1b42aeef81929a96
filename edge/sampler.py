"""Algorithm 1 of P1, made exact (DESIGN.md section 5): which frames of a history feed a tick.

At a prediction tick the history holds ``available`` frames (index 0 the oldest). With
``n`` frames per model input and ``T = ceil(log2 n)`` memory segments:

- ``k = min(T, ceil(available / n))`` segments; the newest is the last ``min(available, n)``
  frames, each older one the ``n`` frames before it; only the oldest can be shorter.
- shares, oldest first: ``[1/2^(k-1), 1/2^(k-1), ..., 1/4, 1/2]`` (``k = 1``: ``[1]``);
- frames per segment: ``n * share`` rounded by largest remainder to sum to ``n``, ties to the
  newer segment;
- inside a segment of ``L`` frames, ``c`` frames at offsets ``floor((j + 0.5) L / c)``;
- the ``n`` indices come out in time order.

Everything is exact integer / rational arithmetic, so the result never depends on float
rounding. Frames older than ``n * T`` are never selected: ``history_needed`` is what a
history must keep. ``docs/sampler.md`` has the reading, a worked example and why.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from fractions import Fraction

from edge.errors import SamplingError

__all__ = [
    "Segment",
    "default_segments",
    "history_needed",
    "plan_segments",
    "segment_counts",
    "segment_shares",
    "select_indices",
]


@dataclass(frozen=True)
class Segment:
    """One memory segment at a tick: ``length`` frames from ``start`` (0-based), ``count`` drawn."""

    start: int
    length: int
    count: int


def _positive(name: str, value: object) -> int:
    # bool is an int subclass; True frames or True segments is a caller bug, not a count.
    if isinstance(value, bool) or not isinstance(value, int):
        raise SamplingError(f"{name} must be an integer, got {value!r}")
    if value < 1:
        raise SamplingError(f"{name} must be >= 1, got {value}")
    return value


def default_segments(n: int) -> int:
    """``T = ceil(log2 n)``, at least 1 (``n = 1`` would otherwise give no segment at all)."""
    n = _positive("n", n)
    # (n - 1).bit_length() is ceil(log2 n) for n >= 1, exactly, without floats.
    return max(1, (n - 1).bit_length())


def segment_shares(k: int) -> list[Fraction]:
    """Shares of the ``k`` segments, oldest first; they sum to exactly 1.

    The newest gets 1/2, each older one half of the next, and the oldest the same as the
    second oldest: ``k=1 [1]``, ``k=2 [1/2, 1/2]``, ``k=3 [1/4, 1/4, 1/2]``, ...
    """
    k = _positive("k", k)
    if k == 1:
        return [Fraction(1)]
    newest_first = [Fraction(1, 2**i) for i in range(1, k)]
    newest_first.append(newest_first[-1])
    return newest_first[::-1]


def segment_counts(n: int, k: int) -> list[int]:
    """Frames drawn from each of ``k`` segments, oldest first, summing to ``n``.

    ``n * share`` rounded by largest remainder; equal remainders go to the newer segment.
    """
    n = _positive("n", n)
    exact = [n * share for share in segment_shares(k)]
    counts = [math.floor(q) for q in exact]
    left = n - sum(counts)
    # Largest remainder first; among equal remainders the newer (higher index) first.
    order = sorted(range(k), key=lambda i: (exact[i] - counts[i], i), reverse=True)
    for i in order[:left]:
        counts[i] += 1
    return counts


def history_needed(n: int, segments: int | None = None) -> int:
    """How many frames a history must keep so that no tick ever wants an older one: ``n * T``."""
    n = _positive("n", n)
    t = default_segments(n) if segments is None else _positive("segments", segments)
    return n * t


def plan_segments(available: int, n: int, segments: int | None = None) -> list[Segment]:
    """The segments of one tick, oldest first, with their bounds and counts."""
    available = _positive("available", available)
    n = _positive("n", n)
    t = default_segments(n) if segments is None else _positive("segments", segments)
    k = min(t, -(-available // n))
    counts = segment_counts(n, k)
    plan: list[Segment] = []
    end = available
    for i in range(k - 1, -1, -1):  # newest first, then reversed
        length = min(n, end)
        plan.append(Segment(start=end - length, length=length, count=counts[i]))
        end -= length
    return plan[::-1]


def select_indices(available: int, n: int, segments: int | None = None) -> list[int]:
    """The ``n`` frames to feed, as 0-based indices into the last ``available`` frames.

    Index 0 is the oldest frame held, ``available - 1`` the newest. The list is in time order
    (non-decreasing); an index repeats only when a segment has fewer frames than it must
    give. ``segments`` overrides ``T = ceil(log2 n)``. Raises ``SamplingError`` (a
    ``ValueError``) for ``available < 1``, ``n < 1`` or ``segments < 1``.
    """
    out: list[int] = []
    for seg in plan_segments(available, n, segments):
        # floor((j + 1/2) L / c) == floor((2j + 1) L / 2c), in integers.
        out.extend(
            seg.start + (2 * j + 1) * seg.length // (2 * seg.count) for j in range(seg.count)
        )
    return out
