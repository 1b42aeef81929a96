"""The robot's predefined motions: joint-space programs under a speed scale.

A program is a loop of ``(waypoint, seconds)`` moves; each move is a minimum-jerk path from
the previous waypoint (a dwell when both are the same). The speed scale (1 = programmed
speed; the cell slows the robot to ``SLOW`` while someone works with it) time-warps the
program: the phase advances at ``scale / duration``, and the scale itself follows its target
through a first-order filter (time constant ``SCALE_TAU_S``), so slowing down is smooth, as a
real speed-and-separation monitor ramps it. Waypoints are in the robot's base frame.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from edge.twin.robot import HOME

__all__ = ["PROGRAMS", "SLOW", "WAYPOINTS", "RobotMotion"]

#: Joint positions (rad) of the cell's poses. Base frame: x toward the operator's bench.
WAYPOINTS: dict[str, np.ndarray] = {
    "home": HOME,
    "pick": np.array([0.9, 0.25, 0.0, -2.1, 0.0, 2.35, 0.785]),
    "place": np.array([-0.9, 0.25, 0.0, -2.1, 0.0, 2.35, 0.785]),
    "storage": np.array([2.2, 0.0, 0.0, -2.0, 0.0, 2.0, 0.785]),
    "handover": np.array([0.0, 0.45, 0.0, -1.35, 0.0, 1.8, 0.785]),
    "bench": np.array([0.0, 0.2, 0.0, -2.2, 0.0, 2.4, 0.785]),
}

#: Programs: (waypoint, seconds) loops at speed 1.
PROGRAMS: dict[str, tuple[tuple[str, float], ...]] = {
    # pick-and-place between the two sides of the robot's bench
    "pick_and_place": (
        ("pick", 1.6),
        ("pick", 0.4),
        ("home", 1.2),
        ("place", 1.6),
        ("place", 0.4),
        ("home", 1.2),
    ),
    # RP1: move away to the tool storage, pick a toolbox, come back
    "tool_storage": (("storage", 2.2), ("storage", 0.8), ("home", 2.2), ("home", 0.5)),
    # RP2: move to the operator and hold the toolbox out
    "handover": (("handover", 2.0), ("handover", 6.0)),
    # hold where it is
    "hold": (("home", 1.0),),
}

SLOW = 0.25
SCALE_TAU_S = 0.25


@dataclass
class _Move:
    start: np.ndarray
    end: np.ndarray
    duration: float

    def __post_init__(self) -> None:
        self.delta = self.end - self.start


class RobotMotion:
    """Desired ``(q_d, dq_d)`` of the arm, advanced one control tick at a time."""

    def __init__(self, program: str = "pick_and_place", start: np.ndarray | None = None):
        self.q = np.array(HOME if start is None else start, dtype=np.float64)
        self.scale = 1.0
        self.target_scale = 1.0
        self.program = ""
        self._moves: list[_Move] = []
        self._index = 0
        self._phase = 0.0
        self.set_program(program)

    def set_program(self, name: str) -> None:
        """Switch to program ``name`` from where the arm is now (its first move starts here)."""
        if name == self.program:
            return
        steps = PROGRAMS[name]
        moves, previous = [], self.q.copy()
        for waypoint, seconds in steps:
            target = WAYPOINTS[waypoint]
            moves.append(_Move(previous, target, seconds))
            previous = target
        # Looping returns from the last waypoint to the first one's start.
        self._loop_from = WAYPOINTS[steps[-1][0]]
        self._moves, self._index, self._phase, self.program = moves, 0, 0.0, name

    @property
    def moving(self) -> bool:
        """Whether the current move goes somewhere (False while dwelling)."""
        move = self._moves[self._index]
        return not np.array_equal(move.start, move.end)

    def step(self, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """Advance by ``dt`` seconds; the desired position and velocity after it."""
        self.scale += (self.target_scale - self.scale) * min(1.0, dt / SCALE_TAU_S)
        move = self._moves[self._index]
        self._phase += dt * self.scale / move.duration
        while self._phase >= 1.0:
            self._phase -= 1.0
            self._index += 1
            if self._index == len(self._moves):
                self._index = 0
                first = self._moves[0]
                self._moves[0] = _Move(self._loop_from, first.end, first.duration)
            move = self._moves[self._index]
        x = self._phase
        s = x * x * x * (10.0 + x * (-15.0 + 6.0 * x))  # minimum jerk and its derivative
        ds = x * x * (30.0 + x * (-60.0 + 30.0 * x))
        delta = move.delta
        self.q = move.start + delta * s
        return self.q, delta * (ds * self.scale / move.duration)
