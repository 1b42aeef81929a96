"""What ``hrc bench e2e`` and ``hrc bench reaction`` compute from their records (pure functions,
no processes; percentiles and ``summary_ms`` are ``hrc.benchmarks.common``'s).

Times are wall-clock seconds of one machine: the sources stamp frames (``captured_at``), the
cloud stamps arrival (``received_at``), the robot client stamps each instruction it receives.
"""

from __future__ import annotations

import bisect
import itertools
import math
from collections import defaultdict
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

__all__ = [
    "Receipt",
    "Seen",
    "Stop",
    "at_robot",
    "frame_reactions",
    "reaction_times",
    "silences",
    "stop_reactions",
]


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


#: Seconds: the resolution of times on the wire (microseconds), far below a frame period.
_WIRE_RESOLUTION = 1e-6


def frame_reactions(
    frames: dict[str, Sequence[float]],
    seen: Iterable[Seen],
    robot: dict[str, float],
    start: float,
    end: float,
) -> tuple[list[float], int]:
    """(reaction of every frame a camera published with capture in ``[start, end]``, how
    many of them no instruction covered). A frame's reaction: from its capture to the robot
    holding an instruction resting on a prediction of that camera whose newest frame is
    that frame or a later one (``robot``: ``at_robot``'s answer), so the wait for the next
    tick (stride, coalesced ticks), inference, uplink, decision and long-poll are inside it;
    frames the edge dropped or never received count too (a danger they showed is seen by a
    later tick at the earliest). ``at_robot`` times rise with capture, so the first
    prediction at or after the frame is the one that reaches the robot first."""
    by_camera: dict[str, list[Seen]] = defaultdict(list)
    for p in seen:
        by_camera[p.camera].append(p)
    out: list[float] = []
    uncovered = 0
    for camera, times in frames.items():
        preds = sorted(by_camera.get(camera, []), key=lambda p: p.captured)
        captures = [p.captured for p in preds]
        for t in times:
            if not start <= t <= end:
                continue
            # captured_at travels as an RFC 3339 time in microseconds: the tick's own newest
            # frame may be stored up to half a microsecond before its float capture time
            i = bisect.bisect_left(captures, t - _WIRE_RESOLUTION)
            held = robot.get(preds[i].id) if i < len(preds) else None
            if held is None:
                uncovered += 1
            else:
                out.append(held - t)
    return out, uncovered


def silences(times: Iterable[float], gap: float) -> list[tuple[float, float]]:
    """(last capture before, first capture after) of every pause longer than ``gap`` seconds
    in a source's capture times (every camera and robot together)."""
    ordered = sorted(times)
    return [(a, b) for a, b in itertools.pairwise(ordered) if b - a > gap]


@dataclass(frozen=True)
class Stop:
    """A stop the robot client held: when, why (``stale``...), and whether the client made it
    itself (its instruction's deadline passed) or the cloud sent it."""

    t: float
    reason: str
    local: bool


def stop_reactions(
    gaps: Sequence[tuple[float, float]], stops: Sequence[Stop]
) -> list[tuple[float, Stop] | None]:
    """Per silence: (from its last capture to the first stop the robot held after it, that
    stop), or None when no stop came before captures resumed (a loss that did not stop the
    robot). A danger that begins right after the last capture is seen by nothing: this is
    the reaction to it."""
    ordered = sorted(stops, key=lambda s: s.t)
    times = [s.t for s in ordered]
    out: list[tuple[float, Stop] | None] = []
    for last, resumed in gaps:
        i = bisect.bisect_right(times, last)
        out.append((times[i] - last, ordered[i]) if i < len(times) and times[i] < resumed else None)
    return out
