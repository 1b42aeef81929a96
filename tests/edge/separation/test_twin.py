"""The monitor on a twin recording: the wire's skeletons, calibrations (the robot's too) and
telemetry, replayed as the guard thread feeds them (``edge.evaluation.separation``); every
``dangerous_observation`` frame (head within 0.5 m of a moving link) reads as danger, with a
separation under 0.5 m, under both readings of the human-speed floor."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("mujoco")
pytest.importorskip("mcap")

from edge.evaluation.separation import replay_separation
from edge.separation import ProtectiveParams
from shared.vocab import SafetyLevel, SafetyState


@pytest.mark.parametrize("floor", ["always", "approaching"])
def test_dangerous_observation_frames_are_danger(safety_recording, floor: str) -> None:
    dangerous = []

    def keep(label, result) -> None:
        if label.safety == SafetyState.DANGEROUS_OBSERVATION:
            dangerous.append(result)

    replay_separation(safety_recording.path, ProtectiveParams(v_h_floor=floor), on_frame=keep)
    assert len(dangerous) >= 10
    assert all(r.level == SafetyLevel.DANGER and r.speed_scale == 0.0 for r in dangerous)
    separations = np.array([r.separation_m for r in dangerous])
    assert (separations < 0.5).all()
