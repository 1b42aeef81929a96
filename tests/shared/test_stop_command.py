"""The one stop: ``Command.stop()`` and ``Instruction.stop(...)`` are what the cloud issues and
what the robot client makes itself, and nothing else builds a stop command."""

from __future__ import annotations

import ast
from datetime import UTC, datetime, timedelta
from pathlib import Path

from cloud.decide.decision import no_data_instruction, not_owner_instruction
from shared.messages import Command, Instruction
from shared.robot_client import local_stop
from shared.vocab import CommandKind, Reason, SafetyLevel

ROOT = Path(__file__).resolve().parents[2]
NOW = datetime(2026, 1, 2, 3, 4, 5, tzinfo=UTC)


def test_the_stop_command_has_no_target_and_speed_zero() -> None:
    stop = Command.stop()
    assert (stop.kind, stop.target, stop.speed_scale, stop.follow_distance) == (
        CommandKind.STOP,
        None,
        0.0,
        None,
    )
    assert Command.model_validate_json(stop.model_dump_json()) == stop


def test_a_stop_instruction_is_danger_without_plan_on_its_reason_only() -> None:
    later = NOW + timedelta(seconds=2)
    stop = Instruction.stop(
        "cell-1", seq=7, issued_at=NOW, valid_until=later, reason=Reason.NO_DATA
    )
    assert (stop.cell_id, stop.seq, stop.issued_at, stop.valid_until) == ("cell-1", 7, NOW, later)
    assert (stop.safety_level, stop.plan, stop.command) == (
        SafetyLevel.DANGER,
        None,
        Command.stop(),
    )
    assert stop.basis.model_dump(exclude_defaults=True) == {"reason": Reason.NO_DATA}


def test_the_cloud_and_the_robot_client_issue_the_same_stop() -> None:
    now = NOW.timestamp()
    cloud = [no_data_instruction("c", now, 1.5), not_owner_instruction("c", now, 1.5)]
    for instruction, reason in zip(cloud, (Reason.NO_DATA, Reason.NOT_OWNER), strict=True):
        assert instruction == Instruction.stop(
            "c",
            seq=0,
            issued_at=NOW,
            valid_until=NOW + timedelta(seconds=1.5),
            reason=reason,
        )
    client = local_stop("c", 3, NOW)
    assert client == Instruction.stop(
        "c", seq=3, issued_at=NOW, valid_until=NOW, reason=Reason.STALE
    )


def _builds_a_stop(node: ast.AST) -> bool:
    """A call given ``kind=CommandKind.STOP``: a stop command built by hand."""
    return isinstance(node, ast.Call) and any(
        k.arg == "kind"
        and isinstance(k.value, ast.Attribute)
        and k.value.attr == "STOP"
        and getattr(k.value.value, "id", None) == "CommandKind"
        for k in node.keywords
    )


def test_no_module_builds_its_own_stop_command() -> None:
    found = []
    for package in ("shared", "cloud", "edge", "hrc"):
        for path in sorted((ROOT / package).rglob("*.py")):
            tree = ast.parse(path.read_text())
            found += [
                path.relative_to(ROOT).as_posix() for n in ast.walk(tree) if _builds_a_stop(n)
            ]
    assert found == ["shared/messages.py"]  # Command.stop()


def test_the_check_finds_a_stop_built_by_hand() -> None:
    tree = ast.parse("Command(kind=CommandKind.STOP, target=None, speed_scale=0.0)")
    assert any(_builds_a_stop(n) for n in ast.walk(tree))
