"""The public surface of ``shared`` and the vocabularies are pinned: changing them changes
the wire, so it must be a deliberate edit of this test too."""

from datetime import UTC, datetime

import pydantic
import pytest

import shared
from shared import (
    Action,
    Basis,
    ContactType,
    ContactUnknown,
    ModelName,
    ModelRef,
    Prediction,
    PredictionBatch,
    Reason,
    SafetyState,
)
from shared.skeleton import AZURE_KINECT_JOINTS, AZURE_TO_NTU, NTU_EDGES, NUM_JOINTS, Joint
from shared.vocab import (
    COMMUNICATION_ACTIONS,
    NTU_CODES,
    PAPER_CODES,
    PRODUCTION_ACTIONS,
    DailyAction,
)


def test_every_exported_name_exists_and_nothing_private_leaks():
    for name in shared.__all__:
        assert hasattr(shared, name), name
    assert not [n for n in shared.__all__ if n.startswith("_")]


def test_vocabularies_are_the_design_labels_in_model_output_order():
    assert [a.value for a in Action] == [
        "part_picking", "bracket_fixing", "robot_guiding", "robot_leaving", "station_changing",
    ]  # fmt: skip
    assert [s.value for s in SafetyState] == [
        "passing", "observation", "dangerous_observation", "interaction", "fail",
    ]  # fmt: skip
    assert [c.value for c in ContactType] == [
        "no_contact", "intentional_link5", "intentional_link6",
        "incidental_link5", "incidental_link6",
    ]  # fmt: skip
    assert PAPER_CODES[Action.BRACKET_FIXING] == "A2"


def test_daily_actions_are_at_least_ten_ntu_like_labels_disjoint_from_the_assembly_actions():
    assert [a.value for a in DailyAction] == [
        "drink", "wave", "point", "sit_down", "stand_up", "walk", "clap", "pick_up",
        "phone_call", "check_watch", "bow", "cross_hands",
    ]  # fmt: skip
    assert not {a.value for a in DailyAction} & {a.value for a in Action}
    assert set(NTU_CODES) == set(DailyAction)
    codes = [c for c in NTU_CODES.values() if c is not None]
    assert len(codes) == len(set(codes)) and all(1 <= int(c[1:]) <= 60 for c in codes)


def test_production_and_communication_actions_partition_the_actions():
    assert set(Action) == PRODUCTION_ACTIONS | COMMUNICATION_ACTIONS
    assert not PRODUCTION_ACTIONS & COMMUNICATION_ACTIONS


def test_skeleton_graph_is_a_tree_over_25_joints_and_azure_map_is_complete():
    assert NUM_JOINTS == len(Joint) == 25
    assert len(NTU_EDGES) == 24  # a tree over 25 joints
    assert {j for e in NTU_EDGES for j in e} == set(range(25))
    assert set(AZURE_TO_NTU) == set(Joint)
    assert set(AZURE_TO_NTU.values()) <= set(AZURE_KINECT_JOINTS)
    assert len(set(AZURE_TO_NTU.values())) == 25


def _prediction(**kw):
    base = dict(
        id="p-1", cell_id="cell-1", camera_id="cam-1", edge_id="edge-1",
        captured_at=datetime(2026, 1, 1, tzinfo=UTC),
    )  # fmt: skip
    base.update(kw)
    return Prediction.model_validate(base)


def test_prediction_accepts_labels_and_refuses_unknown_ones():
    p = _prediction(action={"label": "robot_guiding", "confidence": 0.9})
    assert p.action.label is Action.ROBOT_GUIDING
    with pytest.raises(pydantic.ValidationError, match="action"):
        _prediction(action={"label": "dancing", "confidence": 0.9})


@pytest.mark.parametrize(
    "field,value",
    [
        ("captured_at", "2026-01-01T00:00:00"),  # no time zone: not RFC 3339
        ("operator_position", [0.0, float("nan"), 1.0]),
        ("operator_position", [0.0, 1.0]),
        ("id", ""),
        ("id", "x" * 129),
        ("cell_id", "cell/1"),
        ("safety", {"label": "passing", "confidence": 1.5}),
        ("unknown_field", 1),
    ],
)
def test_prediction_refuses_bad_fields(field, value):
    with pytest.raises(pydantic.ValidationError):
        _prediction(**{field: value})


def test_contact_may_be_unknown_with_a_reason_but_not_both_known_and_unknown():
    p = _prediction(contact_unknown="stale")
    assert p.contact is None and p.contact_unknown is ContactUnknown.STALE
    with pytest.raises(pydantic.ValidationError, match="exclude each other"):
        _prediction(contact={"label": "no_contact", "confidence": 0.9}, contact_unknown="missing")
    with pytest.raises(pydantic.ValidationError, match="contact_unknown"):
        _prediction(contact_unknown="no_contact")  # not a reason: a class of the network


