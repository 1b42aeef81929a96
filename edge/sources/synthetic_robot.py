"""Synthetic 7-joint robot telemetry at 200 Hz with labelled contact events (P2 2.3, 2.6.2).

The arm repeats a smooth motion (each joint a sine about a Panda-like home posture), so
``q``, ``dq`` are consistent (``dq`` is the derivative of ``q``). ``tau_j`` is a gravity-like
load plus viscous friction plus sensor noise plus the external torque; ``tau_ext`` is
sensor noise except during contacts:

- intentional contacts (an operator pushing or guiding the arm): a smooth rise and fall over
  0.6-1.5 s, 5-10 N m at the touched joint;
- incidental contacts (collisions): a sharp spike, rising in ~15 ms and decaying over
  ~80 ms, 15-30 N m.

A contact at link 5 or 6 loads that joint most (joint 5 or 6, 1-based) and the proximal
joints 2 and 4 partly, as a force on a distal link does. Contacts are drawn from the
operator's timeline: one intentional contact during each ``robot_guiding`` segment, and
incidental ones at random (seeded) in about a quarter of the other segments. The labels
(``ContactEvent``) are exposed for tests and training; ``contact_at`` gives the
``shared.vocab.ContactType`` of any time.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from edge.sources.synthetic_motion import Timeline
from shared.vocab import Action, ContactType
from shared.wire import ROBOT_DOF, JointSamples

__all__ = ["RATE_HZ", "ContactEvent", "RobotTelemetry"]

RATE_HZ = 200.0
_HOME = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])
_AMPLITUDE = np.array([0.6, 0.25, 0.4, 0.3, 0.5, 0.35, 0.6])
_FREQUENCY = np.array([0.10, 0.13, 0.07, 0.11, 0.17, 0.15, 0.19])  # Hz
_GRAVITY = np.array([0.0, -25.0, 0.0, 18.0, 0.0, 2.5, 0.0])  # N m, scaled by cos/sin of q
_FRICTION = np.array([0.8, 0.8, 0.7, 0.7, 0.4, 0.3, 0.2])  # N m s / rad
_NOISE = 0.15  # N m, torque sensor noise
_TYPES = {
    (True, 5): ContactType.INTENTIONAL_LINK5,
    (True, 6): ContactType.INTENTIONAL_LINK6,
    (False, 5): ContactType.INCIDENTAL_LINK5,
    (False, 6): ContactType.INCIDENTAL_LINK6,
}


@dataclass(frozen=True)
class ContactEvent:
    """A contact from ``start`` to ``end`` (stream seconds) at ``link`` (5 or 6)."""

    start: float
    end: float
    link: int
    intentional: bool
    peak: float  # N m at the touched joint

    @property
    def contact_type(self) -> ContactType:
        return _TYPES[(self.intentional, self.link)]

    def profile(self, t: np.ndarray) -> np.ndarray:
        """The external torque's magnitude at the touched joint for times ``t``."""
        x = (t - self.start) / (self.end - self.start)
        inside = (x >= 0) & (x <= 1)
        if self.intentional:
            shape = np.sin(np.pi * np.clip(x, 0, 1)) ** 2
        else:
            rise = np.clip((t - self.start) / 0.015, 0, 1)
            shape = rise * np.exp(-np.clip(t - self.start - 0.015, 0, None) / 0.03)
        return np.where(inside, self.peak * shape, 0.0)


class RobotTelemetry:
    """Telemetry of one robot, deterministic for a ``seed`` and an operator ``timeline``."""

    def __init__(self, timeline: Timeline, seed: int = 0) -> None:
        self.timeline = timeline
        self._seed = seed
        self._rng = np.random.default_rng([seed, 1])
        self._events: list[ContactEvent] = []
        self._planned_until = 0  # segments already given their contacts

    def _plan_to(self, t: float) -> None:
        self.timeline.segment_at(t + 2.0)  # contacts of a segment are known before it starts
        segments = self.timeline.segments
        for seg in segments[self._planned_until :]:
            length = seg.end - seg.start
            link = 5 if self._rng.random() < 0.5 else 6
            if seg.action is Action.ROBOT_GUIDING:
                duration = float(self._rng.uniform(0.6, min(1.5, 0.8 * length)))
                start = seg.start + float(self._rng.uniform(0.1, length - duration - 0.05))
                peak = float(self._rng.uniform(5.0, 10.0))
                self._events.append(ContactEvent(start, start + duration, link, True, peak))
            elif self._rng.random() < 0.25:
                start = seg.start + float(self._rng.uniform(0.2, length - 0.4))
                peak = float(self._rng.uniform(15.0, 30.0))
                self._events.append(ContactEvent(start, start + 0.25, link, False, peak))
        self._planned_until = len(segments)

    def events_until(self, t: float) -> list[ContactEvent]:
        """Every contact event that starts before ``t`` (ground truth)."""
        self._plan_to(t)
        return [e for e in self._events if e.start < t]

    def contact_at(self, t: float) -> ContactType:
        """The ground-truth contact type at stream time ``t``."""
        self._plan_to(t)
        for event in self._events:
            if event.start <= t <= event.end:
                return event.contact_type
        return ContactType.NO_CONTACT

    def samples(self, first: int, count: int) -> JointSamples:
        """Samples ``first .. first + count - 1`` (sample k at t = k / 200 s)."""
        k = np.arange(first, first + count)
        t = k / RATE_HZ
        self._plan_to(float(t[-1]))
        phase = 2 * np.pi * _FREQUENCY[None, :] * t[:, None]
        q = _HOME + _AMPLITUDE * np.sin(phase)
        dq = _AMPLITUDE * 2 * np.pi * _FREQUENCY * np.cos(phase)
        # Noise per sample index, so any batching gives identical samples.
        noise = np.stack(
            [np.random.default_rng([self._seed, 2, int(i)]).normal(0, _NOISE, 14) for i in k]
        )
        tau_ext = noise[:, :ROBOT_DOF].copy()
        for event in self._events:
            if event.end < t[0] or event.start > t[-1]:
                continue
            magnitude = event.profile(t)
            joint = event.link - 1
            tau_ext[:, joint] += magnitude
            tau_ext[:, 3] += 0.5 * magnitude  # joint 4
            tau_ext[:, 1] -= 0.3 * magnitude  # joint 2
        gravity = _GRAVITY * np.where(np.arange(ROBOT_DOF) % 2 == 1, np.sin(q), np.cos(q))
        tau_j = gravity + _FRICTION * dq + noise[:, ROBOT_DOF:] + tau_ext
        return JointSamples(seq=0, t=t, tau_j=tau_j, tau_ext=tau_ext, q=q, dq=dq)
