"""Recordings the twin's tests share, each made once per session by the real simulator.

Kept short and small (tiny images) so the whole twin suite stays within CI's budget.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

import edge.twin  # noqa: F401  (the headless GL default, before mujoco loads)
from edge.twin.recording import RecordingReader, WireMessage
from edge.twin.run import TwinConfig, record
from shared.wire import decode_calibration, decode_frame, decode_joints


class Recorded:
    """A recording read back: wire messages by kind, labels, metadata."""

    def __init__(self, path: Path, config: TwinConfig) -> None:
        self.path = path
        self.config = config
        with RecordingReader(path) as reader:
            self.items = list(reader.items())
            self.metadata = reader.metadata
            self.counts = reader.counts
        self.messages = [m for m in self.items if isinstance(m, WireMessage)]
        self.labels = [m for m in self.items if not isinstance(m, WireMessage)]
        self.contacts = json.loads(self.metadata["hrc.twin.contacts"]["events"])

    def frames(self, camera: str | None = None):
        return [
            (m, decode_frame(m.data))
            for m in self.messages
            if m.key.endswith("/frame") and (camera is None or f"/{camera}/" in m.key)
        ]

    def batches(self):
        return [decode_joints(m.data) for m in self.messages if m.key.endswith("/joints")]

    def calibrations(self):
        return {m.key.split("/")[3]: decode_calibration(m.data) for m in self.messages
                if m.key.endswith("/calibration") and m.key.split("/")[2] == "camera"}  # fmt: skip

    def telemetry(self) -> dict[str, np.ndarray]:
        batches = self.batches()
        return {k: np.concatenate([getattr(b, k) for b in batches])
                for k in ("t", "tau_j", "tau_ext", "q", "dq")}  # fmt: skip

    def frame_labels(self):
        return {(lab.key, lab.seq): lab for lab in self.labels if lab.key.endswith("/frame")}


def _make(tmp_path_factory, name: str, **config) -> Recorded:
    cfg = TwinConfig(**config)
    path = tmp_path_factory.mktemp("twin") / f"{name}.mcap"
    record(cfg, path)
    return Recorded(path, cfg)


@pytest.fixture(scope="session")
def mixed_recording(tmp_path_factory) -> Recorded:
    """6 s of the mixed scenario, two cameras at 160x90 with depth."""
    return _make(tmp_path_factory, "mixed", seed=3, duration=6.0, cameras=2,
                 scenario="mixed", width=160, height=90)  # fmt: skip


@pytest.fixture(scope="session")
def safety_recording(tmp_path_factory) -> Recorded:
    """P2's safety behaviours in turn, one small camera at 10 fps, no depth."""
    script = ("dangerous_observation", "observation", "passing", "interaction", "camera_fault",
              "occlusion", "leave")  # fmt: skip
    return _make(tmp_path_factory, "safety", seed=2, duration=44.0, cameras=1, fps=10.0,
                 scenario="safety", width=96, height=54, depth=False, script=script)  # fmt: skip


@pytest.fixture(scope="session")
def contact_recording(tmp_path_factory) -> Recorded:
    """Contacts of all four classes (seed 5's first round), telemetry only."""
    return _make(tmp_path_factory, "contact", seed=5, duration=32.0, cameras=0,
                 scenario="contact")  # fmt: skip
