"""``hrc eval``'s separation section: the separation monitor on twin recordings, scored on the
simulator's own geometry.

Each recording is replayed in log order into one ``edge.separation.SeparationMonitor`` per
cell, exactly the calls the edge's guard thread makes (robot calibration -> ``set_robot``,
each telemetry sample -> ``update_robot``, each camera frame -> ``update_camera`` with the
frame's bodies and its camera's calibration), on the recording's own clock (capture time as
the monotonic time too: a replay has no transport delay). The cell's result after each frame
is scored against that frame's label:

- ``distance_error_m``: ``|separation_m - truth|`` over frames where both exist (the truth is
  ``Label.separation_m``, MuJoCo's distance between the person's and the robot's geoms; the
  monitor's is between its own capsules: their radii and the skeleton's error both count);
  p50 and p95 by nearest rank, with n; and its sign (``signed_p05``, ``signed_p95`` of
  monitor minus truth, ``safe_side`` the share of frames where the monitor's distance is
  not larger than the truth);
- ``danger_recall``: the share of ``dangerous_observation`` frames the monitor calls danger;
- ``false_stop_rate``: the share of ``passing`` and ``observation`` frames it calls danger
  (speed 0); ``caution_rate`` the share it slows;
- ``reasons``: how often each reason decided, over all frames.
Rates carry their Wilson 95 % interval; figures with n = 0 are ``null`` (strict JSON).
Torch-free and model-free: the monitor is geometry, not a network.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from edge.datasets.recording import Label, RecordingReader, WireMessage
from edge.evaluation.metrics import rate
from edge.separation.monitor import RobotPose, SeparationMonitor, SeparationResult
from edge.separation.protective import ProtectiveParams
from edge.separation.robot import ArmModels
from shared.calibration import Calibration
from shared.keys import Stream, parse_key
from shared.stats import percentile
from shared.vocab import SafetyLevel, SafetyState
from shared.wire import decode_calibration, decode_frame, decode_joints, decode_robot_calibration

__all__ = ["SeparationTally", "evaluate_separation", "replay_separation"]

_STOP_STATES = (SafetyState.PASSING, SafetyState.OBSERVATION)


@dataclass
class SeparationTally:
    """Counts of one recording (or several, ``merge``)."""

    errors: list[float] = field(default_factory=list)  # monitor - truth (m)
    danger_frames: int = 0
    danger_hits: int = 0
    calm_frames: int = 0
    calm_stops: int = 0
    calm_slowed: int = 0
    frames: int = 0
    reasons: Counter = field(default_factory=Counter)

    def merge(self, other: SeparationTally) -> None:
        self.errors += other.errors
        self.danger_frames += other.danger_frames
        self.danger_hits += other.danger_hits
        self.calm_frames += other.calm_frames
        self.calm_stops += other.calm_stops
        self.calm_slowed += other.calm_slowed
        self.frames += other.frames
        self.reasons.update(other.reasons)

    def report(self) -> dict[str, Any]:
        def strict(r: dict[str, Any]) -> dict[str, Any]:
            if r["n"] == 0:
                return {**r, "rate": None, "ci95": [None, None]}
            return r

        signed = np.asarray(self.errors, dtype=np.float64)
        errors = np.abs(signed)
        return {
            "danger_recall": strict(rate(self.danger_hits, self.danger_frames)),
            "false_stop_rate": strict(rate(self.calm_stops, self.calm_frames)),
            "caution_rate": strict(rate(self.calm_slowed, self.calm_frames)),
            "distance_error_m": {
                "p50": percentile(errors, 0.50) if errors.size else None,
                "p95": percentile(errors, 0.95) if errors.size else None,
                "max": float(errors.max()) if errors.size else None,
                # the sign: below 0 the monitor saw the person nearer than they were (safe side)
                "signed_p05": percentile(signed, 0.05) if errors.size else None,
                "signed_p95": percentile(signed, 0.95) if errors.size else None,
                "safe_side": float((signed <= 0).mean()) if errors.size else None,
                "n": int(errors.size),
            },
            "frames": self.frames,
            "reasons": dict(sorted(self.reasons.items())),
        }


def replay_separation(
    path: Path,
    params: ProtectiveParams | None = None,
    *,
    robot_models: dict[str, Path] | None = None,
    on_frame: Callable[[Label, SeparationResult], None] | None = None,
) -> SeparationTally:
    """One recording through the monitor, scored frame by frame (module docstring);
    ``on_frame`` also sees each labelled frame with the cell's result after it."""
    params = params or ProtectiveParams()
    arms = ArmModels(robot_models)
    tally = SeparationTally()
    monitors: dict[str, SeparationMonitor] = {}
    calibrations: dict[tuple[str, str, str], Calibration] = {}
    pending: dict[tuple[str, int], Any] = {}  # (frame key, seq) -> the result after it

    def monitor(cell: str) -> SeparationMonitor:
        if cell not in monitors:
            monitors[cell] = SeparationMonitor(cell, params)
        return monitors[cell]

    with RecordingReader(path) as reader:
        for item in reader.items():
            if isinstance(item, WireMessage):
                key = parse_key(item.key)
                m = monitor(key.cell)
                if key.stream is Stream.JOINTS:
                    batch = decode_joints(item.data)
                    for k in range(len(batch.t)):
                        t = float(batch.t[k])
                        m.update_robot(key.node, t, batch.q[k], batch.dq[k])
                elif key.stream is Stream.CALIBRATION and "/robot/" in item.key:
                    robot = decode_robot_calibration(item.data)
                    arm = arms.get(robot.model)
                    m.set_robot(RobotPose(robot.robot_id, robot.world_from_robot_base_array(), arm))
                elif key.stream is Stream.CALIBRATION:
                    calibration = decode_calibration(item.data)
                    calibrations[(key.cell, key.node, calibration.id)] = calibration
                elif key.stream is Stream.FRAME:
                    frame = decode_frame(item.data)
                    calibration = calibrations.get((key.cell, key.node, frame.calibration_id or ""))
                    result = m.update_camera(key.node, frame.t, frame.t, frame.bodies, calibration)
                    pending[(item.key, frame.seq)] = result
                continue
            result = pending.pop((item.key, item.seq), None)
            if result is None:
                continue  # a telemetry batch's label
            _score(tally, item, result)
            if on_frame is not None:
                on_frame(item, result)
    return tally


