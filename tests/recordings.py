"""Twin recordings the tests share (fixtures in tests/conftest.py), each made once per session
by the real simulator, read back into wire messages by kind, labels and metadata.

Kept short and small (tiny images) so the suite stays within CI's budget.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from edge.twin.recording import RecordingReader, WireMessage
from shared.wire import decode_calibration, decode_frame, decode_joints


class Recorded:
    """A recording read back: wire messages by kind, labels, metadata."""

    def __init__(self, path: Path, config) -> None:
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


def make(tmp_path_factory, name: str, **config) -> Recorded:
    """Record ``config`` (``TwinConfig`` fields) into a session temporary file."""
    import edge.twin  # noqa: F401  (the headless GL default, before mujoco loads)
    from edge.twin.run import TwinConfig, record

    cfg = TwinConfig(**config)
    path = tmp_path_factory.mktemp("twin") / f"{name}.mcap"
    record(cfg, path)
    return Recorded(path, cfg)
