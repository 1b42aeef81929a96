"""Deriving a cell's instruction from its state at a given server time (no server needed)."""

from __future__ import annotations

from datetime import UTC, datetime, timedelta

import pytest

from cloud.cells import DEFAULT_CELL, CellConfig, CellState
from cloud.decide.cdm import PAPER_RULES, RuleTable
from cloud.decide.decision import Context, derive, fuse_cameras
from cloud.decide.planner import TABLE_V, Planner
from shared.messages import CameraState, Prediction, RobotState
from shared.vocab import (
    CommandKind,
    ContactType,
    ContactUnknown,
    Reason,
    SafetyLevel,
    SafetyState,
)

T0 = 1_000_000.0
CAPTURED = datetime(2026, 1, 1, tzinfo=UTC)
RULES = RuleTable(1, PAPER_RULES)


def ctx(**kw) -> Context:
    values = dict(
        rules=RULES, planner=Planner.trained(1, TABLE_V), cell=DEFAULT_CELL, stale_after=2.0,
        communication_ttl=10.0, caution_speed_scale=0.3, contact_threshold_caution=True,
    )  # fmt: skip
    values.update(kw)
    return Context(**values)


_n = 0


def feed(
    state: CellState, at: float, camera: str = "cam-1", captured: datetime | None = None, **kw
):
    global _n
    _n += 1
    body = {"id": f"p{_n}", "cell_id": state.cell_id, "camera_id": camera, "edge_id": "e",
            "captured_at": captured or CAPTURED + timedelta(seconds=_n)}  # fmt: skip
    for field in ("action", "safety", "contact"):
        if field in kw:
            body[field] = {"label": kw.pop(field), "confidence": 0.9}
    body.update(kw)
    return state.apply(Prediction.model_validate(body), at)


def planned_state(at: float = T0, communication: str = "robot_leaving", **kw) -> CellState:
    s = CellState("cell-1")
    feed(s, at, action="part_picking", safety="passing")
    feed(s, at, action=communication, **kw)
    return s


def test_a_cell_with_no_fresh_prediction_gets_a_stale_stop():
    s = planned_state()
    d = derive(s, ctx(), T0 + 1.99)
    assert d.command.kind is CommandKind.MOVE
    assert d.valid_until == T0 + 2.0  # the moment the basis goes stale
    stale = derive(s, ctx(), T0 + 2.0)
    assert stale.command.kind is CommandKind.STOP and stale.command.speed_scale == 0.0
    assert stale.basis.reason is Reason.STALE
    assert stale.safety_level is SafetyLevel.DANGER
    assert stale.next_change is None  # nothing more happens until new data


def test_the_next_change_is_the_earliest_freshness_deadline():
    s = CellState("cell-1")
    feed(s, T0, camera="cam-1", safety="passing")
    feed(s, T0 + 1.0, camera="cam-2", safety="passing")
    assert derive(s, ctx(), T0 + 1.0).next_change == T0 + 2.0  # cam-1 goes stale first


def test_danger_stops_caution_slows_the_plan_safe_runs_it_at_full_speed():
    s = planned_state(safety="passing")
    safe = derive(s, ctx(), T0)
    assert (safe.safety_level, safe.command.kind, safe.command.speed_scale) == (
        SafetyLevel.SAFE, CommandKind.MOVE, 1.0)  # fmt: skip
    feed(s, T0, contact="intentional_link5")  # passing + intentional = danger
    danger = derive(s, ctx(), T0)
    assert danger.command.kind is CommandKind.STOP and danger.command.target is None
    assert danger.basis.reason is Reason.DANGER
    feed(s, T0, safety="observation")  # observation + intentional = caution
    caution = derive(s, ctx(), T0)
    assert caution.safety_level is SafetyLevel.CAUTION
    assert caution.command.kind is CommandKind.MOVE
    assert caution.command.speed_scale == 0.3
    assert caution.command.target == DEFAULT_CELL.tool_storage


