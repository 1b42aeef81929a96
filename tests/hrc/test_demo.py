"""The demo's instruction line and its model build decision (the demo run is an
integration test: tests/integration/test_demo.py)."""

from __future__ import annotations

from datetime import UTC, datetime, timedelta

from hrc.demo import DemoOptions, ensure_models, format_instruction, model_summary
from shared.messages import Basis, CameraState, Command, Instruction, Pose2D
from shared.vocab import Action, CommandKind, ContactType, Reason, RobotPlan, SafetyLevel
from tests.edge.support.onnx_models import write_model_dir


def test_an_instruction_prints_as_one_line_with_its_basis():
    now = datetime(2026, 1, 1, 12, 0, 1, tzinfo=UTC)
    ins = Instruction(
        cell_id="cell-1",
        seq=42,
        issued_at=now,
        valid_until=now + timedelta(seconds=2),
        safety_level=SafetyLevel.CAUTION,
        plan=RobotPlan.RP2,
        command=Command(kind=CommandKind.MOVE, target=Pose2D(x=1.2, y=0.4), speed_scale=0.3),
        basis=Basis(
            reason=Reason.PLAN,
            production_action=Action.PART_PICKING,
            communication_action=Action.ROBOT_GUIDING,
            safety_state="observation",
            contact=ContactType.NO_CONTACT,
            contact_threshold=True,
            cameras={
                "cam-0": CameraState(state="passing", fresh=True),
                "ntu": CameraState(state="fail", fresh=False),
            },
        ),
    )
    line = format_instruction(ins)
    assert line.endswith(
        "cell-1 #42 CAUTION RP2 move x=1.20 y=0.40 th=0.00 speed=0.30 | plan | "
        "safety=observation contact=no_contact eq1=yes | production=part_picking "
        "communication=robot_guiding | cameras cam-0=passing ntu=fail*"
    )
    assert "(local: cloud unreachable)" in format_instruction(ins, local=True)


def test_existing_models_are_used_and_untrained_ones_named(tmp_path):
    write_model_dir(tmp_path / "models", frames=4, skeleton_frames=12)
    directory = ensure_models(DemoOptions(var=tmp_path), out=None)  # no build needed
    described, untrained = model_summary(directory)
    assert described == {"fusion": "test", "safety": "test", "contact": "test"}
    assert untrained == ["fusion", "safety"]  # the test contact model says it is trained
