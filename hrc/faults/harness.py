"""The fault suite's world: real processes on loopback, started, watched and faulted.

``World`` starts what a scenario needs as children (``edge.processes.Child``: own process
group, output in ``<root>/<name>.log``): ``hrc cloud --dev`` on SQLite, ``hrc edge``, a zenoh
router (``python -m hrc.faults.router``: a zenoh-python session in router mode, standing in
for ``zenohd``), ``hrc sim synthetic`` sources, and a robot client in a thread of this
process that records every instruction it gets. ``close()`` stops everything, newest first.
"""

from __future__ import annotations

import contextlib
import json
import os
import secrets
import signal
import socket
import sys
import threading
import time
import urllib.error
import urllib.request
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from edge.processes import Child

__all__ = [
    "CELL",
    "HRC",
    "Follower",
    "World",
    "edge_argv",
    "free_port",
    "kill",
    "metrics_of",
    "post_json",
]

CELL = "cell-1"
PYTHON = [sys.executable]
HRC = [*PYTHON, "-m", "hrc"]


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def hrc(skew_s: float = 0.0, clock_file: Path | None = None) -> list[str]:
    """The ``hrc`` command, on a wall clock shifted by ``skew_s`` when it is not 0, or by
    what ``clock_file`` says while it runs (``hrc.faults.skewed``)."""
    if clock_file is not None:
        return [*PYTHON, "-m", "hrc.faults.skewed", f"@{clock_file}"]
    return HRC if not skew_s else [*PYTHON, "-m", "hrc.faults.skewed", str(skew_s)]


def edge_argv(
    models: Path, cloud_url: str, spool: Path, zenoh: list[str], skew_s: float = 0.0
) -> list[str]:
    """The one place that launches ``hrc edge`` for the suite. ``--allow-untrained``: the
    suite measures fail-safe behaviour, not labels, and runs on the exported untrained
    models (``hrc faults`` builds them); trained ones run the same."""
    return [
        *hrc(skew_s),
        "edge",
        "--models",
        str(models),
        "--cloud-url",
        cloud_url,
        "--spool",
        str(spool),
        "--allow-untrained",
        "--http-port",
        "0",
        "--edge-id",
        "faults-edge",
        "--cell",
        CELL,
        "--stride",
        "15",
        *zenoh,
    ]


def metrics_of(
    url: str, token: str | None = None
) -> dict[tuple[str, tuple[tuple[str, str], ...]], float]:
    """A Prometheus endpoint's samples by (name, sorted labels); ``token`` for the cloud's
    (it shows edge ids and clock offsets only to a token)."""
    from prometheus_client.parser import text_string_to_metric_families

    request = urllib.request.Request(url + "/metrics")
    if token:
        request.add_header("Authorization", f"Bearer {token}")
    with urllib.request.urlopen(request, timeout=10) as resp:
        text = resp.read().decode()
    out = {}
    for family in text_string_to_metric_families(text):
        for sample in family.samples:
            out[(sample.name, tuple(sorted(sample.labels.items())))] = sample.value
    return out


def _answer(request: urllib.request.Request, timeout: float) -> tuple[int, Any]:
    try:
        with urllib.request.urlopen(request, timeout=timeout) as resp:
            return resp.status, json.loads(resp.read() or b"null")
    except urllib.error.HTTPError as exc:
        return exc.code, json.loads(exc.read() or b"null")


def get_json(url: str, token: str | None = None, timeout: float = 10.0) -> tuple[int, Any]:
    request = urllib.request.Request(url)
    if token:
        request.add_header("Authorization", f"Bearer {token}")
    return _answer(request, timeout)


def post_json(url: str, token: str, body: Any = None, timeout: float = 10.0) -> tuple[int, Any]:
    """POST ``body`` (``{}`` when None) as JSON: (HTTP status, reply body)."""
    data = json.dumps(body if body is not None else {}).encode()
    request = urllib.request.Request(url, data=data, method="POST")
    request.add_header("Authorization", f"Bearer {token}")
    request.add_header("Content-Type", "application/json")
    return _answer(request, timeout)


def wait_for(check, timeout: float, interval: float = 0.05) -> float | None:
    """Seconds until ``check()`` is truthy, or None after ``timeout``."""
    start = time.monotonic()
    while time.monotonic() - start < timeout:
        if check():
            return time.monotonic() - start
        time.sleep(interval)
    return None


@dataclass
class Seen:
    at: float  # time.monotonic() when the robot client returned it
    level: str
    kind: str
    reason: str
    local: bool
    prediction_ids: list[str]
    contact: str | None
    contact_unknown: str | None
    local_reason: str | None = None  # why the client stopped on its own (unreachable, ...)
    camera_faults: tuple[str, ...] = ()

    @property
    def perceived(self) -> bool:
        """From the cloud and based on predictions (not a stale, no-data or local stop)."""
        return (
            not self.local and bool(self.prediction_ids) and self.reason not in ("stale", "no_data")
        )