def test_no_safety_state_counts_as_fail_and_missing_contact_as_no_contact():
    s = CellState("cell-1")
    feed(s, T0, action="part_picking")
    d = derive(s, ctx(), T0)
    assert d.basis.safety_state is SafetyState.FAIL
    assert d.basis.contact is ContactType.NO_CONTACT
    # no camera sees the cell: a stop, whatever CDM(fail, no_contact) says
    assert d.command.kind is CommandKind.STOP and d.basis.reason is Reason.CAMERAS_FAILED


def test_a_stale_contact_is_unknown_not_no_contact():
    # The probe: a dead telemetry feed gave safe at full speed. Telemetry seen once is
    # expected from then on; when it stops, contact is unknown: at least caution.
    s = CellState("cell-1")
    feed(s, T0, safety="passing", contact="incidental_link5")
    assert derive(s, ctx(), T0 + 1).safety_level is SafetyLevel.DANGER
    feed(s, T0 + 2.5, safety="passing")
    d = derive(s, ctx(), T0 + 2.5)
    assert d.basis.contact is None and d.basis.contact_unknown is ContactUnknown.STALE
    assert d.safety_level is SafetyLevel.CAUTION


ARM = CellConfig(
    tool_storage=DEFAULT_CELL.tool_storage, handover=DEFAULT_CELL.handover,
    follow_distance=1.0, robots=("arm",), cameras=("cam-1", "cam-2"),
    takeover={"cam-2": ("cam-1",)},
)  # fmt: skip


def test_a_configured_robot_makes_contact_expected_from_the_first_prediction():
    s = planned_state(safety="passing")  # no telemetry at all
    assert derive(s, ctx(), T0).safety_level is SafetyLevel.SAFE  # nothing expected
    d = derive(s, ctx(cell=ARM), T0)
    assert d.basis.contact_unknown is ContactUnknown.MISSING and d.basis.contact is None
    assert d.safety_level is SafetyLevel.CAUTION
    assert d.command.kind is CommandKind.MOVE and d.command.speed_scale == 0.3
    assert d.basis.robots == {"arm": RobotState(fresh=False)}


@pytest.mark.parametrize(
    "state,level",
    [
        ("passing", SafetyLevel.CAUTION),
        ("observation", SafetyLevel.CAUTION),
        ("fail", SafetyLevel.DANGER),  # the only camera fails: a stop
        ("interaction", SafetyLevel.DANGER),
        ("dangerous_observation", SafetyLevel.DANGER),
    ],
)
def test_unknown_contact_is_at_least_caution_and_danger_near_the_robot(state, level):
    s = CellState("cell-1")
    feed(s, T0, safety=state, contact_unknown="model_failed")
    d = derive(s, ctx(), T0)
    assert d.safety_level is level
    assert d.basis.contact_unknown is ContactUnknown.MODEL_FAILED


def test_fresh_known_contact_from_a_configured_robot_is_used_and_shown_fresh():
    s = planned_state(safety="interaction", contact="intentional_link6")
    d = derive(s, ctx(cell=ARM), T0)
    assert d.basis.contact is ContactType.INTENTIONAL_LINK6 and d.basis.contact_unknown is None
    assert d.safety_level is SafetyLevel.SAFE  # CDM(interaction, intentional) = safe
    assert d.basis.robots["arm"].fresh is True


def test_a_configured_camera_that_never_reported_shows_in_the_basis_as_silent():
    s = planned_state(safety="passing", contact="no_contact")
    d = derive(s, ctx(cell=ARM), T0)
    assert d.basis.cameras["cam-2"] == CameraState(state=None, fresh=False)
    assert d.basis.cameras["cam-1"].fresh is True


def test_communication_older_than_its_ttl_gives_hold_and_its_expiry_is_a_deadline():
    s = planned_state()
    assert derive(s, ctx(communication_ttl=3.0), T0).next_change == T0 + 2.0
    feed(s, T0 + 2.9, safety="passing")
    d = derive(s, ctx(communication_ttl=3.0), T0 + 2.9)
    assert d.command.kind is CommandKind.MOVE
    assert d.next_change == pytest.approx(T0 + 3.0)
    d = derive(s, ctx(communication_ttl=3.0), T0 + 3.0)
    assert d.command.kind is CommandKind.HOLD and d.basis.reason is Reason.NO_PLAN
    assert d.basis.communication_action is None
    assert d.basis.production_action == "part_picking"  # production has no TTL


