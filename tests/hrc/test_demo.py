"""The demo's instruction line and its model build decision (the demo run is an
integration test: tests/integration/test_demo.py)."""

from __future__ import annotations

from datetime import UTC, datetime, timedelta

import httpx

from hrc.demo import (
    DemoOptions,
    choose_models,
    ensure_models,
    format_instruction,
    local_cause,
    model_summary,
)
from shared.messages import VALID_FOR_HEADER, Basis, CameraState, Command, Instruction, Pose2D
from shared.robot_client import RobotClient
from shared.vocab import Action, CommandKind, ContactType, Reason, RobotPlan, SafetyLevel
from tests.edge.support.onnx_models import mark_trained, write_model_dir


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
    local = format_instruction(ins, local="no valid answer from the cloud in time")
    assert " | plan (local: no valid answer from the cloud in time) | " in local


def _stale_stop(now: datetime, valid_for: float) -> bytes:
    return (
        Instruction.stop(
            "cell-1",
            seq=7,
            issued_at=now,
            valid_until=now + timedelta(seconds=valid_for),
            reason=Reason.STALE,
        )
        .model_dump_json()
        .encode()
    )


def _robot(handler) -> RobotClient:
    transport = httpx.MockTransport(handler)
    return RobotClient("http://cloud", "t", "cell-1", wait=0.2, transport=transport)


def test_the_demo_says_whether_the_cloud_or_the_robot_client_made_a_stop():
    now = datetime.now(UTC)

    def served(request):  # the cloud answers a stale cell with its own stop, still valid
        return httpx.Response(200, content=_stale_stop(now, 2), headers={VALID_FOR_HEADER: "2"})

    def expired(request):  # the cloud answers, but what it sends has run out
        return httpx.Response(200, content=_stale_stop(now, 0), headers={VALID_FOR_HEADER: "0"})

    def unreachable(request):
        raise httpx.ConnectError("connection refused", request=request)

    words = {}
    for name, handler in (("served", served), ("expired", expired), ("down", unreachable)):
        with _robot(handler) as client:
            before = client.last
            ins = client.next()
            words[name] = format_instruction(ins, local=local_cause(client, before))
    assert " | stale (served by the cloud) | " in words["served"]
    assert " | stale (local: the cloud's answer had expired) | " in words["expired"]
    assert " | stale (local: no valid answer from the cloud in time) | " in words["down"]


def test_existing_models_are_used_and_untrained_ones_named(tmp_path):
    write_model_dir(tmp_path / "models", frames=4, skeleton_frames=12)
    directory = ensure_models(DemoOptions(var=tmp_path), out=None)  # no build needed
    described, untrained = model_summary(directory)
    assert described == {"fusion": "test", "safety": "test", "contact": "test"}
    assert untrained == ["fusion", "safety"]  # the test contact model says it is trained


def _options(tmp_path, **kw) -> DemoOptions:
    # python=false: a build (hrc export in a child) would fail, so a test that reaches it
    # fails with "exporting the demo models failed" instead of building silently.
    return DemoOptions(var=tmp_path / "var", repo_models=tmp_path / "repo", python="false", **kw)


def test_a_complete_trained_repository_set_is_used_as_it_is(tmp_path, capsys):
    repo = mark_trained(write_model_dir(tmp_path / "repo", frames=4, skeleton_frames=12))
    assert choose_models(_options(tmp_path), out=None) == repo
    assert f"using the trained models in {repo}" in capsys.readouterr().out
    assert model_summary(repo)[1] == []  # so the edge starts without --allow-untrained
    assert not (tmp_path / "var").exists()  # nothing built


def test_an_untrained_or_broken_repository_set_falls_back_to_var_models_saying_why(
    tmp_path, capsys
):
    built = write_model_dir(tmp_path / "var" / "models", frames=4, skeleton_frames=12)
    write_model_dir(tmp_path / "repo", frames=4, skeleton_frames=12)  # training: null
    assert choose_models(_options(tmp_path), out=None) == built
    said = capsys.readouterr().out
    assert f"not using {tmp_path / 'repo'}: " in said
    assert "fusion, safety untrained" in said
    mark_trained(tmp_path / "repo")
    (tmp_path / "repo/safety/test/model.onnx").unlink()  # incomplete
    assert choose_models(_options(tmp_path), out=None) == built
    assert "safety/test/model.onnx" in capsys.readouterr().out


def test_without_a_repository_set_the_untrained_models_are_built_quietly(tmp_path, capsys):
    built = write_model_dir(tmp_path / "var" / "models", frames=4, skeleton_frames=12)
    assert choose_models(_options(tmp_path), out=None) == built
    assert "not using" not in capsys.readouterr().out


def test_an_explicit_model_directory_wins(tmp_path):
    mark_trained(write_model_dir(tmp_path / "repo", frames=4, skeleton_frames=12))
    mine = tmp_path / "mine"
    assert choose_models(_options(tmp_path, models=mine), out=None) == mine
