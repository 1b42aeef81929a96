"""The NTU-like daily actions (``shared.vocab.DailyAction``): the transfer-learning source.

Performed in the open area in front of the stool (``Layout.DAILY_SPOT``), 2-5 s each at the
subject's speed and with the dominant hand where one hand acts. ``sit_down`` ends seated on
the stool and ``stand_up`` starts there (the scenario keeps them in that order).
"""

from __future__ import annotations

import math

import numpy as np

from edge.twin.behaviours.base import Behaviour, Ctx, Root, smooth
from edge.twin.scene import Layout
from shared.skeleton import Joint
from shared.vocab import DailyAction

__all__ = ["DAILY", "SEATED"]

#: Joint angles of sitting on the stool (hips and knees at right angles, pelvis lowered).
SEATED = {
    "hip_left_flex": 1.45,
    "hip_right_flex": 1.45,
    "knee_left": 1.45,
    "knee_right": 1.45,
    "lumbar_flex": 0.1,
}


class _Daily(Behaviour):
    robot_program = "pick_and_place"

    def __init__(self, ctx: Ctx, start: np.ndarray, rng: np.random.Generator) -> None:
        super().__init__(ctx, start, rng)
        x, y, yaw = Layout.DAILY_SPOT
        self.spot: Root = (
            x + rng.normal(0, 0.15),
            y + rng.normal(0, 0.1),
            yaw + rng.normal(0, 0.3),
        )
        if not isinstance(self, StandUp):
            self.add_walk(self.spot)
        self.side, self.other = ctx.subject.dominant, ctx.subject.other
        self.sign = 1.0 if self.side == "left" else -1.0
        self.build(rng)

    def build(self, rng: np.random.Generator) -> None:
        raise NotImplementedError

    def rise_hold_fall(self, rng, make) -> None:
        """A hand or body motion that rises, holds and returns: ``make(q, w, tau)``."""
        up, hold = rng.uniform(0.5, 0.9) / self.speed, rng.uniform(0.8, 2.2)

        def pose(tau: float) -> np.ndarray:
            w = smooth(tau / up) * (1 - smooth((tau - up - hold) / up))
            return make(self.stand(self.spot, **self.sway(tau)), w, tau)

        self.add(2 * up + hold, pose)

    def head_point(self, q: np.ndarray, forward: float, left: float, down: float) -> np.ndarray:
        self.person.set(q)
        head = self.person.joints()[Joint.HEAD]
        return self.at((head[0], head[1], self.spot[2]), forward, left, head[2] - down)

    def hand_rest(self, side: str) -> np.ndarray:
        return self.at(self.spot, 0.1, 0.22 if side == "left" else -0.22, 0.85)


class Drink(_Daily):
    action = DailyAction.DRINK.value

    def build(self, rng):
        def make(q, w, tau):
            mouth = self.head_point(q, 0.1, 0.0, 0.07)
            rest = self.hand_rest(self.side)
            q[self.index["neck_flex"]] = -0.25 * w
            return self.reach(q, self.side, rest + (mouth - rest) * w)

        self.rise_hold_fall(rng, make)


class Wave(_Daily):
    action = DailyAction.WAVE.value

    def build(self, rng):
        rate = rng.uniform(1.5, 2.5)

        def make(q, w, tau):
            s = self.side
            q[self.index[f"shoulder_{s}_abduct"]] = 1.4 * w
            q[self.index[f"shoulder_{s}_flex"]] = 0.4 * w
            q[self.index[f"elbow_{s}"]] = (1.0 + 0.45 * math.sin(2 * math.pi * rate * tau)) * w
            return q

        self.rise_hold_fall(rng, make)


class Point(_Daily):
    action = DailyAction.POINT.value

    def build(self, rng):
        aim = rng.uniform(-0.6, 0.6)

        def make(q, w, tau):
            s = self.side
            q[self.index[f"shoulder_{s}_flex"]] = 1.45 * w
            q[self.index[f"shoulder_{s}_abduct"]] = self.sign * aim * w
            q[self.index[f"elbow_{s}"]] = 0.1
            q[self.index["neck_twist"]] = self.sign * aim * 0.6 * w
            return q

        self.rise_hold_fall(rng, make)


class SitDown(_Daily):
    action = DailyAction.SIT_DOWN.value

    def build(self, rng):
        self.spot = (Layout.STOOL[0], Layout.STOOL[1] + 0.35, math.pi / 2)
        self.phases.clear()
        self.add_walk(self.spot)
        down = rng.uniform(1.0, 1.6) / self.speed

        def pose(tau: float) -> np.ndarray:
            w = smooth(tau / down)
            q = self.stand(self.spot, **{k: v * w for k, v in SEATED.items()})
            q[self.index["root_y"]] -= 0.3 * w  # back onto the stool
            q[self.index["root_z"]] = self._drop() * w
            q[self.index["lumbar_flex"]] += 0.35 * math.sin(math.pi * w)  # lean to sit
            return q

        self.add(down + rng.uniform(0.4, 1.0), pose)

    def _drop(self) -> float:
        return Layout.STOOL[2] + 0.08 - self.person.base_height


