"""Physical contacts with links 5 and 6 (P2's contact types), and the near misses that give
contact-free windows from the same motions.

The person's hand is placed by the script; the force comes from MuJoCo's contact dynamics
between the hand's geoms and the link, and the robot's joint signals are its controller's
real response. Two kinds (DESIGN.md section 11):

- ``Push`` (intentional): the robot is slowed and holds still or moves slowly; the hand
  reaches toward the link, feels for its surface and presses it with a force the person
  regulates (an admittance loop on the measured contact force) along a
  profile rising over 0.3-1.5 s to a peak from a light touch (1.5 N) to a firm push (25 N),
  holds, and lets go;
- ``Hit`` (incidental): the robot moves at programmed speed; the hand rests where the
  link's path will pass (predicted from the program), overlapping the link's swept volume by
  3-40 mm (a graze to a solid hit); on contact the person pulls back after a reflex delay of
  40-90 ms, so the force is a short peak.

``miss=True`` runs the same motion stopping 3-10 cm short of the link (no contact).
"""

from __future__ import annotations

import math

import numpy as np

from edge.twin.behaviours.assembly import facing_robot
from edge.twin.behaviours.base import Behaviour, Ctx, smooth
from edge.twin.labels import CONTACT_MIN_N
from edge.twin.scene import ROBOT_BASE
from shared.skeleton import Joint

__all__ = ["CONTACT", "Hit", "Push"]

_HAND = 0.012  # m: half the hand's thickness (its box geom)
_PRECONTACT = 0.1  # m: fingertips to the link's surface before moving in to touch
#: Points of links 5 and 6 the hand goes for, in the link's frame (on the capsule axis).
_TARGETS = {5: np.array([0.0, 0.015, -0.22]), 6: np.array([0.07, 0.0, 0.0])}
_RADIUS = {5: 0.06, 6: 0.055}
_ADMITTANCE = 0.002  # m / (N s): how fast the hand yields to a force error
#: The hand's target never goes more than this behind the surface (the arm's spring then
#: bounds the force at a few tens of newtons).
_DEEPEST = -0.03


def _unit(v: np.ndarray) -> np.ndarray:
    return v / max(float(np.linalg.norm(v)), 1e-9)


def _stand_near(
    rng: np.random.Generator, link: int, radius: tuple[float, float] = (0.7, 0.85)
) -> tuple[float, float, float]:
    # The forearm (link 5) is reached from the side: from the front the wrist is in the way.
    side = (
        rng.uniform(0.6, 0.9) * rng.choice([-1.0, 1.0]) if link == 5 else rng.uniform(-0.35, 0.35)
    )
    angle = -math.pi / 2 + side
    r = rng.uniform(*radius)
    return facing_robot(ROBOT_BASE[0] + r * math.cos(angle), ROBOT_BASE[1] + r * math.sin(angle))


class Push(Behaviour):
    intentional = True
    robot_slow = True

    def __init__(
        self,
        ctx: Ctx,
        start: np.ndarray,
        rng: np.random.Generator,
        *,
        link: int = 5,
        miss: bool = False,
    ) -> None:
        super().__init__(ctx, start, rng)
        self.robot_program = "hold" if rng.random() < 0.6 else "handover"
        self.link, self.miss = link, miss
        root = _stand_near(rng, link)
        self.add_walk(root)
        self.add(rng.uniform(0.3, 0.8), lambda tau: self.stand(root))
        world, side = ctx.world, ctx.subject.dominant
        peak = float(np.exp(rng.uniform(np.log(1.5), np.log(25.0))))
        rise, hold = rng.uniform(0.3, 1.5), rng.uniform(0.2, 1.0)
        miss_gap = rng.uniform(0.03, 0.1)
        state: dict[str, float | None] = {"gap": _PRECONTACT, "touch": None, "last": 0.0}
        local = _TARGETS[link]
        approach_s = rng.uniform(0.9, 1.3) / self.speed

        def before(centre: np.ndarray, n: np.ndarray, gap: float) -> np.ndarray:
            """The point ``gap`` in front of the link's surface, on the person's side."""
            return centre - (_RADIUS[link] + gap) * n

        def pose(tau: float) -> np.ndarray:
            dt, state["last"] = tau - state["last"], tau
            q = self.stand(root, lumbar_flex=0.15)
            self.person.set(q)
            joints = self.person.joints()
            shoulder = joints[Joint[f"SHOULDER_{side.upper()}"]]
            start = state.setdefault("start", joints[Joint[f"HAND_TIP_{side.upper()}"]])
            centre = world.link_point(link, local)
            n = _unit(np.array([*(centre - shoulder)[:2], 0.0]))  # toward the robot
            if tau < approach_s:  # a straight reach, in space, to before the link
                pre = before(centre, n, _PRECONTACT + 0.1)
                target = start + (pre - start) * smooth(tau / approach_s)
                return self.reach(q, side, target, point="tip")
            _, force = world.contact()
            touch = state["touch"]
            if touch is None:
                if force > CONTACT_MIN_N and not miss:
                    state["touch"] = touch = tau
                else:
                    # in fast, then the last 3 cm slowly: a person feels for the surface
                    speed = 0.08 if state["gap"] > 0.03 else 0.02
                    state["gap"] = max(state["gap"] - speed * dt, miss_gap if miss else _DEEPEST)
                    if miss and state["gap"] <= miss_gap:
                        state.setdefault("miss_at", tau)
            if touch is not None or "miss_at" in state:
                since = tau - (touch if touch is not None else state["miss_at"])
                if since < rise + hold:
                    wanted = peak * smooth(since / rise)
                elif since < rise + hold + 0.3:
                    wanted = peak * (1 - smooth((since - rise - hold) / 0.3))
                else:
                    wanted = -1.0  # let go
                if wanted < 0:
                    state["gap"] += 0.3 * dt
                elif not miss:
                    gap = state["gap"] - _ADMITTANCE * (wanted - force) * dt
                    state["gap"] = max(gap, _DEEPEST)
            return self.reach(q, side, before(centre, n, state["gap"]), point="tip")

        self.add(approach_s + rise + hold + 2.2, pose)