def test_threshold_fired_with_no_contact_class_raises_safe_to_caution():
    s = planned_state(safety="passing", contact="no_contact", contact_threshold=True)
    d = derive(s, ctx(), T0)
    assert d.safety_level is SafetyLevel.CAUTION and d.basis.threshold_raised
    assert d.basis.contact_threshold is True
    assert d.command.speed_scale == 0.3
    off = derive(s, ctx(contact_threshold_caution=False), T0)
    assert off.safety_level is SafetyLevel.SAFE and not off.basis.threshold_raised


def test_a_late_prediction_changes_nothing():
    # (times are capture times on the server's clock: a retry captured before the newest)
    s = CellState("cell-1")
    assert feed(s, T0 + 1.0, safety="passing")
    assert not feed(s, T0 + 0.5, safety="dangerous_observation")
    assert s.cameras["cam-1"].value is SafetyState.PASSING
    assert s.last_at == T0 + 1.0


def obs(state, received=T0):
    s = CellState("c")
    feed(s, received, safety=state)
    return s.cameras["cam-1"]


@pytest.mark.parametrize(
    "states,contact,expected",
    [
        # one camera fails, the other sees: the other takes over (P2 fig. 5b)
        ({"a": "fail", "b": "passing"}, "no_contact", "passing"),
        ({"a": "fail", "b": "dangerous_observation"}, "no_contact", "dangerous_observation"),
        # all fail: fail
        ({"a": "fail", "b": "fail"}, "no_contact", "fail"),
        # the most dangerous under the current contact counts
        ({"a": "passing", "b": "dangerous_observation"}, "no_contact", "dangerous_observation"),
        # under intentional contact passing (danger) beats interaction (safe)
        ({"a": "passing", "b": "interaction"}, "intentional_link6", "passing"),
        ({"a": "observation", "b": "interaction"}, "intentional_link5", "observation"),
        # equal level (all safe without contact): ties by the fixed order, interaction first
        ({"a": "passing", "b": "observation", "c": "interaction"}, "no_contact", "interaction"),
    ],
)
def test_camera_fusion(states, contact, expected):
    cams = {cam: obs(s) for cam, s in states.items()}
    fused, _, report = fuse_cameras(cams, ContactType(contact), RULES, T0, 2.0)
    assert fused is SafetyState(expected)
    assert all(r.fresh for r in report.values())


def test_fusion_ignores_stale_cameras_and_reports_them():
    cams = {"a": obs("dangerous_observation", T0 - 3), "b": obs("passing", T0)}
    fused, _, report = fuse_cameras(cams, ContactType.NO_CONTACT, RULES, T0, 2.0)
    assert fused is SafetyState.PASSING
    assert report["a"].fresh is False and report["b"].fresh is True


def test_fail_counts_when_the_other_camera_is_stale():
    cams = {"a": obs("fail", T0), "b": obs("passing", T0 - 5)}
    fused, _, _ = fuse_cameras(cams, ContactType.NO_CONTACT, RULES, T0, 2.0)
    assert fused is SafetyState.FAIL


def test_no_fresh_camera_at_all_is_fail():
    fused, chosen, _ = fuse_cameras({}, ContactType.NO_CONTACT, RULES, T0, 2.0)
    assert fused is SafetyState.FAIL and chosen is None


TWO_CAMS = CellConfig(
    tool_storage=DEFAULT_CELL.tool_storage, handover=DEFAULT_CELL.handover,
    follow_distance=1.0, cameras=("cam-1", "cam-2"),
)  # fmt: skip