class StandUp(SitDown):
    action = DailyAction.STAND_UP.value

    def build(self, rng):
        self.spot = (Layout.STOOL[0], Layout.STOOL[1] + 0.35, math.pi / 2)
        up = rng.uniform(1.0, 1.6) / self.speed

        def pose(tau: float) -> np.ndarray:
            w = 1 - smooth(tau / up)
            q = self.stand(self.spot, **{k: v * w for k, v in SEATED.items()})
            q[self.index["root_y"]] -= 0.3 * w
            q[self.index["root_z"]] = self._drop() * w
            q[self.index["lumbar_flex"]] += 0.45 * math.sin(math.pi * w)
            return q

        self.add(up + rng.uniform(0.4, 1.0), pose)


class Walk(_Daily):
    action = DailyAction.WALK.value

    def build(self, rng):
        angle = rng.uniform(0, 2 * math.pi)
        distance = rng.uniform(1.5, 2.5)
        x = float(np.clip(self.spot[0] + distance * math.cos(angle), -2.5, 2.5))
        y = float(np.clip(self.spot[1] + distance * math.sin(angle), -3.6, -2.2))
        self.phases.clear()
        self.add_walk((x, y, angle))


class Clap(_Daily):
    action = DailyAction.CLAP.value

    def build(self, rng):
        rate = rng.uniform(1.8, 3.0)

        def make(q, w, tau):
            gap = 0.04 + 0.12 * (0.5 + 0.5 * math.cos(2 * math.pi * rate * tau))
            for side, sign in (("left", 1.0), ("right", -1.0)):
                rest = self.hand_rest(side)
                clap = self.at(
                    self.spot, 0.3, sign * gap / 2, 1.15 * self.ctx.subject.height / 1.75
                )
                q = self.reach(q, side, rest + (clap - rest) * w)
            return q

        self.rise_hold_fall(rng, make)


class PickUp(_Daily):
    action = DailyAction.PICK_UP.value

    def build(self, rng):
        def make(q, w, tau):
            q[self.index["lumbar_flex"]] = 0.85 * w
            for j in ("knee_left", "knee_right", "hip_left_flex", "hip_right_flex"):
                q[self.index[j]] = 0.7 * w
            q[self.index["root_z"]] = -0.15 * w
            rest = self.hand_rest(self.side)
            floor = self.at(self.spot, 0.45, 0.15 * self.sign, 0.12)
            return self.reach(q, self.side, rest + (floor - rest) * w)

        self.rise_hold_fall(rng, make)


class PhoneCall(_Daily):
    action = DailyAction.PHONE_CALL.value

    def build(self, rng):
        def make(q, w, tau):
            ear = self.head_point(q, 0.0, 0.1 * self.sign, 0.0)
            rest = self.hand_rest(self.side)
            q[self.index["neck_bend"]] = 0.15 * self.sign * w
            return self.reach(q, self.side, rest + (ear - rest) * w)

        self.rise_hold_fall(rng, make)


class CheckWatch(_Daily):
    action = DailyAction.CHECK_WATCH.value

    def build(self, rng):
        def make(q, w, tau):
            watch = self.at(self.spot, 0.3, 0.0, 1.12 * self.ctx.subject.height / 1.75)
            rest = self.hand_rest(self.other)
            q[self.index["neck_flex"]] = 0.5 * w
            return self.reach(q, self.other, rest + (watch - rest) * w)

        self.rise_hold_fall(rng, make)


class Bow(_Daily):
    action = DailyAction.BOW.value

    def build(self, rng):
        depth = rng.uniform(0.5, 0.9)

        def make(q, w, tau):
            q[self.index["lumbar_flex"]] = depth * w
            q[self.index["thorax_flex"]] = 0.2 * w
            q[self.index["neck_flex"]] = 0.2 * w
            return q

        self.rise_hold_fall(rng, make)


class CrossHands(_Daily):
    action = DailyAction.CROSS_HANDS.value

    def build(self, rng):
        def make(q, w, tau):
            h = 1.2 * self.ctx.subject.height / 1.75
            for side, sign in (("left", 1.0), ("right", -1.0)):
                rest = self.hand_rest(side)
                crossed = self.at(self.spot, 0.3 - 0.03 * sign, -0.1 * sign, h)
                q = self.reach(q, side, rest + (crossed - rest) * w)
            return q

        self.rise_hold_fall(rng, make)


#: Daily actions in vocabulary order.
DAILY: dict[DailyAction, type[Behaviour]] = {
    DailyAction.DRINK: Drink,
    DailyAction.WAVE: Wave,
    DailyAction.POINT: Point,
    DailyAction.SIT_DOWN: SitDown,
    DailyAction.STAND_UP: StandUp,
    DailyAction.WALK: Walk,
    DailyAction.CLAP: Clap,
    DailyAction.PICK_UP: PickUp,
    DailyAction.PHONE_CALL: PhoneCall,
    DailyAction.CHECK_WATCH: CheckWatch,
    DailyAction.BOW: Bow,
    DailyAction.CROSS_HANDS: CrossHands,
}
