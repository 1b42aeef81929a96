"""The one percentile definition of every report (benchmarks, evaluation): nearest rank.

Sorted ascending, the ``q`` quantile is the value of rank ``max(1, ceil(q * n))`` (1-based):
always a value that occurred, never an interpolation, so a p99 of the cloud's benchmark and
one of the edge's mean the same thing. For 1..10: q = 0.5 gives 5, 0.9 gives 9, 0.99 gives
10, 0 gives 1. Standard library only: every room (and the robot side) may import it.
"""

from __future__ import annotations

import math
from collections.abc import Iterable

__all__ = ["percentile"]


def percentile(values: Iterable[float], q: float) -> float:
    """The ``q`` quantile (``0 <= q <= 1``) of ``values`` by nearest rank; NaN for none."""
    if not 0.0 <= q <= 1.0:
        raise ValueError(f"a quantile is between 0 and 1, got {q}")
    ordered = sorted(float(v) for v in values)
    if not ordered:
        return math.nan
    # q * n in binary floating point can land just above an integer (0.7 * 10 is
    # 7.000000000000001): that is rank 7, not 8
    rank = math.ceil(q * len(ordered) - 1e-9)
    return ordered[max(1, rank) - 1]
