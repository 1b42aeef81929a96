"""What the end-to-end benchmark computes from its records (pure functions, no processes).

Times are wall-clock seconds of one machine: the sources stamp frames (``captured_at``), the
cloud stamps arrival (``received_at``), the robot client stamps each instruction it receives.
"""

from __future__ import annotations

import itertools
import math
from collections import defaultdict
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

__all__ = ["Receipt", "Seen", "at_robot", "percentile", "reaction_times", "summary_ms"]


@dataclass(frozen=True)
class Seen:
    """One prediction as the cloud stored it."""

    id: str
    camera: str
    captured: float
    received: float


@dataclass(frozen=True)
class Receipt:
    """One instruction as the robot client received it: when, and which prediction of each
    camera it rests on."""

    t: float
    cameras: dict[str, str]


def percentile(values: Sequence[float], q: float) -> float:
    """The ``q`` quantile (0..1) by nearest rank; NaN for no values."""
    if not values:
        return math.nan
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, max(0, math.ceil(q * len(ordered)) - 1))]


def summary_ms(seconds: Sequence[float]) -> dict[str, float]:
    """``{"p50", "p99", "max", "n"}`` in milliseconds of a list of seconds."""
    return {
        "p50": round(1000 * percentile(seconds, 0.50), 1),
        "p99": round(1000 * percentile(seconds, 0.99), 1),
        "max": round(1000 * max(seconds), 1) if seconds else math.nan,
        "n": len(seconds),
    }


def at_robot(seen: Iterable[Seen], receipts: Iterable[Receipt]) -> dict[str, float]:
    """Prediction id -> when the robot client first held an instruction resting on that
    prediction or a newer one of the same camera (a prediction the cloud superseded before
    the robot read it still counts, by the newer one: the robot acts on fresher data).
    Predictions no instruction covered are absent."""
    captured = {p.id: p.captured for p in seen}
    by_camera: dict[str, list[Seen]] = defaultdict(list)
    for p in seen:
        by_camera[p.camera].append(p)
    ordered = sorted(receipts, key=lambda r: r.t)
    out: dict[str, float] = {}
    for camera, preds in by_camera.items():
        preds.sort(key=lambda p: p.captured)
        # the newest capture of this camera the robot knew, receipt by receipt
        newest = -math.inf
        known: list[tuple[float, float]] = []  # (receipt time, newest capture known then)
        for r in ordered:
            pid = r.cameras.get(camera)
            if pid is not None and pid in captured:
                newest = max(newest, captured[pid])
            known.append((r.t, newest))
        k = 0
        for p in preds:
            while k < len(known) and known[k][1] < p.captured:
                k += 1
            if k == len(known):
                break
            out[p.id] = known[k][0]
    return out


def reaction_times(
    seen: Iterable[Seen], robot: dict[str, float], frame_period: float
) -> list[float]:
    """Worst-case reaction per tick: a danger that first shows in the frame right after the
    newest frame of a camera's previous prediction is seen by its next prediction at the
    earliest; the reaction is from that frame's capture to the robot holding the
    instruction that rests on the next prediction (sampling stride, coalesced ticks,
    inference, uplink, decision and long-poll all inside it)."""
    by_camera: dict[str, list[Seen]] = defaultdict(list)
    for p in seen:
        by_camera[p.camera].append(p)
    out = []
    for preds in by_camera.values():
        preds.sort(key=lambda p: p.captured)
        for before, after in itertools.pairwise(preds):
            if after.id in robot:
                out.append(robot[after.id] - (before.captured + frame_period))
    return out
