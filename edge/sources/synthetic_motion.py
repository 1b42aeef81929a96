"""The synthetic operator: a seeded timeline of P1's five actions and the 25-joint body.

World frame: metres, z up, the floor at z = 0. The operator works at a station (home), fetches
parts from a shelf beside it, gestures to a robot standing beside the station, and moves
between two stations. Each segment lasts 2-5 s, as P1's AAD actions do (IV.A.2):

- ``part_picking``: walk to the shelf, bend and reach down with the right hand, walk back;
- ``bracket_fixing``: stand at the station, both hands at bench height, right hand turning;
- ``robot_guiding``: face the robot, right arm raised forward, forearm beckoning;
- ``robot_leaving``: face the robot, right arm out, waving it away;
- ``station_changing``: walk to the other station (it becomes home).

Segments are drawn with ``numpy.random.default_rng(seed)``: the same seed gives the same
timeline and the same joints at every time, which tests and training can use as ground
truth (``Timeline.action_at``, ``Timeline.segments``). The body is a simple forward-kinematic
model (bone lengths of an adult of about 1.75 m), not a motion-capture recording.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from shared.skeleton import NUM_JOINTS, Joint
from shared.vocab import Action

__all__ = [
    "ROBOT_OFFSET",
    "SHELF_OFFSET",
    "STATIONS",
    "Segment",
    "Timeline",
]

#: Two work stations (world x, y); the operator starts at the first.
STATIONS: tuple[tuple[float, float], ...] = ((0.0, 0.0), (0.0, 2.5))
#: The part shelf and the robot, relative to the current station.
SHELF_OFFSET = (-1.4, 0.3)
ROBOT_OFFSET = (1.2, 0.8)
_WALK_SPEED = 1.1  # m/s
_STRIDE = 1.3  # m per full gait cycle


@dataclass(frozen=True)
class Segment:
    """One action from ``start`` to ``end`` (seconds of the stream clock) at ``station``."""

    action: Action
    start: float
    end: float
    station: int
    to_station: int  # differs from ``station`` only for station_changing


def _smooth(x: float) -> float:
    x = min(max(x, 0.0), 1.0)
    return x * x * (3 - 2 * x)


def _lerp(a: np.ndarray, b: np.ndarray, s: float) -> np.ndarray:
    return a + (b - a) * s


def _arm(shoulder, right, forward, up, flexion, abduction, elbow, side: float) -> np.ndarray:
    """Elbow, wrist, hand, hand tip and thumb of one arm (angles in radians)."""
    down = -up
    d1 = (
        down * math.cos(flexion) * math.cos(abduction)
        + forward * math.sin(flexion) * math.cos(abduction)
        + right * side * math.sin(abduction)
    )
    # The forearm bends forward and up from the upper arm, in the plane of the body's front.
    bend = forward + up * 0.3 - d1 * float(np.dot(forward + up * 0.3, d1))
    bend = bend / (np.linalg.norm(bend) + 1e-9)
    d2 = d1 * math.cos(elbow) + bend * math.sin(elbow)
    elbow_p = shoulder + 0.29 * d1
    wrist = elbow_p + 0.26 * d2
    hand = wrist + 0.07 * d2
    tip = hand + 0.08 * d2
    thumb = wrist + 0.05 * d2 - right * side * 0.04 + up * 0.02
    return np.stack([elbow_p, wrist, hand, tip, thumb])


def _leg(hip, forward, up, swing: float, knee: float) -> np.ndarray:
    """Knee, ankle and foot of one leg: ``swing`` hip flexion, ``knee`` flexion (radians)."""
    thigh = -up * math.cos(swing) + forward * math.sin(swing)
    shin_angle = swing - knee
    shin = -up * math.cos(shin_angle) + forward * math.sin(shin_angle)
    knee_p = hip + 0.44 * thigh
    ankle = knee_p + 0.43 * shin
    foot = ankle + 0.13 * forward - up * 0.02
    return np.stack([knee_p, ankle, foot])


@dataclass(frozen=True)
class _Pose:
    root: np.ndarray  # (2,) world x, y of the pelvis
    yaw: float  # heading, radians from +x
    lean: float = 0.0  # torso pitch forward, radians
    right_arm: tuple[float, float, float] = (0.1, 0.1, 0.2)  # flexion, abduction, elbow
    left_arm: tuple[float, float, float] = (0.1, 0.1, 0.2)
    gait: float = 0.0  # gait phase, radians
    stride: float = 0.0  # 0 standing .. 1 walking
    crouch: float = 0.0  # knee bend while reaching down


def _joints(pose: _Pose) -> np.ndarray:
    """The 25 NTU joints (world metres) of a pose."""
    forward = np.array([math.cos(pose.yaw), math.sin(pose.yaw), 0.0])
    right = np.array([math.sin(pose.yaw), -math.cos(pose.yaw), 0.0])
    up = np.array([0.0, 0.0, 1.0])
    pelvis = np.array([pose.root[0], pose.root[1], 0.95 - 0.25 * pose.crouch])
    spine_up = up * math.cos(pose.lean) + forward * math.sin(pose.lean)
    j = np.zeros((NUM_JOINTS, 3))
    j[Joint.SPINE_BASE] = pelvis
    j[Joint.SPINE_MID] = pelvis + 0.25 * spine_up
    j[Joint.SPINE_SHOULDER] = pelvis + 0.47 * spine_up
    j[Joint.NECK] = pelvis + 0.55 * spine_up
    j[Joint.HEAD] = pelvis + 0.70 * spine_up
    for side, shoulder_j, angles, first in (
        (1.0, Joint.SHOULDER_RIGHT, pose.right_arm, Joint.ELBOW_RIGHT),
        (-1.0, Joint.SHOULDER_LEFT, pose.left_arm, Joint.ELBOW_LEFT),
    ):
        shoulder = j[Joint.SPINE_SHOULDER] + right * side * 0.18 - spine_up * 0.03
        j[shoulder_j] = shoulder
        elbow, wrist, hand, tip, thumb = _arm(shoulder, right, forward, up, *angles, side)
        j[first], j[first + 1], j[first + 2] = elbow, wrist, hand
        tip_j, thumb_j = (
            (Joint.HAND_TIP_RIGHT, Joint.THUMB_RIGHT)
            if side > 0
            else (Joint.HAND_TIP_LEFT, Joint.THUMB_LEFT)
        )
        j[tip_j], j[thumb_j] = tip, thumb
    for side, hip_j, phase in ((1.0, Joint.HIP_RIGHT, 0.0), (-1.0, Joint.HIP_LEFT, math.pi)):
        hip = pelvis + right * side * 0.09 - up * 0.03
        j[hip_j] = hip
        swing = 0.45 * pose.stride * math.sin(pose.gait + phase)
        knee = 0.5 * pose.stride * max(0.0, math.sin(pose.gait + phase + 1.2)) + pose.crouch
        j[hip_j + 1], j[hip_j + 2], j[hip_j + 3] = _leg(
            hip, forward, up, swing - pose.crouch * 0.5, knee
        )
    return j


def _yaw_to(a: np.ndarray, b: np.ndarray) -> float:
    d = b - a
    return math.atan2(d[1], d[0])


class Timeline:
    """A seeded, endless sequence of action segments, generated as far as it is asked."""

    def __init__(self, seed: int = 0) -> None:
        self._rng = np.random.default_rng(seed)
        self._segments: list[Segment] = []
        self._station = 0

    def _extend_to(self, t: float) -> None:
        while not self._segments or self._segments[-1].end <= t:
            start = self._segments[-1].end if self._segments else 0.0
            previous = self._segments[-1].action if self._segments else None
            choices = [a for a in Action if a is not previous]
            action = choices[int(self._rng.integers(len(choices)))]
            to_station = self._station
            if action is Action.STATION_CHANGING:
                to_station = (self._station + 1) % len(STATIONS)
            duration = float(self._rng.uniform(2.0, 5.0))
            if action in (Action.STATION_CHANGING, Action.PART_PICKING):
                # Long enough to walk there (and back) at walking speed.
                duration = max(duration, 3.0 if action is Action.PART_PICKING else 2.8)
            self._segments.append(
                Segment(action, start, start + duration, self._station, to_station)
            )
            self._station = to_station

    @property
    def segments(self) -> list[Segment]:
        """The segments generated so far (call ``segment_at`` first to reach further)."""
        return list(self._segments)

    def segment_at(self, t: float) -> Segment:
        if t < 0:
            raise ValueError(f"time must be >= 0, got {t}")
        self._extend_to(t)
        lo, hi = 0, len(self._segments) - 1
        while lo < hi:  # the first segment whose end is after t
            mid = (lo + hi) // 2
            if self._segments[mid].end <= t:
                lo = mid + 1
            else:
                hi = mid
        return self._segments[lo]

    def action_at(self, t: float) -> Action:
        """The ground-truth action at stream time ``t``."""
        return self.segment_at(t).action

    def robot_position(self) -> np.ndarray:
        """The robot's (x, y): beside the first station."""
        return np.add(STATIONS[0], ROBOT_OFFSET)

    def joints_at(self, t: float) -> np.ndarray:
        """(25, 3) world joints of the operator at stream time ``t``."""
        return _joints(self._pose(self.segment_at(t), t))

    def _pose(self, seg: Segment, t: float) -> _Pose:
        home = np.asarray(STATIONS[seg.station], dtype=np.float64)
        robot = self.robot_position()
        u = (t - seg.start) / (seg.end - seg.start)
        local = t - seg.start
        bench_yaw = math.pi / 2  # stations face +y
        if seg.action is Action.STATION_CHANGING:
            target = np.asarray(STATIONS[seg.to_station], dtype=np.float64)
            return self._walk(home, target, u, seg.end - seg.start, _yaw_to(home, target))
        if seg.action is Action.PART_PICKING:
            shelf = home + SHELF_OFFSET
            if u < 0.35:
                return self._walk(
                    home, shelf, u / 0.35, 0.35 * (seg.end - seg.start), _yaw_to(home, shelf)
                )
            if u > 0.65:
                back = (u - 0.65) / 0.35
                return self._walk(
                    shelf, home, back, 0.35 * (seg.end - seg.start), _yaw_to(shelf, home)
                )
            reach = math.sin(math.pi * (u - 0.35) / 0.3)
            return _Pose(
                root=shelf,
                yaw=_yaw_to(home, shelf),
                lean=0.6 * reach,
                right_arm=(0.3 + 0.5 * reach, 0.1, 0.2),
                left_arm=(0.15, 0.15, 0.3),
                crouch=0.35 * reach,
            )
        if seg.action is Action.BRACKET_FIXING:
            turn = 2 * math.pi * 2.0 * local
            return _Pose(
                root=home,
                yaw=bench_yaw,
                lean=0.2,
                right_arm=(0.9 + 0.08 * math.sin(turn), 0.15 + 0.08 * math.cos(turn), 1.1),
                left_arm=(0.8, 0.2, 1.2),
            )
        facing_robot = _yaw_to(home, robot)
        if seg.action is Action.ROBOT_GUIDING:
            beckon = 0.5 + 0.5 * math.sin(2 * math.pi * 1.2 * local)
            return _Pose(
                root=home,
                yaw=facing_robot,
                right_arm=(1.35, 0.1, 0.3 + 1.2 * beckon),
                left_arm=(0.1, 0.1, 0.2),
            )
        wave = 0.5 + 0.5 * math.sin(2 * math.pi * 1.5 * local)  # robot_leaving
        return _Pose(
            root=home,
            yaw=facing_robot,
            right_arm=(1.0, 0.4 + 0.9 * wave, 0.5),
            left_arm=(0.1, 0.1, 0.2),
        )

    @staticmethod
    def _walk(a: np.ndarray, b: np.ndarray, u: float, duration: float, yaw: float) -> _Pose:
        s = _smooth(u)
        distance = float(np.linalg.norm(b - a)) * s
        speed = float(np.linalg.norm(b - a)) / max(duration, 1e-6)
        stride = min(1.0, speed / _WALK_SPEED) * math.sin(math.pi * min(max(u, 0.0), 1.0)) ** 0.5
        gait = 2 * math.pi * distance / _STRIDE
        swing = 0.5 * stride * math.sin(gait)
        return _Pose(
            root=_lerp(a, b, s),
            yaw=yaw,
            lean=0.05,
            right_arm=(0.15 - swing, 0.1, 0.3),
            left_arm=(0.15 + swing, 0.1, 0.3),
            gait=gait,
            stride=stride,
        )
