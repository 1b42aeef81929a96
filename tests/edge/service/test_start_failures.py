"""``hrc edge`` as a real process when zenoh cannot open: it exits non-zero with one line
naming the cause (never hangs), and a SIGTERM while it starts ends it."""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tests.edge.support.onnx_models import write_model_dir

#: Far above what a start takes on a loaded box, far below "hangs forever".
EXIT_BOUND_S = 60


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@pytest.fixture(scope="module")
def models(tmp_path_factory) -> Path:
    return write_model_dir(tmp_path_factory.mktemp("models") / "models")


def _argv(models: Path, tmp_path: Path, *zenoh: str) -> list[str]:
    return [
        sys.executable, "-m", "hrc", "edge", "--models", str(models),
        "--cloud-url", "http://127.0.0.1:9", "--spool", str(tmp_path / "spool"),
        "--http-port", "0", "--allow-untrained", *zenoh,
    ]  # fmt: skip


def _env(**extra: str) -> dict[str, str]:
    clean = {k: v for k, v in os.environ.items() if not k.startswith("HRC_")}
    return {**clean, "HRC_CLOUD_TOKEN": "t", "PYTHONUNBUFFERED": "1", **extra}


def _run(argv: list[str], **env: str) -> subprocess.CompletedProcess:
    # A hang is a TimeoutExpired here: the test fails instead of waiting forever.
    return subprocess.run(
        argv, capture_output=True, text=True, timeout=EXIT_BOUND_S, env=_env(**env)
    )


def _last_line(result: subprocess.CompletedProcess) -> str:
    lines = result.stderr.strip().splitlines()
    assert lines, result.stdout
    return lines[-1]


def test_an_unreachable_router_in_client_mode_exits_1_with_one_line_naming_it(models, tmp_path):
    endpoint = f"tcp/127.0.0.1:{_free_port()}"  # nothing listens there
    result = _run(_argv(models, tmp_path, "--zenoh-mode", "client", "--zenoh-connect", endpoint))
    assert result.returncode == 1, result.stderr[-2000:]
    line = _last_line(result)
    assert line.startswith("hrc edge: ZenohError: cannot open a zenoh session"), line
    assert f"mode client, connect {endpoint}" in line
    assert "HRC_EDGE_HTTP" not in result.stdout


def test_a_missing_zenoh_config_file_exits_1_naming_the_file(models, tmp_path):
    missing = tmp_path / "nope.json5"
    result = _run(_argv(models, tmp_path, "--zenoh-config", str(missing)))
    assert result.returncode == 1, result.stderr[-2000:]
    assert _last_line(result) == f"hrc edge: ConfigError: zenoh config file {missing}: not found"


def test_a_malformed_zenoh_config_file_exits_1_naming_the_file(models, tmp_path):
    bad = tmp_path / "bad.json5"
    bad.write_text("{ mode: client, connect: [[[ ")
    result = _run(_argv(models, tmp_path, "--zenoh-config", str(bad)))
    assert result.returncode == 1, result.stderr[-2000:]
    assert _last_line(result).startswith(f"hrc edge: ConfigError: zenoh config file {bad}:")


def _waiting_config(tmp_path: Path) -> Path:
    """A client that is told to keep trying its (absent) router: zenoh's open blocks."""
    path = tmp_path / "waiting.json5"
    endpoint = f"tcp/127.0.0.1:{_free_port()}"
    connect = {"endpoints": [endpoint], "timeout_ms": -1, "exit_on_failure": False}
    path.write_text(json.dumps({"mode": "client", "connect": connect}))
    return path


def test_a_zenoh_open_that_never_returns_is_given_up_after_the_open_timeout(models, tmp_path):
    config = _waiting_config(tmp_path)
    result = _run(
        _argv(models, tmp_path, "--zenoh-config", str(config), "--zenoh-mode", "client"),
        HRC_ZENOH_OPEN_TIMEOUT_S="1",
    )
    assert result.returncode == 1, result.stderr[-2000:]
    line = _last_line(result)
    assert line.startswith("hrc edge: ZenohError: cannot open a zenoh session"), line
    assert "not open after 1 s" in line


def test_sigterm_while_zenoh_is_opening_ends_the_edge(models, tmp_path):
    config = _waiting_config(tmp_path)
    log = tmp_path / "edge.log"
    with log.open("wb") as out:
        proc = subprocess.Popen(
            _argv(models, tmp_path, "--zenoh-config", str(config), "--zenoh-mode", "client"),
            stdout=out,
            stderr=subprocess.STDOUT,
            env=_env(HRC_ZENOH_OPEN_TIMEOUT_S="600"),  # only the signal can end the wait
        )
    try:
        deadline = time.monotonic() + EXIT_BOUND_S
        while b"opening the zenoh session" not in log.read_bytes():
            assert proc.poll() is None, log.read_text()
            assert time.monotonic() < deadline, log.read_text()
            time.sleep(0.1)
        proc.send_signal(signal.SIGTERM)
        status = proc.wait(EXIT_BOUND_S)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    text = log.read_text()
    assert status == 0, text
    assert "hrc edge: stopped while starting" in text


def test_a_token_the_cloud_refuses_exits_1_with_one_line_before_zenoh(models, tmp_path):
    from tests.edge.support.cloud_stub import CloudStub

    cloud = CloudStub(token="the-right-one")
    try:
        argv = _argv(models, tmp_path, "--zenoh-listen", f"tcp/127.0.0.1:{_free_port()}")
        argv[argv.index("--cloud-url") + 1] = cloud.url
        result = _run(argv, HRC_CLOUD_TOKEN="a-wrong-one")
    finally:
        cloud.stop()
    assert result.returncode == 1, result.stderr[-2000:]
    line = _last_line(result)
    assert line.startswith("hrc edge: ConfigError: the cloud refused the edge's token: HTTP 401")
    assert f"{cloud.url}/v1/whoami" in line
    assert cloud.statuses == []  # not one prediction posted
