"""Dashboard tests: a real server on loopback (uvicorn in a thread) with known tokens of
every role, browsers simulated by httpx clients that keep cookies, and an SSE reader."""

from __future__ import annotations

import json
import queue
import threading
from collections.abc import Iterator
from pathlib import Path

import httpx
import pytest

from cloud.settings import Settings
from tests.cloud.conftest import Live, auth, start_live

ADMIN = "dash-admin-token"
EDGE = "dash-edge-token"
ROBOT_1 = "dash-robot-cell-1"
VIEWER = "dash-viewer-token"
VIEWER_2 = "dash-viewer-cell-2"


def write_tokens(path: Path) -> Path:
    path.write_text(
        json.dumps(
            {
                "tokens": [
                    {"token": ADMIN, "role": "admin", "name": "alice"},
                    {"token": EDGE, "role": "edge", "name": "edge-box"},
                    {"token": ROBOT_1, "role": "robot", "cells": ["cell-1"], "name": "ur5-a"},
                    {"token": VIEWER, "role": "viewer", "name": "vera"},
                    {"token": VIEWER_2, "role": "viewer", "cells": ["cell-2"], "name": "vic"},
                ]
            }
        )
    )
    return path


def start(directory: Path, **overrides) -> Live:
    values = {
        "database_url": f"sqlite:///{directory / 'cloud.db'}",
        "tokens_file": write_tokens(directory / "tokens.json"),
        "stale_after": 5.0,
    }
    values.update(overrides)
    return start_live(Settings(**values))


@pytest.fixture(scope="module")
def live(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Live]:
    """One server shared by a module's tests (they use fresh cell ids where it matters)."""
    server = start(tmp_path_factory.mktemp("dashboard"))
    yield server
    server.stop()


def browser(live: Live, token: str | None = None) -> httpx.Client:
    """A client that keeps cookies like a browser, signed in with ``token`` when given;
    ``client.csrf`` is the session's CSRF token."""
    client = httpx.Client(base_url=live.url, timeout=10)
    client.csrf = None  # type: ignore[attr-defined]
    if token is not None:
        r = client.post("/dashboard/api/session", json={"token": token})
        assert r.status_code == 200, r.text
        client.csrf = r.json()["csrf"]  # type: ignore[attr-defined]
    return client


def edge_client(live: Live) -> httpx.Client:
    return httpx.Client(base_url=live.url, headers=auth(EDGE), timeout=10)


class Events:
    """Server-sent events read in a thread: ``next(name)`` the next event of that name."""

    def __init__(self, client: httpx.Client, path: str) -> None:
        self._queue: queue.Queue[tuple[str, dict]] = queue.Queue()
        self._client = client
        self.status: int | None = None
        self._ready = threading.Event()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._read, args=(path,), daemon=True)
        self._thread.start()
        self._ready.wait(10)

    def _read(self, path: str) -> None:
        try:
            with self._client.stream("GET", path, timeout=httpx.Timeout(10, read=30)) as r:
                self.status = r.status_code
                self._ready.set()
                name = None
                for line in r.iter_lines():
                    if self._stop.is_set():
                        return
                    if line.startswith("event: "):
                        name = line[7:]
                    elif line.startswith("data: ") and name:
                        self._queue.put((name, json.loads(line[6:])))
        except httpx.HTTPError:
            pass
        finally:
            self._ready.set()

    def next(self, name: str, timeout: float = 10.0, where=lambda d: True) -> dict:
        """The next event called ``name`` whose data passes ``where`` (others are skipped)."""
        import time

        deadline = time.monotonic() + timeout
        while True:
            left = deadline - time.monotonic()
            if left <= 0:
                raise AssertionError(f"no {name} event within {timeout} s")
            try:
                got, data = self._queue.get(timeout=left)
            except queue.Empty:
                continue
            if got == name and where(data):
                return data

    def close(self) -> None:
        self._stop.set()
