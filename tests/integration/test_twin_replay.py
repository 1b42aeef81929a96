"""A twin recording replayed by ``hrc sim replay`` into the real ``hrc edge`` and cloud."""

from __future__ import annotations

import subprocess

import pytest

import edge.twin  # noqa: F401  (headless GL before mujoco)
from edge.twin.run import TwinConfig, record
from tests.integration.conftest import CELL, HRC, Cloud, Edge, clean_env
from tests.polling import wait_until

STRIDE = 15  # the edge's --stride in these tests: one tick per 15 frames of a camera


@pytest.mark.slow
def test_a_replayed_recording_gives_one_prediction_per_tick(tiny_models, tmp_path, processes):
    recording = tmp_path / "twin.mcap"
    config = TwinConfig(seed=8, duration=3.0, cameras=2, scenario="production", width=160,
                        height=90, cell=CELL)  # fmt: skip
    result = record(config, recording)
    assert result.frames == 2 * 90
    cloud = Cloud(tmp_path).start()
    processes.append(cloud)
    edge = Edge(tmp_path, tiny_models, cloud)
    processes.append(edge)
    # --realtime: the replay's own 30 fps, as cameras send it (at --max-rate an edge that
    # falls behind coalesces ticks, by design: ingest's ticks_skipped)
    sim = subprocess.run(
        [*HRC, "sim", "replay", str(recording), "--zenoh-connect", edge.endpoint,
         "--realtime", "--block-frames", "--wait-subscribers", "20"],
        env=clean_env(), capture_output=True, text=True, timeout=180,
    )  # fmt: skip
    assert sim.returncode == 0, sim.stdout + sim.stderr
    assert "180 frames, 600 telemetry samples in 60 batches" in sim.stdout
    for camera in ("cam0", "cam1"):
        wait_until(lambda c=camera: edge.metric("hrc_edge_frames_received_total", camera=c)
                   == 90, timeout=60, what=f"{camera}'s frames")  # fmt: skip
        due = 90 // STRIDE  # ticks the camera's frames made due

        def accounted(c=camera, n=due):
            ran = edge.metric("hrc_edge_ticks_total", camera=c)
            return ran + edge.metric("hrc_edge_ticks_skipped_total", camera=c) >= n and ran

        wait_until(accounted, timeout=120, what=f"{camera}'s ticks")
        ticks = edge.metric("hrc_edge_ticks_total", camera=camera)
        assert ticks + edge.metric("hrc_edge_ticks_skipped_total", camera=camera) == due
        wait_until(lambda c=camera, n=ticks: len([p for p in edge.produced
                                                  if p.camera_id == c]) >= n,
                   timeout=60, what=f"{camera}'s predictions")  # fmt: skip
        predictions = [p for p in edge.produced if p.camera_id == camera]
        assert len(predictions) == ticks  # one prediction per tick, no more
        assert len({p.id for p in predictions}) == ticks
