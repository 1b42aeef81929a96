"""The publishing loop every source shares: clock, pacing, sequence numbers, zenoh puts.

A source is anything with ``keys()`` and ``schedule()`` (see ``Source``): one pass of
``Scheduled`` messages in stream-time order, each with its offset ``at`` (seconds) from the
pass start and message times (``Frame.t``, ``JointSamples.t``) on the same relative clock.
``publish`` turns the relative clock into Unix seconds (``t0`` = the wall clock when it starts,
plus ``period`` per completed pass when looping), numbers every key's messages from 0, encodes
them with ``shared.wire`` and puts them on zenoh.

Pacing: ``realtime`` sleeps until each message is due (stream time == wall time since
start); otherwise messages go out as fast as zenoh takes them and their timestamps keep the
recording's spacing, so they run ahead of the wall clock. A live realtime source stamps the
time a message goes out; each key's times still only go forward: after a stall the source
catches up and its lateness shrinks, and the first message on time is stamped at least one
sample period after its key's previous one (else the edge drops telemetry as out_of_order).

Calibrations (cameras' and robots') are latched: each is put again every
``calibration_every_s`` of stream time, so an edge that subscribes late still gets one.

Congestion: frames use zenoh's ``DROP`` by default (a stale frame is worthless; the subscriber
sees gaps in ``seq``); telemetry and calibration use ``BLOCK``, telemetry at a higher priority
(contact detection needs every sample).
"""

from __future__ import annotations

import dataclasses
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import Protocol

import numpy as np
import zenoh

from edge.errors import SourceError
from edge.zenoh_config import declare_publisher
from edge.zenoh_config import put as zenoh_put
from shared.calibration import Calibration, RobotCalibration
from shared.wire import (
    Frame,
    JointSamples,
    encode_calibration,
    encode_frame,
    encode_joints,
    encode_robot_calibration,
)

__all__ = ["PublishStats", "Scheduled", "Source", "publish", "wait_for_subscribers"]

_MSGPACK = zenoh.Encoding("application/msgpack")


@dataclass(frozen=True, eq=False)
class Scheduled:
    """One message of a pass, due ``at`` seconds after the pass starts (times relative too)."""

    at: float
    key: str
    message: Frame | JointSamples | Calibration | RobotCalibration


class Source(Protocol):
    """What ``publish`` needs from a source."""

    #: Stream seconds one pass lasts; the next pass starts this much later when looping.
    period: float

    def keys(self) -> list[str]:
        """Every key the source puts on (declared up front, so matching can be awaited)."""
        ...

    def schedule(self) -> Iterator[Scheduled]:
        """One pass of messages, sorted by ``at``, seqs left at 0 (``publish`` numbers them)."""
        ...


@dataclass
class PublishStats:
    """What a ``publish`` call put on zenoh."""

    frames: int = 0
    joint_batches: int = 0
    joint_samples: int = 0
    calibrations: int = 0
    bytes: int = 0
    passes: int = 0
    last_t: float = 0.0
    #: Whether every key had a subscriber before the first put (None: not waited for).
    subscribers_matched: bool | None = None
    per_key: dict[str, int] = dataclasses.field(default_factory=dict)


def _declare(session: zenoh.Session, key: str, block_frames: bool) -> zenoh.Publisher:
    last = key.rsplit("/", 1)[-1]
    if last == "frame":
        drop = zenoh.CongestionControl.BLOCK if block_frames else zenoh.CongestionControl.DROP
        options = {"congestion_control": drop}
    elif last == "joints":
        options = {
            "congestion_control": zenoh.CongestionControl.BLOCK,
            "priority": zenoh.Priority.DATA_HIGH,
        }
    else:
        options = {"congestion_control": zenoh.CongestionControl.BLOCK}
    return declare_publisher(session, key, encoding=_MSGPACK, **options)


def wait_for_subscribers(
    publishers: dict[str, zenoh.Publisher], timeout_s: float, stop: threading.Event
) -> bool:
    """Poll until every publisher has a matching subscriber; False when ``timeout_s`` passes."""
    deadline = time.monotonic() + timeout_s
    while not all(p.matching_status for p in publishers.values()):
        if time.monotonic() >= deadline or stop.wait(0.02):
            return False
    return True


def _stamped(message: Frame | JointSamples | Calibration, seq: int, offset: float):
    if isinstance(message, Frame):
        return dataclasses.replace(message, seq=seq, t=message.t + offset)
    if isinstance(message, JointSamples):
        return dataclasses.replace(message, seq=seq, t=np.asarray(message.t) + offset)
    return message


def _last_time(message: Frame | JointSamples) -> float:
    return float(message.t) if isinstance(message, Frame) else float(np.asarray(message.t)[-1])


