"""``hrc sim robot-calibration FILE``: a real cell's robot calibration, put on zenoh every
second (``hrc/{cell}/robot/{robot}/calibration``), as the cameras' calibrations are, so an
edge that starts late still places the arm. The file is a ``RobotCalibration`` (JSON, or
YAML with pyyaml): ``robot_id``, ``model``, ``world_from_robot_base``, ``calibration_id``.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Iterator
from pathlib import Path

from edge.errors import SourceError
from edge.sources.publish import Scheduled
from shared.calibration import RobotCalibration, load_robot_calibration
from shared.errors import KeyExprError
from shared.keys import robot_calibration_key

__all__ = ["RobotCalibrationSource"]


class RobotCalibrationSource:
    """A ``Source`` that schedules one calibration every ``every_s`` seconds, endlessly (or
    ``times`` times)."""

    period = math.inf

    def __init__(
        self,
        calibration: RobotCalibration | str | Path,
        *,
        cell: str,
        robot: str | None = None,
        every_s: float = 1.0,
        times: int | None = None,
    ) -> None:
        if not isinstance(calibration, RobotCalibration):
            try:
                calibration = load_robot_calibration(calibration)
            except ValueError as exc:
                raise SourceError(str(exc)) from None
        if robot is not None and robot != calibration.robot_id:
            raise SourceError(
                f"--robot {robot!r}, but the file's robot_id is {calibration.robot_id!r}"
            )
        if not (math.isfinite(every_s) and every_s > 0):
            raise SourceError(f"every: expected seconds > 0, got {every_s}")
        try:
            self.key = robot_calibration_key(cell, calibration.robot_id)
        except KeyExprError as exc:
            raise SourceError(str(exc)) from None
        self.calibration = calibration
        self.every_s = every_s
        self.times = times

    def keys(self) -> list[str]:
        return [self.key]

    def schedule(self) -> Iterator[Scheduled]:
        counter = itertools.count() if self.times is None else range(self.times)
        for k in counter:
            yield Scheduled(k * self.every_s, self.key, self.calibration)
