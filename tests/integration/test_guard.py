"""The guard channel end to end, with no cloud running: a twin recording replayed by
``hrc sim replay`` into the real ``hrc edge``, read by a robot's ``GuardClient``."""

from __future__ import annotations

import os
import signal
import subprocess
import threading
import time

import pytest

from edge.processes import Child
from edge.twin.recording import RecordingReader
from edge.zenoh_config import build_zenoh_config, open_session
from shared.guard import GuardClient, GuardMessage
from shared.keys import guard_key
from tests.edge.support.onnx_models import write_model_dir
from tests.integration.conftest import CELL, HRC, clean_env, free_port
from tests.polling import wait_until

VALID_FOR_S = 0.2


class GuardEdge:
    """``hrc edge`` without a cloud (its URL points at a closed port), a robot's session on
    it, every guard message kept."""

    def __init__(self, directory) -> None:
        self.endpoint = f"tcp/127.0.0.1:{free_port()}"
        argv = [
            *HRC, "edge", "--models", str(write_model_dir(directory / "models")),
            "--cloud-url", f"http://127.0.0.1:{free_port()}", "--zenoh-listen", self.endpoint,
            "--spool", str(directory / "spool"), "--http-port", "0", "--edge-id", "guard-edge",
            "--cell", CELL, "--stride", "15", "--allow-untrained",
        ]  # fmt: skip
        env = clean_env(HRC_CLOUD_TOKEN="unused", HRC_ORT_THREADS="1")
        self.child = Child("edge", argv, directory, env)
        self.child.wait_for("HRC_EDGE_HTTP", 90)
        self.session = open_session(build_zenoh_config(connect=[self.endpoint]))
        self.messages: list[GuardMessage] = []
        self._lock = threading.Lock()
        self._sub = self.session.declare_subscriber(guard_key(CELL), self._keep)
        self.client = GuardClient(self.session, CELL)

    def _keep(self, sample) -> None:
        with self._lock:
            self.messages.append(GuardMessage.decode(sample.payload.to_bytes()))

    def seen(self) -> list[GuardMessage]:
        with self._lock:
            return list(self.messages)

    def replay(self, recording, *extra: str) -> subprocess.Popen:
        return subprocess.Popen(
            [*HRC, "sim", "replay", str(recording), "--zenoh-connect", self.endpoint,
             "--realtime", "--block-frames", "--wait-subscribers", "20", *extra],
            env=clean_env(), stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
        )  # fmt: skip

    def kill(self) -> None:
        os.killpg(self.child.proc.pid, signal.SIGKILL)

    def stop(self) -> None:
        self.client.close()
        if not self.session.is_closed():
            self.session.close()
        self.child.stop()


@pytest.fixture
def guard_edge(tmp_path):
    edge = GuardEdge(tmp_path)
    yield edge
    edge.stop()


def _lean_window(recording) -> int:
    """How many frames of the recording are labelled dangerous_observation with a body."""
    with RecordingReader(recording) as reader:
        labels = [i for i in reader.items() if getattr(i, "safety", None) is not None]
    return sum(1 for lab in labels if lab.safety.value == "dangerous_observation")


@pytest.mark.slow
def test_a_lean_in_reads_as_speed_zero_and_a_killed_edge_as_a_stop(lean_recording, guard_edge):
    assert _lean_window(lean_recording) > 0  # the scripted lean is in the recording
    # before any stream: the edge serves cell-1 and already says stop (nothing known)
    wait_until(lambda: not guard_edge.client.current().local, what="the edge's first message")
    assert guard_edge.client.current().speed_scale == 0.0
    sim = guard_edge.replay(lean_recording)
    out, _ = sim.communicate(timeout=180)
    assert sim.returncode == 0, out
    messages = guard_edge.seen()
    frames = [m for m in messages if m.captured_at is not None]
    # one message per frame the edge evaluated (frames coalesce only when the guard is behind)
    assert len(frames) >= 0.5 * 9.0 * 30, (len(frames), len(messages))
    print(f"guard: {len(messages)} messages, {len(frames)} for frames")
    # measured, not unknown: the robot calibration and telemetry reached the monitor
    measured = [m for m in frames if m.separation_m is not None]
    assert measured, sorted({m.reason for m in frames})
    # the lean: a measured separation inside the protective distance, speed 0
    leaning = [m for m in measured if m.reason == "separation" and m.speed_scale == 0.0]
    assert leaning, min(m.separation_m for m in measured)
    print(
        f"guard: {len(measured)} measured, {len(leaning)} at speed 0 (separation), "
        f"closest {min(m.separation_m for m in measured):.2f} m"
    )
    assert all(m.level == "danger" for m in leaning)
    assert all(m.separation_m <= m.protective_m for m in leaning)
    seqs = [m.seq for m in messages]
    assert seqs == sorted(set(seqs))  # strictly increasing
    # after the replay: no fresh view, so the edge's interval messages say stop
    wait_until(lambda: guard_edge.client.current().speed_scale == 0.0, what="a stop")
    assert not guard_edge.client.current().local

    # the edge killed mid-stream: the robot's client makes its own stop within valid_for_s
    looping = guard_edge.replay(lean_recording, "--loop")
    try:
        wait_until(lambda: len(guard_edge.seen()) > len(messages) + 10, timeout=60,
                   what="guard messages of the second replay")  # fmt: skip
        assert not guard_edge.client.current().local
        guard_edge.kill()
        killed = time.monotonic()
        wait_until(lambda: guard_edge.client.current().reason == "guard_stale", timeout=5,
                   interval=0.005, what="the client's own stop")  # fmt: skip
        waited = time.monotonic() - killed
        print(f"guard: the client stopped {waited * 1000:.0f} ms after the kill")
        assert guard_edge.client.current().speed_scale == 0.0
        # behaviour, not a benchmark: well within a second of the last message's validity
        assert waited < VALID_FOR_S + 1.0, waited
    finally:
        looping.kill()
        looping.communicate(timeout=30)
