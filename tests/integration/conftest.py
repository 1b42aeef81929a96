"""Real processes on loopback: ``hrc cloud``, ``hrc edge``, ``hrc sim`` as children.

The tiny models are exported once per session (torch, in one child process). Children get
an environment without the developer's ``HRC_*`` variables and their output in the test's
temporary directory (shown when a child fails to start).
"""

from __future__ import annotations

import os
import secrets
import socket
import sys
from collections.abc import Iterator
from pathlib import Path

import httpx
import pytest
from prometheus_client.parser import text_string_to_metric_families

from edge.processes import Child
from edge.sources.recordings import recordings_dir
from edge.zenoh_config import build_zenoh_config, open_session
from shared.messages import Prediction
from tests.edge.support.helpers import MatchedPublishers

REPO = Path(__file__).resolve().parents[2]
DATA = recordings_dir()
NTU_SKELETON = DATA / "ntu" / "S001C001P001R001A001.skeleton"
HRC = [sys.executable, "-m", "hrc"]
CELL = "cell-1"


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def clean_env(**extra: str) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if not k.startswith("HRC_")}
    env["PYTHONUNBUFFERED"] = "1"
    env.update(extra)
    return env


@pytest.fixture(scope="session")
def tiny_models(exported_models) -> Path:
    return exported_models["tiny"]


class Cloud:
    """``hrc cloud --dev`` on SQLite in ``directory``; restartable on the same port."""

    def __init__(self, directory: Path, port: int | None = None) -> None:
        self.directory = directory
        self.port = port or free_port()
        self.token = secrets.token_urlsafe(16)
        self.url = f"http://127.0.0.1:{self.port}"
        self.child: Child | None = None
        self.starts = 0

    def start(self) -> Cloud:
        self.starts += 1
        env = clean_env(
            HRC_CLOUD_DEV_TOKEN=self.token,
            HRC_DATABASE_URL=f"sqlite:///{self.directory / 'cloud.db'}",
        )
        argv = [*HRC, "cloud", "--dev", "--host", "127.0.0.1", "--port", str(self.port)]
        self.child = Child(f"cloud-{self.starts}", argv, self.directory, env)
        assert self.child.wait_for("HRC_CLOUD_URL", 60) == self.url
        return self

    def stop(self) -> None:
        if self.child is not None:
            self.child.stop()
            self.child = None

    def get(self, path: str, **params) -> dict:
        resp = httpx.get(
            self.url + path,
            params=params,
            headers={"Authorization": f"Bearer {self.token}"},
            timeout=40,
        )
        resp.raise_for_status()
        return resp.json()

    def audit_ids(self, cell: str = CELL) -> list[str]:
        """Stored prediction ids of ``cell`` in arrival order (the API gives newest first)."""
        page = self.get(f"/v1/cells/{cell}/predictions", limit=1000)
        return [entry["prediction"]["id"] for entry in reversed(page["predictions"])]


class Edge:
    """``hrc edge`` listening on its own zenoh port, with a connected test session."""

    def __init__(
        self,
        directory: Path,
        models: Path,
        cloud: Cloud,
        *,
        name: str = "edge",
        zenoh_port: int | None = None,
        spool: Path | None = None,
        env: dict[str, str] | None = None,
    ) -> None:
        self.zenoh_port = zenoh_port or free_port()
        self.endpoint = f"tcp/127.0.0.1:{self.zenoh_port}"
        argv = [
            *HRC, "edge", "--models", str(models), "--cloud-url", cloud.url,
            "--zenoh-listen", self.endpoint, "--spool", str(spool or directory / "spool"),
            "--http-port", "0", "--edge-id", "it-edge", "--cell", CELL, "--stride", "15",
            "--allow-untrained",  # the tests' models are exported untrained
        ]  # fmt: skip
        child_env = clean_env(
            HRC_CLOUD_TOKEN=cloud.token,
            HRC_UPLINK_BACKOFF_MAX_S="0.5",
            HRC_ORT_THREADS="1",
            **(env or {}),
        )
        self.child = Child(name, argv, directory, child_env)
        self.http = self.child.wait_for("HRC_EDGE_HTTP", 90)
        self.session = open_session(build_zenoh_config(connect=[self.endpoint]))
        self.produced: list[Prediction] = []
        self._sub = self.session.declare_subscriber(
            f"hrc/{CELL}/edge/*/prediction",
            lambda s: self.produced.append(Prediction.model_validate_json(s.payload.to_bytes())),
        )
        self._publishers = MatchedPublishers(self.session, "the edge")

    def put(self, key: str, payload: bytes) -> None:
        self._publishers.put(key, payload)

    def metrics(self) -> dict[tuple[str, tuple[tuple[str, str], ...]], float]:
        text = httpx.get(self.http + "/metrics", timeout=10).text
        out = {}
        for family in text_string_to_metric_families(text):
            for sample in family.samples:
                out[(sample.name, tuple(sorted(sample.labels.items())))] = sample.value
        return out

    def metric(self, name: str, **labels: str) -> float:
        return self.metrics().get((name, tuple(sorted(labels.items()))), 0.0)

    def stop(self) -> int | None:
        if not self.session.is_closed():
            self.session.close()
        return self.child.stop()


@pytest.fixture
def processes() -> Iterator[list]:
    """Things with ``stop()`` to end after the test, newest first, even when it fails."""
    started: list = []
    yield started
    for thing in reversed(started):
        thing.stop()


@pytest.fixture(scope="session")
def lean_recording(tmp_path_factory) -> Path:
    """A short twin recording: the operator walks up to the moving arm and leans in
    (``dangerous_observation``), one small camera, with the robot's calibration."""
    import edge.twin  # noqa: F401  (headless GL before mujoco)
    from edge.twin.run import TwinConfig, record

    path = tmp_path_factory.mktemp("lean") / "lean.mcap"
    config = TwinConfig(seed=11, duration=9.0, cameras=1, scenario="safety", width=96,
                        height=54, depth=False, cell=CELL,
                        script=("dangerous_observation",))  # fmt: skip
    record(config, path)
    return path
