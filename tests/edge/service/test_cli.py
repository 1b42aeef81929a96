"""``hrc edge`` starts on any exported model directory as it is, and refuses bad configuration
with one line and a non-zero exit."""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys

import pytest

from edge.processes import Child
from tests.edge.support.onnx_models import model_path, write_model_dir


def run_edge(*args: str, env: dict[str, str] | None = None) -> subprocess.CompletedProcess:
    clean = {k: v for k, v in os.environ.items() if not k.startswith("HRC_")}
    return subprocess.run(
        [sys.executable, "-m", "hrc", "edge", *args],
        capture_output=True,
        text=True,
        timeout=60,
        env={**clean, **(env or {})},
    )


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.parametrize("variant", ["tiny", "edge"])
def test_hrc_edge_starts_on_an_exported_directory_without_frame_flags(
    variant, exported_models, tmp_path
):
    env = {k: v for k, v in os.environ.items() if not k.startswith("HRC_")}
    env |= {"HRC_CLOUD_TOKEN": "t", "PYTHONUNBUFFERED": "1"}
    argv = [
        sys.executable, "-m", "hrc", "edge", "--models", str(exported_models[variant]),
        "--cloud-url", "http://127.0.0.1:9", "--spool", str(tmp_path / "spool"),
        "--http-port", "0", "--zenoh-listen", f"tcp/127.0.0.1:{_free_port()}",
        "--allow-untrained",
    ]  # fmt: skip
    edge = Child(f"edge-{variant}", argv, tmp_path, env)
    try:
        assert edge.wait_for("HRC_EDGE_HTTP", 120).startswith("http://127.0.0.1:")
    finally:
        assert edge.stop() == 0
    log = edge.log_path.read_text()
    assert f"fusion={variant} arch v2 fp32 on onnxruntime UNTRAINED" in log


def test_a_mismatching_frame_flag_is_refused_in_one_line(tmp_path):
    models = write_model_dir(tmp_path / "models", frames=4, skeleton_frames=12)
    result = run_edge(
        "--models", str(models), "--cloud-url", "http://127.0.0.1:9", "--spool",
        str(tmp_path / "spool"), "--http-port", "0", "--frames", "15", "--allow-untrained",
        env={"HRC_CLOUD_TOKEN": "t", "HRC_SKELETON_FRAMES": "12"},
    )  # fmt: skip
    assert result.returncode == 1
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    assert lines[0].startswith("hrc edge: ConfigError: frames 15 (--frames or HRC_FRAMES) ")
    assert "disagrees with the fusion model (test): its manifest says rgb_frames 4" in lines[0]
    assert "skeleton_frames" not in lines[0]  # 12 agrees


def test_a_model_that_contradicts_its_own_manifest_exits_1_naming_the_mismatch(tmp_path):
    models = write_model_dir(tmp_path / "models", window=100)
    manifest = json.loads(model_path(models, "contact").read_text())
    manifest["preprocessing"]["window"] = 200  # the input shape still says 100
    model_path(models, "contact").write_text(json.dumps(manifest))
    result = run_edge(
        "--models", str(models), "--cloud-url", "http://127.0.0.1:9", "--spool",
        str(tmp_path / "spool"), "--http-port", "0", "--allow-untrained",
        env={"HRC_CLOUD_TOKEN": "t"},
    )  # fmt: skip
    assert result.returncode == 1
    assert "hrc edge: ManifestError: contact/test:" in result.stderr
    assert "input 'window' has shape ['B', 100, 28], expected ['B', *[200, 28]]" in result.stderr


def test_missing_required_settings_exit_1_naming_them(tmp_path):
    result = run_edge("--models", str(tmp_path))
    assert result.returncode == 1
    assert "hrc edge: ConfigError: invalid edge settings" in result.stderr
    assert "cloud_url" in result.stderr and "cloud_token" in result.stderr


