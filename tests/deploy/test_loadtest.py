"""deploy/loadtest/locustfile.py driven by the real ``locust`` against a real ``hrc cloud``:
standalone, and distributed (one master, one worker) as users would run it."""

from __future__ import annotations

import csv
import os
import secrets
import shutil
import socket
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

from hrc.benchmarks.common import Process, cloud_env

REPO = Path(__file__).resolve().parents[2]
LOCUSTFILE = REPO / "deploy" / "loadtest" / "locustfile.py"
LOCUST = shutil.which("locust", path=str(Path(sys.executable).parent)) or "locust"


@pytest.fixture(scope="module")
def cloud(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[str, str]]:
    token = secrets.token_urlsafe(16)
    server = Process([sys.executable, "-m", "hrc", "cloud", "--port", "0"],
                      cloud_env(tmp_path_factory.mktemp("cloud"), token))  # fmt: skip
    try:
        yield server.url(), token
    finally:
        server.stop()


def _env(token: str) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if not k.startswith("HRC_")}
    env.update(HRC_LOAD_TOKEN=token, HRC_LOAD_CELLS="2", HRC_LOAD_PREFIX=secrets.token_hex(4))
    return env


def _stats(prefix: Path) -> dict[str, dict[str, str]]:
    with open(f"{prefix}_stats.csv", newline="") as f:
        return {row["Name"]: row for row in csv.DictReader(f)}


def _check(stats: dict[str, dict[str, str]]) -> None:
    post = stats["POST /v1/predictions"]
    assert int(post["Request Count"]) > 0 and int(post["Failure Count"]) == 0
    assert int(stats["GET instruction (long-poll)"]["Failure Count"]) == 0
    e2e = stats["prediction->robot"]
    assert int(e2e["Request Count"]) > 0
    assert float(e2e["99%"]) > 0


HEADLESS = ["--headless", "-u", "5", "-r", "5", "-t", "6s", "--only-summary"]


@pytest.mark.timeout(120)
def test_locust_posts_predictions_and_robots_measure_prediction_to_robot(
    cloud: tuple[str, str], tmp_path: Path
) -> None:
    url, token = cloud
    run = subprocess.run(
        [LOCUST, "-f", str(LOCUSTFILE), "--host", url, *HEADLESS, "--csv", str(tmp_path / "s")],
        env=_env(token), capture_output=True, text=True, timeout=90,
    )  # fmt: skip
    assert run.returncode == 0, run.stderr[-2000:]
    _check(_stats(tmp_path / "s"))


@pytest.mark.timeout(120)
def test_locust_runs_the_same_load_as_master_and_worker(
    cloud: tuple[str, str], tmp_path: Path
) -> None:
    url, token = cloud
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    env = _env(token)
    master = subprocess.Popen(
        [LOCUST, "-f", str(LOCUSTFILE), "--host", url, *HEADLESS, "--master",
         "--master-bind-host", "127.0.0.1", "--master-bind-port", str(port),
         "--expect-workers", "1", "--csv", str(tmp_path / "m")],
        env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    worker = subprocess.Popen(
        [LOCUST, "-f", str(LOCUSTFILE), "--worker", "--master-host", "127.0.0.1",
         "--master-port", str(port)],
        env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    )  # fmt: skip
    try:
        _out, err = master.communicate(timeout=90)
        assert master.returncode == 0, err[-2000:]
        worker.wait(30)  # the master tells its worker to quit
    finally:
        for p in (master, worker):
            if p.poll() is None:
                p.kill()
                p.wait()
    _check(_stats(tmp_path / "m"))