def _score(tally: SeparationTally, label, result) -> None:
    tally.frames += 1
    tally.reasons[result.reason] += 1
    danger = result.level == SafetyLevel.DANGER
    if label.separation_m is not None and result.separation_m is not None:
        error = float(result.separation_m) - float(label.separation_m)
        if math.isfinite(error):
            tally.errors.append(error)
    if label.safety is SafetyState.DANGEROUS_OBSERVATION:
        tally.danger_frames += 1
        tally.danger_hits += int(danger)
    elif label.safety in _STOP_STATES:
        tally.calm_frames += 1
        tally.calm_stops += int(danger)
        tally.calm_slowed += int(result.level == SafetyLevel.CAUTION)


def evaluate_separation(
    paths: Sequence[Path],
    params: ProtectiveParams | None = None,
    *,
    robot_models: dict[str, Path] | None = None,
) -> dict[str, Any]:
    """Every recording of ``paths`` scored apart and in all: ``{"all": ..., "recordings":
    {name: ...}, "params": ...}`` (each a ``SeparationTally.report``)."""
    params = params or ProtectiveParams()
    total = SeparationTally()
    per: dict[str, Any] = {}
    for path in paths:
        tally = replay_separation(Path(path), params, robot_models=robot_models)
        per[Path(path).stem] = tally.report()
        total.merge(tally)
    return {"all": total.report(), "recordings": per, "params": dict(params.__dict__)}
