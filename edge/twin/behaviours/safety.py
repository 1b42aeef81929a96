"""P2's safety states, scripted so that the geometric definitions (``edge.twin.labels``) hold.

The behaviours put the person where a state's definition applies; the labels are still
computed frame by frame from the ground truth, never copied from the script:

- ``Passing``: walk across the front of the cell, sideways to the robot, far from its reach;
- ``Observation``: stand 0.5-1.2 m from the reach envelope facing the robot and watch it;
- ``DangerousObservation``: come close and lean in, head near the links, robot at full speed;
- ``Interaction``: the robot slows and holds a toolbox out; the person takes it (hand at the
  end effector);
- ``Leave``, ``CameraFault``, ``Occlusion``: the ``fail`` causes (nobody in view; a black,
  frozen or saturated camera; a panel in front of a camera).
"""

from __future__ import annotations

import math

import numpy as np

from edge.twin.behaviours.assembly import facing_robot
from edge.twin.behaviours.base import Behaviour, Ctx, smooth
from edge.twin.cameras import CameraFault
from edge.twin.scene import ROBOT_BASE, Layout

__all__ = ["SAFETY", "CameraFaultBehaviour", "Leave", "Occlusion"]


def _around_robot(rng: np.random.Generator, radius: tuple[float, float]) -> tuple[float, float]:
    """A point on the operator's side at a distance in ``radius`` from the robot's base."""
    angle = -math.pi / 2 + rng.uniform(-0.7, 0.7)
    r = rng.uniform(*radius)
    return ROBOT_BASE[0] + r * math.cos(angle), ROBOT_BASE[1] + r * math.sin(angle)


class Passing(Behaviour):
    robot_program = "pick_and_place"

    def __init__(self, ctx: Ctx, start: np.ndarray, rng: np.random.Generator) -> None:
        super().__init__(ctx, start, rng)
        y = rng.uniform(-2.7, -2.3)  # in front of the benches, in the cameras' view
        x0, _, _ = self.end_root()
        left_to_right = x0 < 0
        a, b = (-2.2, 2.2) if left_to_right else (2.2, -2.2)
        self.add_walk((a, y + rng.normal(0, 0.1), 0.0 if left_to_right else math.pi))
        self.add_walk((b, y, 0.0 if left_to_right else math.pi), speed=rng.uniform(1.0, 1.5))


class Observation(Behaviour):
    robot_program = "pick_and_place"

    def __init__(self, ctx: Ctx, start: np.ndarray, rng: np.random.Generator) -> None:
        super().__init__(ctx, start, rng)
        root = facing_robot(*_around_robot(rng, (1.45, 1.95)))
        self.add_walk(root)
        crossed = rng.random() < 0.5
        arms = {
            "shoulder_left_flex": 0.5,
            "shoulder_right_flex": 0.5,
            "elbow_left": 1.9,
            "elbow_right": 1.9,
            "shoulder_left_rotate": 0.6,
            "shoulder_right_rotate": 0.6,
        }
        arms = arms if crossed else {}
        self.add(rng.uniform(2.5, 5.0), lambda tau: self.stand(root, **arms, **self.sway(tau)))


class DangerousObservation(Behaviour):
    robot_program = "pick_and_place"

    def __init__(self, ctx: Ctx, start: np.ndarray, rng: np.random.Generator) -> None:
        super().__init__(ctx, start, rng)
        root = facing_robot(*_around_robot(rng, (0.95, 1.1)))
        self.add_walk(root)
        lean = rng.uniform(0.35, 0.6)
        down = rng.uniform(0.6, 1.0)

        def pose(tau: float) -> np.ndarray:
            w = smooth(tau / down)
            return self.stand(
                root,
                lumbar_flex=lean * w,
                thorax_flex=0.15 * w,
                neck_flex=-0.3 * w,
                **self.sway(tau),
            )

        self.add(rng.uniform(2.5, 4.5), pose)


