"""The twin's label definitions, computed on the simulator's ground truth (DESIGN.md section
11); the one place that says what each safety state and contact label means.

Safety state of one camera frame, first rule that holds:

1. ``fail``: the camera is faulty (black, frozen, saturated), or the person is not in its
   view (pelvis outside the image), or heavily occluded (under ``MIN_VISIBLE`` of the 25
   joints visible);
2. ``dangerous_observation``: the head within ``HEAD_DANGER_M`` of a robot link while the
   robot moves at programmed speed (not slowed);
3. ``interaction``: a hand (hand or hand-tip joint) within ``HAND_INTERACTION_M`` of the end
   effector or of links 5/6, with the robot slowed;
4. ``observation``: standing (pelvis under ``STANDING_MPS``), the body's nearest joint
   ``OBSERVATION_M`` from the reach envelope, chest facing the robot (within
   ``FACING_DEG``);
5. ``passing``: walking (pelvis over ``WALKING_MPS``), every joint farther than the upper
   observation bound from the envelope, not facing the robot (beyond ``NOT_FACING_DEG``);
6. otherwise None (no state applies: e.g. working at a bench far from the robot).

Distances to a link are to its collision capsule's surface. Contact: a telemetry sample is
in contact while the person's hand presses link 5 or 6 with more than ``CONTACT_MIN_N``; one
contact event runs from its first such sample (``onset``) until the force has stayed under
it for ``CONTACT_RELEASE_S`` (so a bounce, or a hand feeling for the surface, does not split
one contact, and even a 10 ms tap is labelled on several 50 ms batches). Its class is
``intentional_link{5,6}`` when the person's behaviour meant it (a push),
``incidental_link{5,6}`` otherwise.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from edge.twin.scene import ROBOT_BASE, Layout
from shared.skeleton import Joint
from shared.vocab import ContactType, SafetyState

__all__ = [
    "CONTACT_MIN_N",
    "CONTACT_RELEASE_S",
    "ContactEvent",
    "ContactTracker",
    "RobotGeometry",
    "SafetyInputs",
    "safety_state",
    "segment_distance",
]

MIN_VISIBLE = 0.5
HEAD_DANGER_M = 0.5
HAND_INTERACTION_M = 0.15
OBSERVATION_M = (0.5, 1.2)
FACING_DEG = 45.0
NOT_FACING_DEG = 60.0
STANDING_MPS = 0.25
WALKING_MPS = 0.4
CONTACT_MIN_N = 0.5
CONTACT_RELEASE_S = 0.25
_HANDS = (Joint.HAND_LEFT, Joint.HAND_RIGHT, Joint.HAND_TIP_LEFT, Joint.HAND_TIP_RIGHT)


def segment_distance(points: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance from each point ``(N, 3)`` to the segment ``a``-``b``."""
    ab = b - a
    denom = float(ab @ ab)
    s = np.clip(((points - a) @ ab) / denom, 0.0, 1.0) if denom > 0 else np.zeros(len(points))
    return np.linalg.norm(points - (a + s[:, None] * ab), axis=1)


@dataclass(frozen=True)
class RobotGeometry:
    """The robot at one instant: each link's capsule (world ends, radius), the TCP, its state."""

    capsules: tuple[tuple[np.ndarray, np.ndarray, float], ...]  # links 1..7
    tcp: np.ndarray
    slowed: bool  # speed scale at the cell's collaborative speed
    moving: bool  # any joint faster than 0.05 rad/s

    def link_distance(self, points: np.ndarray, links=range(1, 8)) -> np.ndarray:
        """Each point's distance to the nearest surface among ``links`` (1-based)."""
        d = [
            segment_distance(points, *self.capsules[i - 1][:2]) - self.capsules[i - 1][2]
            for i in links
        ]
        return np.maximum(np.min(d, axis=0), 0.0)


