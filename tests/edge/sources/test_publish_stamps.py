"""Live pacing after a stall: each key's times only go forward.

``hrc bench e2e`` rows dropped 5-16 telemetry batches as ``out_of_order``. Cause: a realtime
source stamps each message with the time it goes out (schedule + lateness); after a stall
(a loaded box) the next batch goes out on time, its lateness is smaller, so its first sample
was dated before the stalled batch's last one and ``ContactMonitor`` dropped it. Here the
clock is simulated: the box stalls 60 ms while a batch goes out, so the next one goes out
10 ms late, and the one after on time.
"""

from __future__ import annotations

import threading

import numpy as np
import pytest

from edge.metrics import EdgeMetrics
from edge.pipeline.contact import ContactMonitor
from edge.sources import publish as pub
from edge.sources.synthetic import SyntheticCell
from shared.wire import decode_joints

STALL_S = 0.060  # longer than the 50 ms between batches: the next one goes out late


class _Clock:
    """monotonic() and time() of the publisher, advanced only by waits and stalls."""

    def __init__(self) -> None:
        self.now = 0.0

    def monotonic(self) -> float:
        return self.now

    def time(self) -> float:
        return 1_700_000_000.0 + self.now


class _Stop(threading.Event):
    def __init__(self, clock: _Clock) -> None:
        super().__init__()
        self.clock = clock

    def wait(self, timeout: float | None = None) -> bool:
        self.clock.now += timeout or 0.0
        return self.is_set()


class _Publisher:
    def __init__(self, key: str, sent: list, clock: _Clock) -> None:
        self.key, self.sent, self.clock = key, sent, clock
        self.matching_status = True

    def put(self, payload: bytes) -> None:
        if self.key.endswith("/joints"):
            batches = sum(1 for k, _ in self.sent if k == self.key)
            if batches % 5 == 3:  # the box stalls while this batch goes out
                self.clock.now += STALL_S
        self.sent.append((self.key, payload))


class _Session:
    def __init__(self, clock: _Clock) -> None:
        self.sent: list[tuple[str, bytes]] = []
        self.clock = clock

    def declare_publisher(self, key: str, **_options) -> _Publisher:
        return _Publisher(key, self.sent, self.clock)


def _out_of_order(sent: list[tuple[str, bytes]]) -> tuple[int, int]:
    """(batches the edge's contact monitor dropped as out_of_order, batches taken)."""
    metrics = EdgeMetrics()
    monitor = ContactMonitor(
        None, mean=np.zeros(28), std=np.ones(28), thresholds=[1.0] * 7, window=20, stride=10,
        capacity=400, max_age_s=60.0, metrics=metrics,
    )  # fmt: skip
    taken = 0
    for key, payload in sent:
        if key.endswith("/joints"):
            taken += monitor.on_samples("c", "panda", decode_joints(payload))
    dropped = metrics.telemetry_dropped.labels(reason="out_of_order")._value.get()
    return int(dropped), taken


def _publish(monkeypatch: pytest.MonkeyPatch) -> list[tuple[str, bytes]]:
    clock = _Clock()
    monkeypatch.setattr(pub, "time", clock)
    session = _Session(clock)
    cell = SyntheticCell(cell="c", cameras=[], robot="panda", duration_s=1.0, size=(64, 36))
    pub.publish(session, cell, realtime=True, stop=_Stop(clock))
    return session.sent


def test_a_stall_then_catch_up_dates_no_batch_before_the_previous_one(monkeypatch) -> None:
    sent = _publish(monkeypatch)
    times = [decode_joints(p).t for k, p in sent if k.endswith("/joints")]
    assert len(times) == 20  # 1 s at 200 Hz in batches of 10
    firsts, lasts = [t[0] for t in times], [t[-1] for t in times]
    assert all(f > last for f, last in zip(firsts[1:], lasts[:-1], strict=True))
    # the stalled batches are still dated when they went out (never in the past)
    assert all(np.all(np.diff(t) > 0) for t in times)
    dropped, taken = _out_of_order(sent)
    assert (dropped, taken) == (0, 20)


def test_without_the_guard_the_catch_up_batch_is_dropped_as_out_of_order(monkeypatch) -> None:
    """The cause, reproduced: stamping only by lateness (the old code) dates the batch after
    each stall before its predecessor, and the contact monitor drops it."""
    monkeypatch.setattr(pub, "_behind", lambda *_: 0.0)
    dropped, taken = _out_of_order(_publish(monkeypatch))
    # stalls at batches 3, 8, 13 (18: no batch 20 follows): 4, 9, 14 late, 5, 10, 15 dropped
    assert dropped == 3 and taken == 17
