"""The monitor on a twin recording: the wire's skeletons, calibrations and telemetry, the
twin's own robot pose; every ``dangerous_observation`` frame (head within 0.5 m of a moving
link) reads as danger, with a separation under 0.5 m."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("mujoco")
pytest.importorskip("mcap")

from edge.separation import ArmModel, ProtectiveParams, RobotPose, SeparationMonitor
from shared.vocab import SafetyLevel, SafetyState
from shared.wire import decode_calibration, decode_frame, decode_joints
from tests.edge.separation.scene import yaw_transform


@pytest.fixture(scope="module")
def recording(tmp_path_factory) -> Path:
    from edge.twin.run import TwinConfig, record

    path = tmp_path_factory.mktemp("sep") / "lean.mcap"
    record(TwinConfig(seed=2, duration=6.0, cameras=1, fps=10.0, scenario="safety", width=48,
                      height=27, depth=False, script=("dangerous_observation",)), path)  # fmt: skip
    return path


@pytest.mark.parametrize("floor", ["always", "approaching"])
def test_dangerous_observation_frames_are_danger(recording: Path, floor: str) -> None:
    from edge.twin.recording import RecordingReader, WireMessage
    from edge.twin.scene import ROBOT_BASE, ROBOT_YAW

    with RecordingReader(recording) as reader:
        items = list(reader.items())
    labels = {(x.key, x.seq): x for x in items if not isinstance(x, WireMessage)}
    monitor = SeparationMonitor("cell-1", ProtectiveParams(v_h_floor=floor))
    monitor.set_robot(RobotPose("panda", yaw_transform(ROBOT_BASE, ROBOT_YAW), ArmModel.panda()))
    calibrations, dangerous = {}, []
    for m in (x for x in items if isinstance(x, WireMessage)):
        camera, kind = m.key.split("/")[3], m.key.rsplit("/", 1)[-1]
        if kind == "calibration":
            calibrations[camera] = decode_calibration(m.data)
        elif kind == "joints":
            batch = decode_joints(m.data)
            for t, q, dq in zip(batch.t, batch.q, batch.dq, strict=True):
                monitor.update_robot("panda", float(t), q, dq)
        elif kind == "frame":
            frame = decode_frame(m.data)
            result = monitor.update_camera(camera, frame.t, frame.t, frame.bodies,
                                           calibrations.get(camera))  # fmt: skip
            label = labels.get((m.key, frame.seq))
            if label is not None and label.safety == SafetyState.DANGEROUS_OBSERVATION:
                dangerous.append(result)
    assert len(dangerous) >= 10
    assert all(r.level == SafetyLevel.DANGER and r.speed_scale == 0.0 for r in dangerous)
    separations = np.array([r.separation_m for r in dangerous])
    assert (separations < 0.5).all()
