"""The merge of the edge's separation verdict with the CDM (cloud/decide/separation.py) and
how ``derive`` applies it: level, speed, decided_by, the basis, the unknown rule."""

from __future__ import annotations

import pytest

from cloud.cells import CellConfig, CellState, Observed, SeparationSeen
from cloud.decide.decision import derive
from cloud.decide.separation import (
    cdm_speed,
    freshest,
    merge,
    separation_verdict,
)
from shared.messages import Separation
from shared.vocab import CommandKind, DecidedBy, Reason, SafetyLevel, SeparationUnknown
from tests.cloud.decide.test_decision import T0, ctx, feed, planned_state

S, C, D = SafetyLevel.SAFE, SafetyLevel.CAUTION, SafetyLevel.DANGER
CAUTION_SPEED = 0.3
#: a representative speed_scale per separation level (caution: between 0 and 1)
SEP_SPEED = {S: 1.0, C: 0.6, D: 0.0}

# (CDM level, separation level) -> (level, speed, decided_by), caution speed 0.3
TABLE = {
    (S, S): (S, 1.0, DecidedBy.BOTH),
    (S, C): (C, 0.6, DecidedBy.SEPARATION),
    (S, D): (D, 0.0, DecidedBy.SEPARATION),
    (C, S): (C, 0.3, DecidedBy.CDM),
    (C, C): (C, 0.3, DecidedBy.CDM),  # same level, the CDM's 0.3 is below 0.6
    (C, D): (D, 0.0, DecidedBy.SEPARATION),
    (D, S): (D, 0.0, DecidedBy.CDM),
    (D, C): (D, 0.0, DecidedBy.CDM),
    (D, D): (D, 0.0, DecidedBy.BOTH),
}


@pytest.mark.parametrize(("cdm", "sep"), list(TABLE))
def test_every_cdm_level_against_every_separation_level(cdm, sep):
    merged = merge(cdm, CAUTION_SPEED, (sep, SEP_SPEED[sep]))
    assert (merged.level, merged.speed, merged.decided_by) == TABLE[(cdm, sep)]
    assert merged.level.rank == max(cdm.rank, sep.rank)
    assert merged.speed == min(cdm_speed(cdm, CAUTION_SPEED), SEP_SPEED[sep])


def test_caution_against_caution_the_lower_speed_decides():
    assert merge(C, 0.5, (C, 0.2)).decided_by is DecidedBy.SEPARATION
    assert merge(C, 0.5, (C, 0.2)).speed == 0.2
    assert merge(C, 0.5, (C, 0.5)).decided_by is DecidedBy.BOTH


def test_cdm_speed():
    assert (cdm_speed(S, 0.4), cdm_speed(C, 0.4), cdm_speed(D, 0.4)) == (1.0, 0.4, 0.0)


def test_a_separation_is_normalised_toward_stopping():
    assert separation_verdict(D, 0.7) == (D, 0.0)  # danger is speed 0
    assert separation_verdict(C, 0.0) == (D, 0.0)  # speed 0 is danger
    assert separation_verdict(S, 0.0) == (D, 0.0)
    assert separation_verdict(C, 0.25) == (C, 0.25)


def test_no_separation_is_the_cdm_alone():
    for level in SafetyLevel:
        merged = merge(level, CAUTION_SPEED, None)
        assert (merged.level, merged.speed, merged.decided_by) == (
            level,
            cdm_speed(level, CAUTION_SPEED),
            None,
        )


@pytest.mark.parametrize(
    ("cdm", "expected"),
    [
        (S, (C, 0.0, DecidedBy.SEPARATION)),
        (C, (C, 0.0, DecidedBy.SEPARATION)),
        (D, (D, 0.0, DecidedBy.CDM)),
    ],
)
def test_unknown_is_at_least_caution_at_speed_zero(cdm, expected):
    merged = merge(cdm, CAUTION_SPEED, (S, 1.0), unknown=True)  # the stale one is ignored
    assert (merged.level, merged.speed, merged.decided_by) == expected


def _seen(level, speed, camera="cam-1"):
    return SeparationSeen(Separation(level=level, speed_scale=speed, reason="x"), camera, "e")


def test_freshest_never_a_stale_one():
    seps = {
        "cam-1": Observed(_seen(S, 1.0, "cam-1"), T0 - 1.0, "a"),
        "cam-2": Observed(_seen(D, 0.0, "cam-2"), T0 - 5.0, "b"),  # stale at 2 s
    }
    assert freshest(seps, T0, 2.0).prediction_id == "a"
    seps["cam-2"] = Observed(_seen(D, 0.0, "cam-2"), T0 - 0.5, "b")
    assert freshest(seps, T0, 2.0).prediction_id == "b"  # the newer one wins, not the worse
    seps["cam-2"] = Observed(_seen(S, 1.0, "cam-2"), T0 - 0.1, "b")
    assert freshest(seps, T0, 2.0).prediction_id == "b"
    assert freshest(seps, T0 + 10, 2.0) is None