def _two_cameras(cam1: str | None, cam2: str | None, at: float = T0) -> CellState:
    """A planned cell (RP1) whose cameras report these states (None: that camera is silent)."""
    s = CellState("cell-1")
    for cam, state in (("cam-1", cam1), ("cam-2", cam2)):
        if state is not None:
            feed(s, at, camera=cam, safety=state)
    working = "cam-1" if cam1 is not None else "cam-2"
    feed(s, at, camera=working, action="part_picking")
    feed(s, at, camera=working, action="robot_leaving")
    return s


def test_the_only_camera_reporting_fail_stops_the_cell_and_is_named():
    # Was: caution, a move at 0.3 for as long as the camera kept saying fail.
    s = _two_cameras("fail", None)
    d = derive(s, ctx(), T0)
    assert d.command.kind is CommandKind.STOP and d.safety_level is SafetyLevel.DANGER
    assert d.basis.reason is Reason.CAMERAS_FAILED and d.basis.camera_faults == ["cam-1"]


def test_fail_from_every_camera_stops_and_names_them_all():
    d = derive(_two_cameras("fail", "fail"), ctx(), T0)
    assert d.command.kind is CommandKind.STOP and d.basis.reason is Reason.CAMERAS_FAILED
    assert d.basis.camera_faults == ["cam-1", "cam-2"]


def test_a_fail_beside_a_silent_expected_camera_stops():
    d = derive(_two_cameras("fail", None), ctx(cell=TWO_CAMS), T0)
    assert d.command.kind is CommandKind.STOP and d.basis.reason is Reason.CAMERAS_FAILED
    assert d.basis.camera_faults == ["cam-1", "cam-2"]


@pytest.mark.parametrize("cam2", ["fail", None])
def test_an_expected_camera_fail_or_silent_without_takeover_holds(cam2):
    # Was: safe / move / 1.0 while the other camera saw the cell.
    d = derive(_two_cameras("passing", cam2), ctx(cell=TWO_CAMS), T0)
    assert d.command.kind is CommandKind.HOLD and d.command.speed_scale == 0.0
    assert d.safety_level is SafetyLevel.CAUTION
    assert d.basis.reason is Reason.CAMERA_FAULT and d.basis.camera_faults == ["cam-2"]


def test_an_expected_camera_gone_stale_holds_on_its_deadline():
    s = _two_cameras("passing", "passing")
    feed(s, T0 + 1.5, camera="cam-1", safety="passing")
    first = derive(s, ctx(cell=TWO_CAMS), T0 + 1.0)
    assert first.command.kind is CommandKind.MOVE and first.basis.camera_faults == []
    assert first.next_change == T0 + 2.0  # cam-2's state ages out then
    d = derive(s, ctx(cell=TWO_CAMS), T0 + 2.0)
    assert d.command.kind is CommandKind.HOLD and d.basis.camera_faults == ["cam-2"]


@pytest.mark.parametrize("cam2", ["fail", None])
def test_a_camera_allowed_to_take_over_covers_a_failing_or_silent_one(cam2):
    cell = TWO_CAMS.model_copy(update={"takeover": {"cam-2": ("cam-1",)}})
    d = derive(_two_cameras("passing", cam2), ctx(cell=cell), T0)
    assert d.command.kind is CommandKind.MOVE and d.command.speed_scale == 1.0
    assert d.basis.reason is Reason.PLAN and d.basis.camera_faults == []
    # the map is one way: cam-2 may not take over for cam-1
    back = derive(_two_cameras(cam2, "passing"), ctx(cell=cell), T0)
    assert back.command.kind is CommandKind.HOLD and back.basis.camera_faults == ["cam-1"]


def test_a_camera_fault_does_not_soften_a_danger_seen_by_another():
    d = derive(_two_cameras("dangerous_observation", "fail"), ctx(cell=TWO_CAMS), T0)
    assert d.command.kind is CommandKind.STOP and d.basis.reason is Reason.DANGER
    assert d.basis.camera_faults == ["cam-2"]


def test_a_cell_without_cameras_configured_lets_a_working_camera_cover_a_failing_one():
    d = derive(_two_cameras("passing", "fail"), ctx(), T0)
    assert d.command.kind is CommandKind.MOVE and d.basis.camera_faults == []
