"""What every scripted behaviour is made of: phases of posture over time, walking, hand IK,
smooth transitions.

A ``Behaviour`` is a list of phases, each ``(seconds, pose(tau) -> qpos)``; ``qpos(t)`` plays
them in order and blends the first ``BLEND_S`` of every phase from where the previous one
ended (the first phase from the previous behaviour's last pose), so transitions are smooth.
A behaviour also says what it is (``action`` label, whether contacts it makes are
``intentional``), what it asks of the robot (``robot_program``, ``robot_slow``) and of the
cameras (``fault``, ``occlude``, ``hidden_at``). Durations and shapes are drawn from the
generator it is given; speeds scale with the subject's ``speed``.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from edge.twin.human import HumanModel, Subject

__all__ = ["BLEND_S", "Behaviour", "Ctx", "Root", "smooth"]

BLEND_S = 0.35
WALK_MPS = 1.2
TURN_RAD_S = 2.5
Root = tuple[float, float, float]  # x, y, yaw
Pose = Callable[[float], np.ndarray]


def smooth(x: float) -> float:
    """Smoothstep of ``x`` clipped to [0, 1]."""
    x = min(max(x, 0.0), 1.0)
    return x * x * (3.0 - 2.0 * x)


def wrap(angle: float) -> float:
    return (angle + math.pi) % (2 * math.pi) - math.pi


@dataclass
class Ctx:
    """What behaviours may look at: the person's model, the subject, the world (the robot's
    links and TCP for contact and hand-over targets)."""

    person: HumanModel
    subject: Subject
    world: object  # edge.twin.world.World (not imported: behaviours need only its methods)


class Behaviour:
    """A scripted behaviour; subclasses add phases in ``__init__`` (see the module doc)."""

    action: str | None = None
    intentional: bool = False
    robot_program: str | None = None
    robot_slow: bool = False
    #: (camera index or None for every camera, CameraFault value) while the behaviour runs.
    fault: tuple[int | None, str] | None = None
    #: A camera index whose view a panel blocks while the behaviour runs (heavy occlusion).
    occlude: int | None = None

    def __init__(self, ctx: Ctx, start: np.ndarray, rng: np.random.Generator) -> None:
        self.ctx = ctx
        self.rng = rng
        self.start = np.array(start, dtype=np.float64)
        self.person = ctx.person
        self.index = ctx.person.index
        self.speed = ctx.subject.speed
        self.phases: list[tuple[float, Pose]] = []
        self._last: dict[int, np.ndarray] = {}
        self._arms: dict[str, np.ndarray] = {}

    # --- building ---------------------------------------------------------------------------

    @property
    def duration(self) -> float:
        return sum(d for d, _ in self.phases)

    def add(self, seconds: float, pose: Pose) -> None:
        self.phases.append((max(seconds, 1e-3), pose))

    def root_of(self, qpos: np.ndarray) -> Root:
        i = self.index
        return qpos[i["root_x"]], qpos[i["root_y"]], qpos[i["root_yaw"]]

    def end_root(self) -> Root:
        """Where the person stands when the phases added so far end."""
        if not self.phases:
            return self.root_of(self.start)
        seconds, pose = self.phases[-1]
        return self.root_of(pose(seconds))

    def posture(self, root: Root, z: float = 0.0, **angles: float) -> np.ndarray:
        """A full pose: the rest posture, ``root`` (x, y, yaw), pelvis offset ``z``, and the
        named joint angles (``shoulder_right_flex=1.2``...)."""
        q = self.person.rest()
        i = self.index
        q[i["root_x"]], q[i["root_y"]], q[i["root_yaw"]] = root
        q[i["root_z"]] = z
        for name, value in angles.items():
            q[i[name]] = value
        return q

    def reach(self, q: np.ndarray, side: str, target, point: str = "hand") -> np.ndarray:
        """``q`` with the ``side`` hand (or its ``"tip"``) on world point ``target`` (IK,
        warm-started from this behaviour's last solution)."""
        arm = [self.index[f"shoulder_{side}_{n}"] for n in ("flex", "abduct", "rotate")]
        arm.append(self.index[f"elbow_{side}"])
        if side in self._arms:
            q[arm] = self._arms[side]
        q = self.person.solve_hand(q, side, target, point=point)
        self._arms[side] = q[arm].copy()
        return q

    def at(self, root: Root, forward: float, left: float, up: float) -> np.ndarray:
        """A world point ``forward``/``left``/``up`` (m) of a person standing at ``root``."""
        x, y, yaw = root
        c, s = math.cos(yaw), math.sin(yaw)
        return np.array([x + forward * c - left * s, y + forward * s + left * c, up])

    def add_walk(self, to: Root, speed: float = WALK_MPS) -> None:
        """Turn toward ``to``, walk there with a gait, turn to its heading (skipped if near)."""
        x0, y0, yaw0 = self.end_root()
        x1, y1, yaw1 = to
        distance = math.hypot(x1 - x0, y1 - y0)
        H = self.ctx.subject.height
        if distance > 0.15:
            heading = math.atan2(y1 - y0, x1 - x0)
            self._add_turn((x0, y0), yaw0, heading)
            v = speed * self.speed
            stride = 0.8 * H  # one gait cycle (two steps)
            seconds = distance / v

            def walk(tau: float, heading=heading) -> np.ndarray:
                s = min(tau / seconds, 1.0)
                along = distance * s
                phase = 2 * math.pi * along / stride
                root = (x0 + (x1 - x0) * s, y0 + (y1 - y0) * s, heading)
                return self.gait(root, phase)

            self.add(seconds, walk)
            yaw0 = heading
            x0, y0 = x1, y1
        self._add_turn((x1, y1), yaw0, yaw1)

    def _add_turn(self, xy: tuple[float, float], yaw0: float, yaw1: float) -> None:
        delta = wrap(yaw1 - yaw0)
        if abs(delta) < 0.05:
            return
        seconds = abs(delta) / (TURN_RAD_S * self.speed) + 0.1

        def turn(tau: float) -> np.ndarray:
            yaw = yaw0 + delta * smooth(tau / seconds)
            return self.gait((xy[0], xy[1], yaw), 2 * math.pi * tau / 1.0, amplitude=0.3)

        self.add(seconds, turn)

    def gait(self, root: Root, phase: float, amplitude: float = 1.0) -> np.ndarray:
        """A walking posture at gait ``phase`` (rad): legs, counter-swinging arms, a bob."""
        a = amplitude
        s = math.sin(phase)
        return self.posture(
            root,
            z=-0.015 * a * abs(math.cos(phase)),
            hip_left_flex=0.35 * a * s,
            hip_right_flex=-0.35 * a * s,
            knee_left=0.55 * a * max(0.0, -math.sin(phase + 0.6)) + 0.05,
            knee_right=0.55 * a * max(0.0, math.sin(phase + 0.6)) + 0.05,
            shoulder_left_flex=-0.3 * a * s,
            shoulder_right_flex=0.3 * a * s,
            elbow_left=0.25,
            elbow_right=0.25,
            shoulder_left_abduct=0.08,
            shoulder_right_abduct=0.08,
        )

    def stand(self, root: Root, **angles: float) -> np.ndarray:
        base = {
            "shoulder_left_abduct": 0.08,
            "shoulder_right_abduct": 0.08,
            "elbow_left": 0.15,
            "elbow_right": 0.15,
        }
        base.update(angles)
        return self.posture(root, **base)

    def sway(self, tau: float) -> dict[str, float]:
        """A standing person's small idle motion (so 'still' is not frozen)."""
        return {"lumbar_bend": 0.02 * math.sin(0.9 * tau), "neck_twist": 0.08 * math.sin(0.5 * tau)}

    # --- playing ----------------------------------------------------------------------------

    def hidden_at(self, t: float) -> bool:
        """Whether the person is out of the cell ``t`` seconds in (nobody in any view)."""
        return False

    def qpos(self, t: float) -> np.ndarray:
        """The person's pose ``t`` seconds into the behaviour (clamped to its end)."""
        elapsed = 0.0
        for k, (seconds, pose) in enumerate(self.phases):
            if t < elapsed + seconds or k == len(self.phases) - 1:
                tau = min(max(t - elapsed, 0.0), seconds)
                q = pose(tau)
                if tau < BLEND_S:
                    # from what the previous phase last showed (poses may follow the robot)
                    previous = self._last.get(k - 1, self.start)
                    q = _blend(previous, q, smooth(tau / BLEND_S), self.index["root_yaw"])
                self._last[k] = q
                return q
            elapsed += seconds
        return self.start.copy()


def _blend(a: np.ndarray, b: np.ndarray, w: float, yaw_index: int) -> np.ndarray:
    out = a + (b - a) * w
    out[yaw_index] = a[yaw_index] + wrap(b[yaw_index] - a[yaw_index]) * w
    return out