class Interaction(Behaviour):
    robot_program = "handover"
    robot_slow = True

    def __init__(self, ctx: Ctx, start: np.ndarray, rng: np.random.Generator) -> None:
        super().__init__(ctx, start, rng)
        x, y, yaw = Layout.HANDOVER_SPOT
        root = (x + rng.normal(0, 0.1), y + rng.normal(0, 0.05), yaw)
        self.add_walk(root)
        self.add(rng.uniform(0.5, 1.5), lambda tau: self.stand(root, **self.sway(tau)))
        side = ctx.subject.dominant
        offset = rng.uniform(0.04, 0.09)
        reach_s, hold_s = rng.uniform(0.6, 1.0), rng.uniform(1.0, 2.5)
        world = ctx.world

        def pose(tau: float) -> np.ndarray:
            tcp = world.geometry().tcp
            towards = np.array([root[0], root[1], tcp[2]]) - tcp
            grip = tcp + offset * towards / max(float(np.linalg.norm(towards)), 1e-6)
            w = smooth(tau / reach_s) * (1 - smooth((tau - reach_s - hold_s) / reach_s))
            q = self.stand(root, lumbar_flex=0.1 * w)
            rest = self.at(root, 0.15, -0.2 if side == "right" else 0.2, 0.9)
            return self.reach(q, side, rest + (grip - rest) * w)

        self.add(2 * reach_s + hold_s, pose)


def _working(b: Behaviour, spot, tau: float) -> np.ndarray:
    return b.stand(spot, lumbar_flex=0.2, neck_flex=0.4, **b.sway(tau))


class Leave(Behaviour):
    """Walk out of the cell, stay away (nobody in view), come back."""

    robot_program = "pick_and_place"

    def __init__(self, ctx: Ctx, start: np.ndarray, rng: np.random.Generator) -> None:
        super().__init__(ctx, start, rng)
        exit_ = (float(rng.choice([-3.6, 3.6])), -4.6, -math.pi / 2)
        self.add_walk(exit_)
        self.away_from = self.duration
        self.away_for = rng.uniform(1.5, 3.0)
        self.add(self.away_for, lambda tau: self.stand(exit_))
        self.add_walk(Layout.WORK_SPOT)

    def hidden_at(self, t: float) -> bool:
        return self.away_from <= t < self.away_from + self.away_for


class _AtTheBench(Behaviour):
    """The operator walks to the work bench and works there for 2-4 s while something goes
    wrong with one of ``cameras`` cameras (``trouble``)."""

    def __init__(self, ctx: Ctx, start: np.ndarray, rng: np.random.Generator, cameras: int = 1):
        super().__init__(ctx, start, rng)
        spot = Layout.WORK_SPOT
        self.add_walk(spot)
        self.trouble(rng, int(rng.integers(max(cameras, 1))))
        self.add(rng.uniform(2.0, 4.0), lambda tau: _working(self, spot, tau))

    def trouble(self, rng: np.random.Generator, camera: int) -> None:
        raise NotImplementedError


class CameraFaultBehaviour(_AtTheBench):
    """A camera fails: black, frozen or saturated."""

    robot_program = "pick_and_place"

    def trouble(self, rng: np.random.Generator, camera: int) -> None:
        kind = list(CameraFault)[int(rng.integers(len(CameraFault)))]
        self.fault = (camera, kind.value)


class Occlusion(_AtTheBench):
    """A panel stands in front of one camera (heavy occlusion)."""

    robot_program = "pick_and_place"

    def trouble(self, rng: np.random.Generator, camera: int) -> None:
        self.occlude = camera


#: The safety behaviours the scenarios draw from (the fail causes last).
SAFETY: tuple[type[Behaviour], ...] = (
    Passing,
    Observation,
    DangerousObservation,
    Interaction,
    Leave,
    CameraFaultBehaviour,
    Occlusion,
)