def test_settings_come_from_the_environment_too(tmp_path):
    result = run_edge(
        env={
            "HRC_MODELS": str(tmp_path / "nowhere"),
            "HRC_CLOUD_URL": "http://127.0.0.1:9",
            "HRC_CLOUD_TOKEN": "t",
            "HRC_SPOOL": str(tmp_path / "spool"),
        }
    )
    assert result.returncode == 1
    assert "model repository" in result.stderr and "does not exist" in result.stderr


def test_untrained_models_are_refused_in_one_line_without_allow_untrained(tmp_path):
    models = write_model_dir(tmp_path / "models")
    result = run_edge(
        "--models", str(models), "--cloud-url", "http://127.0.0.1:9", "--spool",
        str(tmp_path / "spool"), "--http-port", "0", env={"HRC_CLOUD_TOKEN": "t"},
    )  # fmt: skip
    assert result.returncode == 1
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    assert lines[0].startswith("hrc edge: ConfigError: model directory ")
    assert "fusion, safety untrained (manifest training: null" in lines[0]
    assert "--allow-untrained" in lines[0]


def test_the_pipeline_depth_comes_from_the_flag_or_the_environment_and_must_be_at_least_0(
    tmp_path,
):
    models = write_model_dir(tmp_path / "models")
    env = {k: v for k, v in os.environ.items() if not k.startswith("HRC_")}
    env |= {"HRC_CLOUD_TOKEN": "t", "PYTHONUNBUFFERED": "1", "HRC_PIPELINE_DEPTH": "0"}
    argv = [
        sys.executable, "-m", "hrc", "edge", "--models", str(models),
        "--cloud-url", "http://127.0.0.1:9", "--spool", str(tmp_path / "spool"),
        "--http-port", "0", "--zenoh-listen", f"tcp/127.0.0.1:{_free_port()}",
        "--allow-untrained",
    ]  # fmt: skip
    edge = Child("edge-serial", argv, tmp_path, env)
    try:
        edge.wait_for("HRC_EDGE_HTTP", 120)
    finally:
        assert edge.stop() == 0
    assert "pipeline depth 0;" in edge.log_path.read_text()
    result = run_edge(
        "--models", str(models), "--cloud-url", "http://127.0.0.1:9", "--spool",
        str(tmp_path / "spool2"), "--http-port", "0", "--allow-untrained",
        "--pipeline-depth", "-1", env={"HRC_CLOUD_TOKEN": "t"},
    )  # fmt: skip
    assert result.returncode == 1
    assert "invalid edge settings" in result.stderr and "pipeline_depth" in result.stderr


def test_hrc_edge_logs_its_cpu_backend_and_precision_and_serves_keeping_up(tmp_path):
    import urllib.request

    from edge.inference.cpu import cpu_info, int8_pays

    models = write_model_dir(tmp_path / "models")
    env = {k: v for k, v in os.environ.items() if not k.startswith("HRC_")}
    env |= {"HRC_CLOUD_TOKEN": "t", "PYTHONUNBUFFERED": "1"}
    argv = [
        sys.executable, "-m", "hrc", "edge", "--models", str(models),
        "--cloud-url", "http://127.0.0.1:9", "--spool", str(tmp_path / "spool"),
        "--http-port", "0", "--zenoh-listen", f"tcp/127.0.0.1:{_free_port()}",
        "--allow-untrained", "--camera-priority", "cam-2,cell-1/cam-1",
    ]  # fmt: skip
    edge = Child("edge-cpu", argv, tmp_path, env)
    try:
        url = edge.wait_for("HRC_EDGE_HTTP", 120)
        with urllib.request.urlopen(url + "/readyz", timeout=10) as reply:
            checks = json.loads(reply.read())["checks"]
    finally:
        assert edge.stop() == 0
    cpu = cpu_info()
    log = edge.log_path.read_text()
    assert f"cpu {cpu.model}, vector extensions " in log
    assert "inference backend onnxruntime (the default)" in log
    # no int8 files here: fp32 on any CPU, and the reason says which way the table went
    assert "precision fp32 (" in log
    assert ("no int8 files" in log) == int8_pays(cpu)[0]
    assert checks["keeping_up"]["ok"] is True
    assert checks["keeping_up"]["detail"]["keeping_up"] is None  # no camera yet
