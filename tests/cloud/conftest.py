"""Real servers on loopback for the cloud tests: uvicorn in a thread, a free port each, a
fresh SQLite file (or PostgreSQL for tests marked ``postgres``), known tokens."""

from __future__ import annotations

import json
import threading
import time
import uuid
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import httpx
import pytest
import uvicorn

from cloud.app import create_app
from cloud.serve import Server, bind, url_of
from cloud.settings import Settings

ADMIN = "admin-token-for-tests"
EDGE = "edge-token-for-tests"
EDGE_CELL_1 = "edge-token-cell-1-only"
EDGE_7 = "edge-token-bound-to-edge-7"
ROBOT_1 = "robot-token-cell-1"
ROBOT_2 = "robot-token-cell-2"


def write_tokens(path: Path) -> Path:
    import hashlib

    path.write_text(
        json.dumps(
            {
                "tokens": [
                    {"token": ADMIN, "role": "admin"},
                    # stored hashed, to show both forms work
                    {"token": "sha256:" + hashlib.sha256(EDGE.encode()).hexdigest(),
                     "role": "edge"},
                    {"token": EDGE_CELL_1, "role": "edge", "cells": ["cell-1"]},
                    {"token": EDGE_7, "role": "edge", "edge_id": "edge-7"},
                    {"token": ROBOT_1, "role": "robot", "cells": ["cell-1"]},
                    {"token": ROBOT_2, "role": "robot", "cells": ["cell-2"]},
                ]
            }
        )
    )  # fmt: skip
    return path


def auth(token: str) -> dict[str, str]:
    return {"Authorization": f"Bearer {token}"}


@dataclass
class Live:
    url: str
    settings: Settings
    server: Server
    thread: threading.Thread

    def client(self, token: str | None = ADMIN, timeout: float = 10.0) -> httpx.Client:
        return httpx.Client(
            base_url=self.url, headers=auth(token) if token else {}, timeout=timeout
        )

    def stop(self) -> None:
        self.server.should_exit = True
        self.thread.join(15)


def start_live(settings: Settings) -> Live:
    app = create_app(settings)
    sock = bind("127.0.0.1", 0)
    config = uvicorn.Config(app, log_level="warning", lifespan="on", timeout_graceful_shutdown=1)
    server = Server(config)
    thread = threading.Thread(target=server.run, kwargs={"sockets": [sock]}, daemon=True)
    thread.start()
    deadline = time.monotonic() + 15
    while not server.started:
        if not thread.is_alive() or time.monotonic() > deadline:
            raise RuntimeError("test server did not start")
        time.sleep(0.01)
    return Live(url_of(sock), settings, server, thread)


@pytest.fixture
def tokens_file(tmp_path: Path) -> Path:
    return write_tokens(tmp_path / "tokens.json")


@pytest.fixture
def make_server(tmp_path: Path) -> Iterator[Callable[..., Live]]:
    """Start servers (stopped at teardown); keyword arguments override settings."""
    started: list[Live] = []
    tokens = write_tokens(tmp_path / "tokens.json")

    def make(**overrides: Any) -> Live:
        values: dict[str, Any] = {
            "database_url": f"sqlite:///{tmp_path / 'cloud.db'}",
            "tokens_file": tokens,
            "stale_after": 5.0,
        }
        values.update(overrides)
        live = start_live(Settings(**values))
        started.append(live)
        return live

    yield make
    for live in started:
        live.stop()


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Live]:
    """One server shared by a module's tests (they use fresh cell ids); stale_after 5 s."""
    d = tmp_path_factory.mktemp("cloud")
    live = start_live(
        Settings(
            database_url=f"sqlite:///{d / 'cloud.db'}",
            tokens_file=write_tokens(d / "tokens.json"),
            stale_after=5.0,
        )
    )
    yield live
    live.stop()


def new_cell() -> str:
    return f"cell-{uuid.uuid4().hex[:10]}"


def prediction(
    cell_id: str,
    camera_id: str = "cam-1",
    *,
    action: str | None = None,
    safety: str | None = None,
    contact: str | None = None,
    contact_unknown: str | None = None,
    position: list[float] | None = None,
    threshold: bool | None = None,
    captured_at: datetime | None = None,
    id: str | None = None,
    edge_id: str = "edge-1",
    models: list[dict[str, str]] | None = None,
) -> dict[str, Any]:
    """A wire prediction (dict), unique id, captured now unless given; without ``models``
    it names none, as an older edge does (``model_refs`` makes a matching list)."""
    p: dict[str, Any] = {
        "id": id or uuid.uuid4().hex,
        "cell_id": cell_id,
        "camera_id": camera_id,
        "edge_id": edge_id,
        "captured_at": (captured_at or datetime.now(UTC)).isoformat(),
    }
    if action:
        p["action"] = {"label": action, "confidence": 0.9}
    if safety:
        p["safety"] = {"label": safety, "confidence": 0.8}
    if contact:
        p["contact"] = {"label": contact, "confidence": 0.7}
    if contact_unknown:
        p["contact_unknown"] = contact_unknown
    if position is not None:
        p["operator_position"] = position
    if threshold is not None:
        p["contact_threshold"] = threshold
    if models is not None:
        p["models"] = models
    return p


def model_refs(
    *names: str, sha: str = "0123456789ab", version: str = "edge-v1-fp32"
) -> list[dict[str, str]]:
    """Wire ``ModelRef`` dicts, one per name; ``sha`` is the stem of each sha256 prefix
    (the name's initial replaces its first digit, so the three networks differ)."""
    initial = {"fusion": "f", "safety": "5", "contact": "c"}
    return [{"name": n, "version": version, "sha256": initial[n] + sha[1:]} for n in names]


def post(client: httpx.Client, *predictions: dict[str, Any]) -> httpx.Response:
    return client.post("/v1/predictions", json={"predictions": list(predictions)})


def empty_postgres() -> str:
    """The server named by HRC_TEST_POSTGRES_URL with every table dropped (skips the test
    when there is none)."""
    import os

    url = os.environ.get("HRC_TEST_POSTGRES_URL")
    if not url:
        pytest.skip("HRC_TEST_POSTGRES_URL is not set (no PostgreSQL server)")
    from cloud.store import Store, metadata

    store = Store(url)
    metadata.drop_all(store.engine)
    store.close()
    return url


@pytest.fixture(params=["sqlite", pytest.param("postgresql", marks=pytest.mark.postgres)])
def database_url(request: pytest.FixtureRequest, tmp_path: Path) -> str:
    """A fresh, empty database: a SQLite file, or (marked ``postgres``) ``empty_postgres``."""
    if request.param == "sqlite":
        return f"sqlite:///{tmp_path / 'cloud.db'}"
    return empty_postgres()
