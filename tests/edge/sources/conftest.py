"""Real zenoh sessions on loopback for the source tests: a listening subscriber per test."""

from __future__ import annotations

import socket
import threading
import time
from collections.abc import Callable, Iterator

import pytest
import zenoh

from edge.sources.recordings import recordings_dir
from edge.zenoh_config import build_zenoh_config, open_session

DATA = recordings_dir()


def free_endpoint() -> str:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return f"tcp/127.0.0.1:{s.getsockname()[1]}"


class Collector:
    """Subscribes to a key expression and keeps every (key, payload); the callback only appends."""

    def __init__(self, session: zenoh.Session, key_expr: str) -> None:
        self._lock = threading.Lock()
        self._samples: list[tuple[str, bytes]] = []
        self._subscriber = session.declare_subscriber(key_expr, self._on_sample)

    def _on_sample(self, sample: zenoh.Sample) -> None:
        with self._lock:
            self._samples.append((str(sample.key_expr), sample.payload.to_bytes()))

    def samples(self, key_suffix: str = "") -> list[tuple[str, bytes]]:
        with self._lock:
            return [(k, p) for k, p in self._samples if k.endswith(key_suffix)]

    def wait_for_count(self, count: int, key_suffix: str = "", timeout_s: float = 30.0) -> None:
        """Poll until at least ``count`` samples on keys ending ``key_suffix`` have arrived."""
        deadline = time.monotonic() + timeout_s
        while len(self.samples(key_suffix)) < count:
            if time.monotonic() > deadline:
                keys = sorted({k for k, _ in self.samples()})
                raise AssertionError(
                    f"timed out waiting for {count} samples on *{key_suffix}: have "
                    f"{len(self.samples(key_suffix))} (all keys seen: {keys})"
                )
            time.sleep(0.02)

    def close(self) -> None:
        self._subscriber.undeclare()


@pytest.fixture
def endpoint() -> str:
    return free_endpoint()


@pytest.fixture
def listener(endpoint: str) -> Iterator[zenoh.Session]:
    """The test's own session, listening on ``endpoint`` (sources connect to it)."""
    session = open_session(build_zenoh_config(listen=[endpoint]))
    yield session
    session.close()


@pytest.fixture
def source_session(endpoint: str, listener: zenoh.Session) -> Iterator[zenoh.Session]:
    """A separate session for the source under test, connected to the listener."""
    session = open_session(build_zenoh_config(connect=[endpoint]))
    yield session
    session.close()


@pytest.fixture
def collect(listener: zenoh.Session) -> Iterator[Callable[[str], Collector]]:
    collectors: list[Collector] = []

    def make(key_expr: str) -> Collector:
        collectors.append(Collector(listener, key_expr))
        return collectors[-1]

    yield make
    for c in collectors:
        c.close()
