"""``hrc edge`` refuses bad configuration with one line and a non-zero exit."""

from __future__ import annotations

import os
import subprocess
import sys

from tests.edge.support.onnx_models import write_model_dir


def run_edge(*args: str, env: dict[str, str] | None = None) -> subprocess.CompletedProcess:
    clean = {k: v for k, v in os.environ.items() if not k.startswith("HRC_")}
    return subprocess.run(
        [sys.executable, "-m", "hrc", "edge", *args],
        capture_output=True,
        text=True,
        timeout=60,
        env={**clean, **(env or {})},
    )


def test_a_model_that_does_not_match_exits_1_naming_the_mismatch(tmp_path):
    models = write_model_dir(tmp_path / "models", window=100)
    result = run_edge(
        "--models", str(models), "--cloud-url", "http://127.0.0.1:9", "--spool",
        str(tmp_path / "spool"), "--http-port", "0",
        env={"HRC_CLOUD_TOKEN": "t"},
    )  # fmt: skip
    assert result.returncode == 1
    assert "hrc edge: ManifestError: contact/test:" in result.stderr
    assert "window" in result.stderr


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
    assert "model directory" in result.stderr and "does not exist" in result.stderr