@dataclass(frozen=True)
class SafetyInputs:
    """Ground truth a camera frame's safety state depends on."""

    joints: np.ndarray  # (25, 3) world, exact
    forward: np.ndarray  # (3,) chest forward, horizontal unit
    pelvis_speed: float  # m/s, horizontal
    in_view: bool
    visible: float  # fraction of joints visible to this camera
    fault: bool


def facing_angle(joints: np.ndarray, forward: np.ndarray) -> float:
    """Degrees between the chest's forward direction and the direction to the robot base."""
    to_robot = np.asarray(ROBOT_BASE[:2]) - joints[Joint.SPINE_BASE, :2]
    norm = float(np.linalg.norm(to_robot))
    if norm < 1e-6:
        return 0.0
    cos = float(np.clip(forward[:2] @ to_robot / norm, -1.0, 1.0))
    return math.degrees(math.acos(cos))


def safety_state(person: SafetyInputs, robot: RobotGeometry) -> SafetyState | None:
    """The safety state by the rules of the module docstring (None: no rule holds)."""
    if person.fault or not person.in_view or person.visible < MIN_VISIBLE:
        return SafetyState.FAIL
    joints = person.joints
    moving_fast = robot.moving and not robot.slowed
    if moving_fast and robot.link_distance(joints[[Joint.HEAD]])[0] < HEAD_DANGER_M:
        return SafetyState.DANGEROUS_OBSERVATION
    if robot.slowed:
        hands = joints[list(_HANDS)]
        near_tcp = np.linalg.norm(hands - robot.tcp, axis=1).min() < HAND_INTERACTION_M
        near_links = robot.link_distance(hands, links=(5, 6)).min() < HAND_INTERACTION_M
        if near_tcp or near_links:
            return SafetyState.INTERACTION
    envelope = float(Layout.envelope_distance(joints).min())
    facing = facing_angle(joints, person.forward)
    low, high = OBSERVATION_M
    if person.pelvis_speed < STANDING_MPS and low <= envelope <= high and facing <= FACING_DEG:
        return SafetyState.OBSERVATION
    if person.pelvis_speed > WALKING_MPS and envelope > high and facing > NOT_FACING_DEG:
        return SafetyState.PASSING
    return None


_CLASSES = {
    (True, 5): ContactType.INTENTIONAL_LINK5,
    (True, 6): ContactType.INTENTIONAL_LINK6,
    (False, 5): ContactType.INCIDENTAL_LINK5,
    (False, 6): ContactType.INCIDENTAL_LINK6,
}


@dataclass
class ContactEvent:
    """One physical contact: onset, end (None while it lasts), link, class, peaks."""

    onset: float
    link: int
    intentional: bool
    end: float | None = None
    peak_force: float = 0.0  # N, the sum of normal forces
    samples: int = 0

    @property
    def contact_type(self) -> ContactType:
        return _CLASSES[(self.intentional, self.link)]

    def as_json(self) -> dict[str, object]:
        return {
            "onset": self.onset,
            "end": self.end,
            "link": self.link,
            "contact": self.contact_type.value,
            "peak_force_n": round(self.peak_force, 3),
        }


@dataclass
class ContactTracker:
    """Turns per-sample contact forces into contact events and labels (module docstring)."""

    events: list[ContactEvent] = field(default_factory=list)
    _current: ContactEvent | None = None
    _below_since: float | None = None

    def update(self, t: float, link: int | None, force: float, intentional: bool):
        """Feed one sample; returns ``(label, onset)`` for it."""
        touching = link is not None and force > CONTACT_MIN_N
        current = self._current
        if current is None and touching:
            current = self._current = ContactEvent(onset=t, link=link, intentional=intentional)
            self.events.append(current)
        if current is not None:
            if touching:
                self._below_since = None
                current.peak_force = max(current.peak_force, force)
                current.samples += 1
            else:
                if self._below_since is None:
                    self._below_since = t
                if t - self._below_since >= CONTACT_RELEASE_S:
                    current.end = self._below_since
                    self._current = self._below_since = None
                    return ContactType.NO_CONTACT, None
            return current.contact_type, current.onset
        return ContactType.NO_CONTACT, None
