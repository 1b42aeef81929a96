"""``hrc demo --duration``: every process starts, instructions flow, everything stops."""

from __future__ import annotations

import re
import shutil
import subprocess

import pytest

from tests.edge.support.onnx_models import mark_trained
from tests.integration.conftest import HRC, clean_env


@pytest.mark.slow
@pytest.mark.parametrize("trained", [False, True], ids=["untrained", "trained"])
def test_the_demo_runs_prints_instructions_and_its_links_and_exits_cleanly(
    tiny_models, tmp_path, trained
):
    var = tmp_path / "var"
    # --models: the run must not depend on whether the repository's models/ is there yet.
    models = shutil.copytree(tiny_models, tmp_path / "models")  # no first-run build
    if trained:
        mark_trained(models)  # the edge then starts without --allow-untrained
    result = subprocess.run(
        [*HRC, "demo", "--var", str(var), "--models", str(models), "--cloud-port", "0",
         "--zenoh-port", "0", "--edge-http-port", "0", "--duration", "20", "--live"],
        env=clean_env(), capture_output=True, text=True, timeout=240,
    )  # fmt: skip
    out = result.stdout
    assert result.returncode == 0, out + result.stderr
    if trained:
        assert "UNTRAINED" not in out and "--allow-untrained" not in out
    else:
        assert "UNTRAINED MODELS: fusion, safety, contact" in out
        assert f"UNTRAINED MODELS in {models}: starting the edge with --allow-untrained" in out
    assert "ntu (real NTU RGB+D clip S001C001P001R001A001)" in out
    assert "hrc demo: dashboard http://127.0.0.1:" in out
    assert re.search(r"hrc demo: live view http://127\.0\.0\.1:\d+/live/ ", out), out
    lines = [line for line in out.splitlines() if " cell-1 #" in line]
    assert any("cam-0=" in line and "ntu=" in line for line in lines), out
    for name in ("ntu", "synthetic", "edge", "cloud"):
        assert f"hrc demo: {name} stopped" in out
    assert "hrc demo: edge stopped (status 0)" in out
