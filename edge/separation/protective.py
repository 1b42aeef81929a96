"""ISO/TS 15066 (5.5.4) protective separation distance and the speed scale it gives.

``S_p = v_h (T_r + T_s) + v_r T_r + S_s + C + Z_d + Z_r``

- ``v_h``: the human's speed toward the robot (the monitor: of the closest body point; whether
  the person approaches is judged by their torso, which does not gesture). ISO 13855's
  walking speed 1.6 m/s is a floor while the person approaches (``v_h_floor="approaching"``,
  the default and DESIGN.md's reading: the torso's speed toward the robot exceeds
  ``approach_deadband``, which keeps a standing person's velocity noise from toggling it;
  otherwise the measured value floored at 0). ``v_h_floor="always"`` applies it in every
  frame (``v_h = max(measured, 1.6)``), more conservative because a person standing still
  can start toward the robot within one frame and the smoothed measurement sees it only
  frames later; it stops the robot for anyone watching within about a metre, so a cell
  chooses it with its risk assessment (docs/separation.md has the measured trade-off).
- ``v_r``: the robot's speed toward the human at its closest point, floored at 0 (a robot
  moving away does not shrink the distance it needs).
- ``T_r``, ``T_s``, ``S_s``, ``C``, ``Z_d``, ``Z_r``: ``ProtectiveParams`` (defaults and their
  sources in docs/separation.md).

``speed_scale``: 1 at or beyond ``S_p + margin``, falling linearly to 0 at ``S_p``, 0 inside;
``level``: safe at 1, caution between, danger at 0.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from shared.vocab import SafetyLevel

__all__ = [
    "ProtectiveParams",
    "level_of",
    "protective_distance",
    "protective_distances",
    "speed_scale",
]


@dataclass(frozen=True)
class ProtectiveParams:
    """Parameters of ``S_p`` (m, s, m/s); docs/separation.md gives each default's source."""

    #: ISO 13855 walking speed (m/s), the floor of v_h.
    v_h_min: float = 1.6
    #: "always" (conservative: max(measured, v_h_min)) or "approaching" (module docstring).
    v_h_floor: str = "approaching"
    #: With "approaching": a measured speed toward the robot above this (m/s) is approaching
    #: (about twice the noise of a 5-frame slope of 1 cm joint jitter at 30 fps).
    approach_deadband: float = 0.2
    #: Edge reaction: capture to the guard's command at the robot (s); replace by a measured p99.
    t_r: float = 0.15
    #: Robot stopping time (s) and distance (m): conservative placeholders, not Franka's data.
    t_s: float = 0.3
    s_s: float = 0.15
    #: Intrusion distance (m): body parts the capsules do not model (fingers, held tools).
    c: float = 0.10
    #: Skeleton measurement uncertainty (m) of a tracked joint, and of an inferred joint or a
    #: reach sphere around a missing one.
    z_d: float = 0.05
    z_d_inferred: float = 0.15
    #: Robot position uncertainty (m): the world_from_base calibration and the capsule fit.
    z_r: float = 0.02
    #: The caution band beyond S_p (m) over which the speed scale falls from 1 to 0.
    margin: float = 0.3

    def __post_init__(self) -> None:
        names = (
            "v_h_min",
            "approach_deadband",
            "t_r",
            "t_s",
            "s_s",
            "c",
            "z_d",
            "z_d_inferred",
            "z_r",
            "margin",
        )
        for name in names:
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value >= 0):
                raise ValueError(f"ProtectiveParams.{name}: expected a finite number >= 0")
        if self.v_h_floor not in ("always", "approaching"):
            raise ValueError(
                f"ProtectiveParams.v_h_floor: 'always' or 'approaching', got {self.v_h_floor!r}"
            )
        if self.z_d_inferred < self.z_d:
            raise ValueError("ProtectiveParams.z_d_inferred must not be below z_d")

    def human_speed(self, measured: float | None, approach: float | None = None) -> float:
        """The ``v_h`` used in ``S_p`` for a measured speed toward the robot (None: unknown,
        taken as approaching). ``approach``: the speed that decides whether the person
        approaches (the monitor passes their torso's; default ``measured``)."""
        if measured is None or not math.isfinite(measured):
            return self.v_h_min
        if approach is None:
            approach = measured
        approaching = not math.isfinite(approach) or approach > self.approach_deadband
        if self.v_h_floor == "always" or approaching:
            return max(measured, self.v_h_min)
        return max(measured, 0.0)


def protective_distance(
    params: ProtectiveParams,
    v_h: float | None,
    v_r: float | None,
    z_d: float | None = None,
    approach: float | None = None,
) -> float:
    """``S_p`` (m) for the measured human speed toward the robot ``v_h`` (None: unknown), the
    robot's speed toward the human ``v_r`` (None: unknown, which is not allowed to pass as
    0: ValueError), the skeleton uncertainty ``z_d`` (default ``params.z_d``) and the speed
    that decides whether the person approaches (``human_speed``)."""
    if v_r is None or not math.isfinite(v_r):
        raise ValueError("protective_distance: the robot's speed must be known")
    p = params
    vh = p.human_speed(v_h, approach)
    vr = max(float(v_r), 0.0)
    zd = p.z_d if z_d is None else float(z_d)
    return vh * (p.t_r + p.t_s) + vr * p.t_r + p.s_s + p.c + zd + p.z_r


def protective_distances(
    params: ProtectiveParams,
    v_h: np.ndarray,
    v_r: np.ndarray,
    z_d: np.ndarray,
    approach: np.ndarray | None = None,
) -> np.ndarray:
    """``protective_distance`` over arrays (broadcast); NaN in ``v_h`` or ``approach`` is
    unknown (taken as approaching); ``v_r`` must be finite."""
    p = params
    v_h = np.asarray(v_h, dtype=np.float64)
    v_r = np.asarray(v_r, dtype=np.float64)
    if not np.isfinite(v_r).all():
        raise ValueError("protective_distances: the robot's speed must be known")
    known = np.isfinite(v_h)
    floored = np.maximum(np.where(known, v_h, p.v_h_min), p.v_h_min)
    if p.v_h_floor == "approaching":
        approach = v_h if approach is None else np.asarray(approach, dtype=np.float64)
        still = known & np.isfinite(approach) & (approach <= p.approach_deadband)
        floored = np.where(still, np.maximum(v_h, 0.0), floored)
    vr = np.maximum(v_r, 0.0)
    return floored * (p.t_r + p.t_s) + vr * p.t_r + p.s_s + p.c + np.asarray(z_d) + p.z_r


def speed_scale(separation: float, protective: float, margin: float) -> float:
    """1 at or beyond ``protective + margin``, linear to 0 at ``protective``, 0 inside."""
    if not separation > protective:
        return 0.0
    if margin <= 0.0 or separation >= protective + margin:
        return 1.0
    return (separation - protective) / margin


def level_of(scale: float) -> SafetyLevel:
    """safe at scale 1, danger at 0, caution between."""
    if scale >= 1.0:
        return SafetyLevel.SAFE
    if scale <= 0.0:
        return SafetyLevel.DANGER
    return SafetyLevel.CAUTION