def test_the_fields_added_in_issue_8_are_optional_so_older_writers_stay_valid():
    old = {"predictions": [_prediction().model_dump(mode="json", exclude={"contact_unknown"})]}
    batch = PredictionBatch.model_validate(old)
    assert batch.sent_at is None and batch.predictions[0].contact_unknown is None
    sent = PredictionBatch.model_validate({**old, "sent_at": "2026-01-01T00:00:01Z"})
    assert sent.sent_at == datetime(2026, 1, 1, 0, 0, 1, tzinfo=UTC)
    with pytest.raises(pydantic.ValidationError, match="sent_at"):
        PredictionBatch.model_validate({**old, "sent_at": 1767225601.0})  # a number: not RFC 3339
    basis = Basis(reason=Reason.STALE)
    assert basis.contact_unknown is None and basis.robots == {}


# ---- provenance -----------------------------------------------------------------------------
_FUSION = {"name": "fusion", "version": "edge-v1-int8", "sha256": "0123456789ab"}
_SAFETY = {"name": "safety", "version": "edge-v1-int8", "sha256": "abcdef012345"}
_CONTACT = {"name": "contact", "version": "edge-v1-fp32", "sha256": "fedcba987654"}
_ACTION = {"label": "part_picking", "confidence": 0.9}
_STATE = {"label": "passing", "confidence": 0.8}


def test_a_prediction_names_the_models_of_its_outputs():
    p = _prediction(
        action=_ACTION, safety=_STATE, contact={"label": "no_contact", "confidence": 0.7},
        models=[_FUSION, _SAFETY, _CONTACT],
    )  # fmt: skip
    assert p.model(ModelName.FUSION) == ModelRef.model_validate(_FUSION)
    assert p.model(ModelName.CONTACT).sha256 == "fedcba987654"
    assert Prediction.model_validate_json(p.model_dump_json()) == p
    # nobody in view: safety fail is a rule, no network spoke
    assert _prediction(safety={"label": "fail", "confidence": 1.0}, models=[]).models == []


@pytest.mark.parametrize(
    "sha",
    ["", "0123456789AB", "0123456789a", "0123456789abc", "0123456789ag", " 0123456789a", 12],
)
def test_a_model_ref_takes_exactly_twelve_lowercase_hex_digits(sha):
    with pytest.raises(pydantic.ValidationError, match="sha256"):
        ModelRef.model_validate({**_FUSION, "sha256": sha})


@pytest.mark.parametrize(
    "ref",
    [
        {**_FUSION, "name": "planner"},
        {**_FUSION, "version": ""},
        {**_FUSION, "version": "edge v1"},
        {**_FUSION, "extra": 1},
        {"name": "fusion", "sha256": "0123456789ab"},
    ],
)
def test_a_model_ref_refuses_bad_names_and_versions(ref):
    with pytest.raises(pydantic.ValidationError):
        ModelRef.model_validate(ref)


@pytest.mark.parametrize(
    "fields,match",
    [
        ({"action": _ACTION, "safety": _STATE, "models": []}, "action is set"),
        ({"action": _ACTION, "safety": _STATE, "models": [_FUSION]}, "no safety model"),
        ({"safety": _STATE, "models": [_FUSION, _SAFETY]}, "action is null"),
        (
            {"contact": {"label": "no_contact", "confidence": 0.7}, "models": []},
            "no contact model",
        ),
        ({"contact_unknown": "stale", "models": [_CONTACT]}, "contact is null"),
        ({"models": [_SAFETY]}, "safety is null"),
        ({"action": _ACTION, "safety": _STATE, "models": [_FUSION, _SAFETY, _FUSION]}, "twice"),
    ],
)
def test_provenance_must_match_the_outputs(fields, match):
    with pytest.raises(pydantic.ValidationError, match=match):
        _prediction(**fields)


def test_models_is_optional_so_older_edges_and_their_spools_stay_valid():
    old = _prediction(action=_ACTION, safety=_STATE)  # an older edge that names no models
    assert old.models is None and old.model(ModelName.FUSION) is None
    assert "models" not in old.model_dump(exclude_unset=True)
    basis = Basis(reason=Reason.STALE)
    assert basis.models == [] and basis.unattributed == []


def test_a_prediction_may_carry_the_separation_and_older_ones_stay_valid():
    from shared.messages import Separation, SeparationPair

    base = dict(id="e1:1:cam0:1", cell_id="c", camera_id="cam0", edge_id="e1",
                captured_at=datetime.now(UTC))  # fmt: skip
    assert Prediction(**base).separation is None
    separation = Separation(level="caution", speed_scale=0.4, separation_m=0.9,
                            protective_m=0.7, closest=SeparationPair(human_part="head",
                            robot_link="panda_link5"), reason="separation")  # fmt: skip
    p = Prediction(**base, separation=separation)
    assert Prediction.model_validate_json(p.model_dump_json()) == p
    for bad in (
        {"level": "safe", "speed_scale": 1.5, "reason": "x"},
        {"level": "loud", "speed_scale": 1.0, "reason": "x"},
        {"level": "safe", "speed_scale": 1.0, "reason": "x", "separation_m": -1.0},
        {"level": "safe", "speed_scale": 1.0, "reason": "x", "extra": 1},
        {"level": "safe", "speed_scale": 1.0, "reason": "Not a code"},
    ):
        with pytest.raises(pydantic.ValidationError):
            Separation.model_validate(bad)