def _behind(message, offset: float, last: float | None) -> float:
    """How much later than ``offset`` ``message`` must be stamped so that its first time is
    after ``last`` (its key's newest stamped time) by one sample period (1 ms for a frame);
    0 when it already is. Calibrations carry no time."""
    if last is None or not isinstance(message, (Frame, JointSamples)):
        return 0.0
    if isinstance(message, Frame):
        first, step = float(message.t), 1e-3
    else:
        t = np.asarray(message.t)
        first, step = float(t[0]), (float(t[1] - t[0]) if len(t) > 1 else 1e-3)
    return max(0.0, last + step - (first + offset))


def _encode(message: Frame | JointSamples | Calibration | RobotCalibration) -> bytes:
    if isinstance(message, Frame):
        return encode_frame(message)
    if isinstance(message, JointSamples):
        return encode_joints(message)
    if isinstance(message, RobotCalibration):
        return encode_robot_calibration(message)
    return encode_calibration(message)


def publish(
    session: zenoh.Session,
    source: Source,
    *,
    realtime: bool = True,
    loop: bool = False,
    count: int | None = None,
    stop: threading.Event | None = None,
    wait_subscribers_s: float = 0.0,
    calibration_every_s: float = 1.0,
    t0: float | None = None,
    block_frames: bool = False,
    on_start: Callable[[float], None] | None = None,
    on_put: Callable[[str, Frame | JointSamples | Calibration], None] | None = None,
) -> PublishStats:
    """Put ``source`` on ``session`` until it ends, ``count`` frames went out, or ``stop`` is set.

    ``count`` counts frames, or telemetry batches for a source without camera keys.
    ``wait_subscribers_s`` > 0 first waits (at most that long) for a subscriber on every key.
    ``block_frames`` makes frames wait for a congested link instead of being dropped (for
    replays that must deliver every frame, and tests). ``t0`` fixes the clock's start;
    without it a ``realtime`` source stamps each message with the time it goes out (the
    schedule's time plus how far publishing is behind), so a slow source never dates frames
    in the past (the edge drops frames far from its clock). ``on_start`` is called with the
    clock's start (Unix seconds) before the first message: a pass of a looping source runs
    from ``t0 + k * period``, so a watcher can tell where in the source the clock is.
    ``on_put(key, message)`` is called after each put with the message as stamped (a
    benchmark records capture times).
    Returns what was published. Raises ``SourceError`` if the source fails, ``ZenohError`` if
    zenoh does.
    """
    stop = stop or threading.Event()
    keys = source.keys()
    publishers = {key: _declare(session, key, block_frames) for key in keys}
    counts_frames = any(k.endswith("/frame") for k in keys)
    stats = PublishStats(per_key=dict.fromkeys(keys, 0))
    if wait_subscribers_s > 0:
        stats.subscribers_matched = wait_for_subscribers(publishers, wait_subscribers_s, stop)
    base = time.time() if t0 is None else t0
    wall_start = time.monotonic()
    if on_start is not None:
        on_start(base)
    latched: dict[str, bytes] = {}
    last_out: dict[str, float] = {}  # key -> the newest time it was stamped with
    next_latch = calibration_every_s

    def put(key: str, payload: bytes) -> None:
        publisher = publishers.get(key)
        if publisher is None:
            raise SourceError(f"source scheduled key {key!r} it did not declare")
        zenoh_put(publisher, payload, key)
        stats.bytes += len(payload)
        stats.per_key[key] += 1

    def done() -> bool:
        if count is None:
            return False
        return (stats.frames if counts_frames else stats.joint_batches) >= count

    while not stop.is_set() and not done():
        # An endless source (period inf) has one pass; 0 * inf would make every time NaN.
        pass_offset = stats.passes * source.period if stats.passes else 0.0
        for item in source.schedule():
            at = pass_offset + item.at
            if realtime and stop.wait(max(0.0, wall_start + at - time.monotonic())):
                break
            while latched and at >= next_latch:
                for key, payload in latched.items():
                    put(key, payload)
                    stats.calibrations += 1
                next_latch += calibration_every_s
            offset = base + pass_offset
            if realtime and t0 is None:
                # Live pacing stamps the time it really goes out: a source that falls behind
                # (a loaded box) then publishes fewer frames, never frames dated in the past.
                offset += max(0.0, time.monotonic() - wall_start - at)
                # That lateness shrinks when the source catches up after a stall; the next
                # message would then be dated before the previous one of its key (a telemetry
                # batch the edge drops as out_of_order). Each key's times only go forward.
                offset += _behind(item.message, offset, last_out.get(item.key))
            message = _stamped(item.message, stats.per_key.get(item.key, 0), offset)
            if isinstance(message, (Frame, JointSamples)):
                last_out[item.key] = _last_time(message)
            payload = _encode(message)
            put(item.key, payload)
            if on_put is not None:
                on_put(item.key, message)
            if isinstance(message, Frame):
                stats.frames += 1
                stats.last_t = message.t
            elif isinstance(message, JointSamples):
                stats.joint_batches += 1
                stats.joint_samples += len(message)
                stats.last_t = float(message.t[-1])
            else:
                stats.calibrations += 1
                latched[item.key] = payload
            if stop.is_set() or done():
                break
        stats.passes += 1
        if not loop:
            break
    return stats
