"""What a cell's OPC UA variables say: the cloud's instruction and the edge's guard combined.

Pure functions over plain values, so the rules are tested without a server:

- Either input stale (no instruction yet, the robot client's local stop, the instruction's
  time left run out, or the guard's own stop for no fresh message) -> stop: Command stop,
  SpeedScale 0, SafetyLevel danger, ``stale`` True and why in ``reason``.
- Otherwise SpeedScale is ``min_speed`` of both, SafetyLevel the more severe of both, and
  Command the instruction's, except that a guard at speed 0 makes it a stop (the guard is
  the faster channel and a move at speed 0 is a stop anyway).
"""

from __future__ import annotations

from dataclasses import dataclass
from datetime import datetime

from shared.guard import LEVELS, GuardCommand, min_speed
from shared.messages import Instruction
from shared.vocab import CommandKind

__all__ = ["COMMANDS", "LEVELS", "CellView", "InstructionInput", "combine"]

#: The Command enumeration, in value order: 0 is stop, so a zeroed register never means move.
COMMANDS = tuple(
    kind.value
    for kind in (CommandKind.STOP, CommandKind.HOLD, CommandKind.MOVE, CommandKind.FOLLOW)
)


@dataclass(frozen=True)
class InstructionInput:
    """The cloud side as the update loop sees it: the latest instruction ``next()`` returned
    (None before the first), whether it was the client's local stop and why, and the
    monotonic time it stops being valid."""

    instruction: Instruction | None
    local: bool
    local_reason: str | None
    deadline: float


@dataclass(frozen=True)
class CellView:
    level: str  # one of LEVELS
    command: str  # one of COMMANDS
    speed_scale: float
    plan: str  # "" for none
    seq: int
    valid_until: datetime | None
    stale: bool
    reason: str  # "" when fresh


def _stale_reasons(cloud: InstructionInput, guard: GuardCommand, now: float) -> list[str]:
    reasons = []
    if cloud.instruction is None:
        reasons.append("instruction: none yet")
    elif cloud.local:
        reasons.append(f"instruction: {cloud.local_reason or 'local stop'}")
    elif now >= cloud.deadline:
        reasons.append("instruction: expired")
    if guard.local:
        reasons.append(f"guard: {guard.reason}")
    return reasons


def combine(cloud: InstructionInput, guard: GuardCommand, now: float) -> CellView:
    """The cell's view at monotonic time ``now`` (see the module doc)."""
    ins = cloud.instruction
    seq = ins.seq if ins is not None else 0
    valid_until = ins.valid_until if ins is not None else None
    reasons = _stale_reasons(cloud, guard, now)
    if reasons or ins is None:
        return CellView("danger", "stop", 0.0, "", seq, valid_until, True, "; ".join(reasons))
    speed = min_speed(ins.command.speed_scale, guard)
    level = max(ins.safety_level.value, guard.level, key=LEVELS.index)
    command = ins.command.kind.value
    if speed <= 0.0 and guard.stopped:
        command = "stop"
    if command == "stop":
        speed = 0.0
    plan = ins.plan.value if ins.plan is not None else ""
    return CellView(level, command, speed, plan, seq, valid_until, False, "")
