"""The combination rules of the OPC UA variables (no server): a stale input is a stop."""

from __future__ import annotations

from datetime import UTC, datetime, timedelta

from hrc.opcua.state import COMMANDS, InstructionInput, combine
from shared.guard import GuardCommand
from shared.messages import Basis, Command, Instruction
from shared.vocab import CommandKind, Reason, RobotPlan, SafetyLevel

NOW = 100.0


def _instruction(kind=CommandKind.MOVE, speed=0.8, level=SafetyLevel.SAFE) -> Instruction:
    t = datetime(2026, 1, 1, tzinfo=UTC)
    target = {"x": 1.0, "y": 0.0} if kind in (CommandKind.MOVE, CommandKind.FOLLOW) else None
    return Instruction(
        cell_id="cell-1",
        seq=7,
        issued_at=t,
        valid_until=t + timedelta(seconds=2),
        safety_level=level,
        plan=RobotPlan.RP1,
        command=Command(kind=kind, target=target, speed_scale=speed),
        basis=Basis(reason=Reason.PLAN),
    )


def _fresh(ins: Instruction) -> InstructionInput:
    return InstructionInput(ins, False, None, NOW + 1.0)


def _guard(level="safe", speed=1.0) -> GuardCommand:
    return GuardCommand(level, speed, "clear", edge_id="e", seq=1, age_s=0.01)


def test_fresh_inputs_follow_the_minimum_speed_and_the_more_severe_level() -> None:
    view = combine(_fresh(_instruction(speed=0.8)), _guard("caution", 0.4), NOW)
    assert (view.command, view.speed_scale, view.level) == ("move", 0.4, "caution")
    assert (view.plan, view.seq, view.stale, view.reason) == ("RP1", 7, False, "")
    view = combine(_fresh(_instruction(speed=0.3, level=SafetyLevel.CAUTION)), _guard(), NOW)
    assert (view.speed_scale, view.level) == (0.3, "caution")


def test_a_guard_at_speed_zero_makes_the_move_a_stop() -> None:
    view = combine(_fresh(_instruction()), _guard("danger", 0.0), NOW)
    assert (view.command, view.speed_scale, view.level, view.stale) == (
        "stop",
        0.0,
        "danger",
        False,
    )


def test_every_stale_input_is_a_stop_with_its_reason() -> None:
    ins = _instruction()
    stale_guard = GuardCommand("danger", 0.0, "guard_stale", edge_id="e", age_s=0.5)
    cases = {
        "instruction: none yet": (InstructionInput(None, True, "none yet", 0.0), _guard()),
        "instruction: unreachable": (InstructionInput(ins, True, "unreachable", 0.0), _guard()),
        "instruction: expired": (InstructionInput(ins, False, None, NOW), _guard()),
        "guard: guard_stale": (_fresh(ins), stale_guard),
    }
    for reason, (cloud, guard) in cases.items():
        view = combine(cloud, guard, NOW)
        assert (view.command, view.speed_scale, view.level) == ("stop", 0.0, "danger"), reason
        assert view.stale and view.reason == reason
    both = combine(InstructionInput(ins, False, None, NOW - 1), stale_guard, NOW)
    assert both.reason == "instruction: expired; guard: guard_stale"


def test_the_command_enumeration_starts_at_stop() -> None:
    assert COMMANDS[0] == "stop"
    assert set(COMMANDS) == {k.value for k in CommandKind}
