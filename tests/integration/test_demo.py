"""``hrc demo --duration``: every process starts, instructions flow, everything stops; with
the synthetic cell + NTU clip, and with a replayed twin recording (the default source)."""

from __future__ import annotations

import re
import shutil
import subprocess

import pytest

import edge.twin  # noqa: F401  (headless GL before mujoco)
from edge.twin.run import TwinConfig, record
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
        [*HRC, "demo", "--var", str(var), "--models", str(models), "--source", "synthetic",
         "--cloud-port", "0", "--zenoh-port", "0", "--edge-http-port", "0", "--duration", "20",
         "--live"],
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


@pytest.mark.slow
def test_the_demo_on_a_twin_replay_acts_on_the_twin_cameras_and_prints_the_truth(
    tiny_models, tmp_path
):
    # A short scripted recording (the demo's own is 60 s; rendering it is the first run's
    # cost, not this test's): a production action, then a gesture to the robot.
    recording = tmp_path / "twin.mcap"
    record(
        TwinConfig(seed=90101, duration=6.0, cameras=2, scenario="production", width=160,
                   height=90, depth=False, script=("part_picking", "robot_guiding")),
        recording,
    )  # fmt: skip
    models = mark_trained(shutil.copytree(tiny_models, tmp_path / "models"))
    result = subprocess.run(
        [*HRC, "demo", "--var", str(tmp_path / "var"), "--models", str(models),
         "--recording", str(recording), "--cloud-port", "0", "--zenoh-port", "0",
         "--edge-http-port", "0", "--duration", "25"],
        env=clean_env(), capture_output=True, text=True, timeout=240,
    )  # fmt: skip
    out = result.stdout
    assert result.returncode == 0, out + result.stderr  # instructions rested on predictions
    assert "UNTRAINED" not in out
    assert "hrc demo: cameras  cell-1: cam0, cam1 (twin replay of twin.mcap" in out
    assert "subject S90101" in out
    assert "(the twin's Panda, its 200 Hz telemetry)" in out
    assert "CANNOT RENDER" not in out and "ntu" not in out  # no NTU camera with the twin
    lines = [line for line in out.splitlines() if " cell-1 #" in line]
    # Instructions on the twin's own cameras, each with the recording's truth beside it.
    based = [line for line in lines if re.search(r"cameras cam0=\w+.* cam1=\w+", line)]
    assert based, out
    assert all(re.search(r" \| truth t=\d+\.\ds (RP\d|-) action=", line) for line in lines)
    assert any("action=part_picking" in line or "action=robot_guiding" in line
               for line in lines), out  # fmt: skip
    assert "hrc demo: against the recording's truth (" in out  # the closing tally
    for name in ("twin", "edge", "cloud"):
        assert f"hrc demo: {name} stopped" in out
    assert "hrc demo: synthetic stopped" not in out
    assert "hrc demo: edge stopped (status 0)" in out
    assert (tmp_path / "var" / "logs" / "twin.log").is_file()