def test_freshest_ties_go_to_the_more_severe():
    seps = {
        "cam-1": Observed(_seen(C, 0.5, "cam-1"), T0, "a"),
        "cam-2": Observed(_seen(S, 1.0, "cam-2"), T0, "b"),
    }
    assert freshest(seps, T0, 2.0).prediction_id == "a"


# --- through derive --------------------------------------------------------------------


def sep(level="safe", speed=1.0, **kw):
    body = {
        "level": level,
        "speed_scale": speed,
        "separation_m": 1.5,
        "protective_m": 1.04,
        "closest": {"human_part": "head", "robot_link": "panda_link5"},
        "reason": "separation",
    }
    body.update(kw)
    return body


def test_a_cell_without_separations_is_decided_as_before():
    s = planned_state()
    d = derive(s, ctx(), T0)
    assert d.command.kind is CommandKind.MOVE and d.command.speed_scale == 1.0
    assert d.basis.decided_by is None
    assert d.basis.separation is None and d.basis.separation_unknown is None


def test_a_passing_cell_with_a_separation_danger_is_a_protective_stop():
    s = planned_state()
    feed(s, T0, safety="passing", separation=sep("danger", 0.0, separation_m=0.2))
    d = derive(s, ctx(), T0)
    assert d.safety_level is D
    assert d.command.kind is CommandKind.STOP and d.command.speed_scale == 0.0
    assert d.basis.reason is Reason.DANGER
    assert d.basis.decided_by is DecidedBy.SEPARATION
    assert d.basis.separation.level is D and d.basis.separation.separation_m == 0.2
    assert d.basis.separation.closest.robot_link == "panda_link5"
    assert d.basis.separation.camera_id == "cam-1" and d.basis.separation.edge_id == "e"
    assert d.basis.separation.prediction_id in d.basis.prediction_ids


def test_a_separation_caution_caps_the_speed():
    s = planned_state()
    feed(s, T0, safety="passing", separation=sep("caution", 0.7))
    d = derive(s, ctx(), T0)
    assert d.safety_level is C
    assert d.command.kind is CommandKind.MOVE and d.command.speed_scale == 0.7
    assert d.basis.decided_by is DecidedBy.SEPARATION


def test_the_cdm_still_decides_when_stricter():
    s = planned_state()
    feed(s, T0, safety="dangerous_observation", separation=sep("safe", 1.0))
    d = derive(s, ctx(), T0)
    assert d.command.kind is CommandKind.STOP and d.basis.decided_by is DecidedBy.CDM


def test_both_safe_is_both():
    s = planned_state()
    feed(s, T0, safety="passing", separation=sep())
    d = derive(s, ctx(), T0)
    assert d.command.speed_scale == 1.0 and d.basis.decided_by is DecidedBy.BOTH


def test_a_stale_separation_is_unknown_and_holds():
    s = planned_state(at=T0 - 1.5)
    feed(s, T0 - 1.5, safety="passing", separation=sep())
    # fresh perception without a separation keeps the cell alive; the separation ages
    feed(s, T0, camera="cam-2", safety="passing")
    d = derive(s, ctx(), T0 - 1.0)
    assert d.basis.decided_by is DecidedBy.BOTH
    # the separation's deadline is a freshness deadline of the cell
    assert d.next_change == pytest.approx(T0 - 1.5 + 2.0)
    d = derive(s, ctx(), T0 + 1.0)
    assert d.safety_level is C
    assert d.command.kind is CommandKind.HOLD and d.command.speed_scale == 0.0
    assert d.basis.reason is Reason.SEPARATION_UNKNOWN
    assert d.basis.separation_unknown is SeparationUnknown.STALE
    assert d.basis.separation is None and d.basis.decided_by is DecidedBy.SEPARATION


def test_unknown_under_a_cdm_danger_is_still_a_stop():
    s = CellState("cell-1", separation_seen=True)
    feed(s, T0, safety="dangerous_observation")
    d = derive(s, ctx(), T0)
    assert d.command.kind is CommandKind.STOP and d.basis.reason is Reason.DANGER
    assert d.basis.separation_unknown is SeparationUnknown.MISSING


def test_a_configured_cell_expects_a_separation_from_the_first_prediction():
    cell = CellConfig.model_validate({**ctx().cell.model_dump(), "separation": True})
    s = planned_state()
    d = derive(s, ctx(cell=cell), T0)
    assert d.command.kind is CommandKind.HOLD and d.basis.reason is Reason.SEPARATION_UNKNOWN
    assert d.basis.separation_unknown is SeparationUnknown.MISSING
    assert d.safety_level is C


def test_the_freshest_separation_of_the_cell_counts_not_the_worst():
    s = planned_state()
    feed(s, T0 - 0.5, camera="cam-1", safety="passing", separation=sep("caution", 0.4))
    feed(s, T0, camera="cam-2", safety="passing", separation=sep("safe", 1.0))
    d = derive(s, ctx(), T0)
    assert d.basis.separation.camera_id == "cam-2"
    assert d.command.speed_scale == 1.0
