"""P1's five assembly actions (A1..A5), as an operator at the cell's benches performs them.

- ``part_picking``: walk to the part shelf, reach into one of its bins (bending for the low
  one), take the part;
- ``bracket_fixing``: at the work bench, both hands on the bracket, the dominant one turning a
  screwdriver;
- ``robot_guiding``: face the robot, dominant arm raised, forearm beckoning it closer;
- ``robot_leaving``: face the robot, dominant palm out, waving it away;
- ``station_changing``: walk to the other station.

Each lasts about 2-5 s (P1 IV.A.2) at the subject's speed; the robot runs the program that
fits (hand-over while guided, tool storage when sent away, pick-and-place otherwise).
"""

from __future__ import annotations

import math

import numpy as np

from edge.twin.behaviours.base import Behaviour, Ctx, Root
from edge.twin.scene import ROBOT_BASE, Layout
from shared.vocab import Action

__all__ = ["ASSEMBLY", "facing_robot"]


def facing_robot(x: float, y: float) -> Root:
    """Standing at (x, y), facing the robot's base."""
    return x, y, math.atan2(ROBOT_BASE[1] - y, ROBOT_BASE[0] - x)


class PartPicking(Behaviour):
    action = Action.PART_PICKING.value
    robot_program = "pick_and_place"

    def __init__(self, ctx: Ctx, start: np.ndarray, rng: np.random.Generator) -> None:
        super().__init__(ctx, start, rng)
        spot = Layout.SHELF_SPOT
        self.add_walk(spot)
        level = int(rng.integers(3))
        bin_y = Layout.SHELF[1] - 0.33 + 0.33 * int(rng.integers(3))
        z = (0.5, 0.95, 1.4)[level] + 0.1
        low = level == 0
        target = np.array([Layout.SHELF[0] + 0.12, bin_y, z])
        side = ctx.subject.dominant
        reach_s, take_s = rng.uniform(0.6, 1.0) / self.speed, rng.uniform(0.4, 0.9)

        def pose(tau: float) -> np.ndarray:
            bend = min(tau / reach_s, 1.0)
            back = max(0.0, (tau - reach_s - take_s) / 0.4)
            w = bend * (1 - min(back, 1.0))
            q = self.stand(
                spot,
                lumbar_flex=(0.6 if low else 0.15) * w,
                knee_left=0.5 * w * low,
                knee_right=0.5 * w * low,
                hip_left_flex=0.5 * w * low,
                hip_right_flex=0.5 * w * low,
                neck_flex=0.3 * w,
            )
            q[self.index["root_z"]] = -0.12 * w * low
            rest = self.at(spot, 0.25, -0.2 if side == "right" else 0.2, 0.95)
            return self.reach(q, side, rest + (target - rest) * w)

        self.add(reach_s + take_s + 0.4, pose)


class BracketFixing(Behaviour):
    action = Action.BRACKET_FIXING.value
    robot_program = "pick_and_place"

    def __init__(self, ctx: Ctx, start: np.ndarray, rng: np.random.Generator) -> None:
        super().__init__(ctx, start, rng)
        spot = Layout.WORK_SPOT
        self.add_walk(spot)
        side, other = ctx.subject.dominant, ctx.subject.other
        sign = 1.0 if side == "left" else -1.0
        rate = rng.uniform(1.5, 3.0) * self.speed
        radius = rng.uniform(0.015, 0.035)
        bracket = np.array([Layout.WORK_BENCH[0], Layout.WORK_BENCH[1] - 0.12, 0.97])

        def pose(tau: float) -> np.ndarray:
            q = self.stand(spot, lumbar_flex=0.25, neck_flex=0.45, **self.sway(tau))
            angle = 2 * math.pi * rate * tau
            turn = np.array([radius * math.cos(angle), 0.0, radius * math.sin(angle)])
            q = self.reach(q, side, bracket + np.array([0.08 * -sign, 0, 0.02]) + turn)
            return self.reach(q, other, bracket + np.array([0.1 * sign, 0.0, 0.0]))

        self.add(rng.uniform(2.0, 4.0), pose)


class _Gesture(Behaviour):
    """Turn to face the robot where one stands and gesture with the dominant arm: ``arm``
    gives its joint angles at phase ``w`` (0..1) of a periodic motion of ``rates`` Hz."""

    rates: tuple[float, float] = (1.0, 1.5)

    def __init__(self, ctx: Ctx, start: np.ndarray, rng: np.random.Generator) -> None:
        super().__init__(ctx, start, rng)
        x, y, _ = self.end_root()
        root = facing_robot(x, y)
        self.add_walk(root)
        side = ctx.subject.dominant
        rate = rng.uniform(*self.rates) * self.speed

        def pose(tau: float) -> np.ndarray:
            w = 0.5 + 0.5 * math.sin(2 * math.pi * rate * tau)
            angles = {f"{joint.format(side)}": v for joint, v in self.arm(w).items()}
            return self.stand(root, **angles, **self.sway(tau))

        self.add(rng.uniform(2.0, 4.0), pose)

    def arm(self, w: float) -> dict[str, float]:
        raise NotImplementedError


class RobotGuiding(_Gesture):
    """Dominant arm raised, forearm beckoning the robot closer."""

    action = Action.ROBOT_GUIDING.value
    robot_program = "handover"
    rates = (0.9, 1.6)

    def arm(self, w: float) -> dict[str, float]:
        return {
            "shoulder_{}_flex": 1.25,
            "shoulder_{}_abduct": 0.15,
            "elbow_{}": 0.35 + 1.1 * w,
            "wrist_{}_flex": 0.3 * w,
        }


class RobotLeaving(_Gesture):
    """Dominant palm out, waving the robot away."""

    action = Action.ROBOT_LEAVING.value
    robot_program = "tool_storage"
    rates = (1.0, 1.8)

    def arm(self, w: float) -> dict[str, float]:
        return {
            "shoulder_{}_flex": 0.9 + 0.35 * w,
            "shoulder_{}_abduct": 0.25 * w,
            "elbow_{}": 1.2 - 0.9 * w,
            "wrist_{}_flex": -0.9,
        }


class StationChanging(Behaviour):
    action = Action.STATION_CHANGING.value
    robot_program = "pick_and_place"

    def __init__(self, ctx: Ctx, start: np.ndarray, rng: np.random.Generator) -> None:
        super().__init__(ctx, start, rng)
        x, y, _ = self.end_root()
        here_work = math.hypot(x - Layout.WORK_SPOT[0], y - Layout.WORK_SPOT[1])
        here_station = math.hypot(x - Layout.STATION_SPOT[0], y - Layout.STATION_SPOT[1])
        target = Layout.STATION_SPOT if here_work <= here_station else Layout.WORK_SPOT
        self.add_walk(target)
        self.add(rng.uniform(0.2, 0.6), lambda tau: self.stand(target, **self.sway(tau)))


#: P1's actions in vocabulary order (A1..A5).
ASSEMBLY: dict[Action, type[Behaviour]] = {
    Action.PART_PICKING: PartPicking,
    Action.BRACKET_FIXING: BracketFixing,
    Action.ROBOT_GUIDING: RobotGuiding,
    Action.ROBOT_LEAVING: RobotLeaving,
    Action.STATION_CHANGING: StationChanging,
}