class Hit(Behaviour):
    intentional = False
    robot_program = "pick_and_place"

    def __init__(
        self,
        ctx: Ctx,
        start: np.ndarray,
        rng: np.random.Generator,
        *,
        link: int = 5,
        miss: bool = False,
    ) -> None:
        super().__init__(ctx, start, rng)
        self.link, self.miss = link, miss
        root = _stand_near(rng, link, radius=(0.8, 0.95))  # clear of the path, arm's reach
        self.add_walk(root)
        self.add(rng.uniform(0.2, 0.5), lambda tau: self.stand(root))
        world, side = ctx.world, ctx.subject.dominant
        overlap = rng.uniform(-0.1, -0.03) if miss else rng.uniform(0.003, 0.04)
        reflex = rng.uniform(0.04, 0.09)
        rest = self.at(root, 0.2, -0.2 if side == "right" else 0.2, 0.9)
        plan: dict[str, object] = {}

        def make_plan(tau: float) -> None:
            self.person.set(self.stand(root))
            shoulder = self.person.joints()[Joint[f"SHOULDER_{side.upper()}"]]
            times, points, axes = world.preview(link, _TARGETS[link], 2.6)
            speed = np.linalg.norm(np.gradient(points, times, axis=0), axis=1)
            reach = np.linalg.norm(points - shoulder, axis=1)
            ok = (times > 0.9) & (speed > 0.2) & (reach < 0.6)
            k = int(np.argmax(ok)) if ok.any() else int(np.argmin(reach))
            velocity = np.gradient(points, times, axis=0)[k]
            u = _unit(np.cross(velocity, axes[k]))
            if u @ (shoulder - points[k]) < 0:
                u = -u
            plan.update(
                at=tau + float(times[k]),
                hand=points[k] + u * (_RADIUS[link] + _HAND - overlap),
                away=u,
            )

        def pose(tau: float) -> np.ndarray:
            if not plan:
                make_plan(tau)
            q = self.stand(root, lumbar_flex=0.1)
            hand, away, at = plan["hand"], plan["away"], plan["at"]
            if "touch" not in plan and world.contact()[1] > CONTACT_MIN_N:
                plan["touch"] = tau
            pulled = plan.get("touch", at + 0.5)
            # out to the waiting point, then (after the reflex) snatched back to the body
            w = smooth((tau - (at - 0.9)) / 0.6) * (1 - smooth((tau - pulled - reflex) / 0.25))
            target = rest + (hand - rest) * w + away * 0.1 * (tau > pulled + reflex)
            return self.reach(q, side, target)

        self.add(3.6, pose)


#: Contact behaviours by (kind, link), the scenarios' menu.
CONTACT: dict[tuple[str, int], type[Behaviour]] = {
    ("push", 5): Push,
    ("push", 6): Push,
    ("hit", 5): Hit,
    ("hit", 6): Hit,
}