class Follower:
    """A robot client (``shared.robot_client``) in a thread, recording what it was told."""

    def __init__(self, url: str, token: str, cell: str = CELL) -> None:
        self.url, self.token, self.cell = url, token, cell
        self.seen: list[Seen] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="follower", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        from shared.robot_client import RobotClient

        with RobotClient(self.url, self.token, self.cell, wait=1.0, connect_timeout=1.0) as c:
            while not self._stop.is_set():
                ins = c.next()
                self.seen.append(
                    Seen(
                        time.monotonic(),
                        ins.safety_level.value,
                        ins.command.kind.value,
                        ins.basis.reason.value,
                        c.last_was_local,
                        list(ins.basis.prediction_ids),
                        ins.basis.contact.value if ins.basis.contact else None,
                        ins.basis.contact_unknown.value if ins.basis.contact_unknown else None,
                        c.local_reason,
                        tuple(ins.basis.camera_faults),
                    )
                )

    def first_after(self, t: float, predicate) -> float | None:
        """Seconds from ``t`` to the first instruction after it that satisfies ``predicate``."""
        for s in list(self.seen):
            if s.at >= t and predicate(s):
                return s.at - t
        return None

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(15)


@dataclass
class World:
    """One scenario's processes under ``root``."""

    root: Path
    models: Path
    token: str = field(default_factory=lambda: secrets.token_urlsafe(16))
    children: list[Any] = field(default_factory=list)

    def env(self, **extra: str) -> dict[str, str]:
        env = {k: v for k, v in os.environ.items() if not k.startswith("HRC_")}
        env.update(PYTHONUNBUFFERED="1", **extra)
        return env

    def start(self, name: str, argv: list[str], env: dict[str, str]) -> Child:
        child = Child(name, argv, self.root, env)
        self.children.append(child)
        return child

    # --- the parts -----------------------------------------------------------------------------
    def cloud(
        self, name: str = "cloud", port: int = 0, clock_file: Path | None = None, **env: str
    ) -> tuple[Child, str]:
        """``hrc cloud --dev``; with ``clock_file``, its wall clock shifted by what the file
        says (rewrite it to step the clock)."""
        db = self.root / "cloud.db"
        port = port or free_port()
        child = self.start(
            name,
            [
                *hrc(clock_file=clock_file),
                "cloud",
                "--dev",
                "--host",
                "127.0.0.1",
                "--port",
                str(port),
            ],
            self.env(HRC_CLOUD_DEV_TOKEN=self.token, HRC_DATABASE_URL=f"sqlite:///{db}", **env),
        )
        return child, child.wait_for("HRC_CLOUD_URL", 90)

    def edge(
        self,
        cloud_url: str,
        *,
        zenoh: list[str],
        name: str = "edge",
        spool: str = "spool",
        skew_s: float = 0.0,
        **env: str,
    ) -> tuple[Child, str]:
        argv = edge_argv(self.models, cloud_url, self.root / spool, zenoh, skew_s)
        defaults = {"HRC_UPLINK_BACKOFF_MAX_S": "0.5", "HRC_ORT_THREADS": "1"}
        child = self.start(name, argv, self.env(HRC_CLOUD_TOKEN=self.token, **defaults, **env))
        return child, child.wait_for("HRC_EDGE_HTTP", 120)

    def router(self, port: int, name: str = "router") -> Child:
        child = self.start(name, [*PYTHON, "-m", "hrc.faults.router", str(port)], self.env())
        child.wait_for("HRC_ZENOH_ROUTER", 30)
        return child

    def synthetic(
        self,
        endpoint: str,
        *,
        cameras: int,
        robot: str | None = None,
        camera: str = "cam",
        name: str = "synthetic",
        skew_s: float = 0.0,
        extra: tuple[str, ...] = (),
    ) -> Child:
        argv = [
            *hrc(skew_s),
            "sim",
            "synthetic",
            "--cell",
            CELL,
            "--camera",
            camera,
            "--cameras",
            str(cameras),
            "--zenoh-connect",
            endpoint,
            "--realtime",
            "--size",
            "320x180",
        ]
        if robot:
            argv += ["--robot", robot]
        return self.start(name, [*argv, *extra], self.env())

    def follower(self, cloud_url: str) -> Follower:
        f = Follower(cloud_url, self.token)
        self.children.append(f)
        return f

    def close(self) -> None:
        for child in reversed(self.children):
            try:
                child.stop()
            except Exception as exc:  # cleanup must go on to the end
                print(f"hrc faults: stopping {child}: {exc}", file=sys.stderr)
        self.children.clear()


def kill(child: Child) -> None:
    """SIGKILL the child's process group (no clean shutdown) and reap it."""
    with contextlib.suppress(ProcessLookupError):
        os.killpg(child.proc.pid, signal.SIGKILL)
    child.proc.wait(10)
    child.stop()
