"""``hrc sim`` as a real process publishing to this test's zenoh session."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from edge.sources.ntu import read_ntu_skeleton
from shared.wire import decode_frame, decode_joints

from .conftest import DATA

SKELETON = DATA / "ntu" / "S001C001P001R001A001.skeleton"


def _hrc(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "hrc", "sim", *args],
        capture_output=True,
        text=True,
        timeout=120,
    )


def test_sim_ntu_process_publishes_the_clip(endpoint, collect):
    collector = collect("hrc/c9/camera/ntu0/frame")
    done = _hrc(
        "ntu", str(SKELETON), "--cell", "c9", "--camera", "ntu0", "--zenoh-connect", endpoint,
        "--max-rate", "--count", "10", "--wait-subscribers", "30", "--block-frames",
        "--size", "480x270",
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert "10 frames" in done.stdout
    collector.wait_for_count(10)
    frames = [decode_frame(p) for _, p in collector.samples()]
    skeleton = read_ntu_skeleton(SKELETON)
    assert [f.seq for f in frames] == list(range(10))
    assert (frames[0].rgb.width, frames[0].rgb.height) == (480, 270)
    np.testing.assert_array_equal(frames[9].bodies[0].joints, skeleton[9][0].joints)
    # The clock's start, for a parent that follows the replay (hrc demo's truth column).
    values = dict(line.split("=", 1) for line in done.stdout.splitlines() if "=" in line)
    assert frames[0].t == pytest.approx(float(values["HRC_SIM_T0"]), abs=1e-3)
    assert float(values["HRC_SIM_PERIOD"]) > 0  # a clip's pass has a length


def test_sim_synthetic_process_publishes_frames_and_telemetry(endpoint, collect):
    collector = collect("hrc/c8/**")
    done = _hrc(
        "synthetic", "--cameras", "2", "--robot", "arm", "--duration", "1", "--cell", "c8",
        "--camera", "cam", "--zenoh-connect", endpoint, "--max-rate", "--wait-subscribers", "30",
        "--block-frames",
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    collector.wait_for_count(60, "/frame")
    collector.wait_for_count(20, "/joints")
    assert len(collector.samples("/frame")) == 60
    keys = {k for k, _ in collector.samples()}
    assert "hrc/c8/camera/cam-0/frame" in keys and "hrc/c8/camera/cam-1/calibration" in keys
    samples = sum(len(decode_joints(p)) for _, p in collector.samples("/robot/arm/joints"))
    assert samples == 200


def test_sim_reports_a_bad_recording_in_one_line_and_exits_1(tmp_path):
    bad = tmp_path / "bad.skeleton"
    bad.write_text("3\n1\n")
    done = _hrc("ntu", str(bad), "--cell", "c", "--camera", "k", "--max-rate")
    assert done.returncode == 1
    assert "SourceError" in done.stderr and "truncated" in done.stderr
    assert "Traceback" not in done.stderr


def test_sim_refuses_a_bad_endpoint_without_a_traceback():
    done = _hrc("synthetic", "--cell", "c", "--camera", "k", "--zenoh-connect", "nowhere")
    assert done.returncode == 1
    assert "ConfigError" in done.stderr and "<protocol>/<address>" in done.stderr
