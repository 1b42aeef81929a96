"""P1 table V through the API: the tree, decisions, retraining, and plans in instructions."""

from __future__ import annotations

import json

import pytest

from tests.cloud.conftest import EDGE, ROBOT_1, new_cell, post, prediction

# P1 table V, row 3's "Bracket fixing (A3)" read as A2 (DESIGN.md section 8).
TABLE_V = [
    ("part_picking", "robot_leaving", "RP1"),
    ("part_picking", "robot_guiding", "RP2"),
    ("bracket_fixing", "robot_guiding", "RP2"),
    ("bracket_fixing", "robot_leaving", "RP1"),
    ("station_changing", "robot_guiding", "RP3"),
    ("station_changing", "robot_leaving", "RP1"),
]


def _features(p, c):
    return {"production_action": p, "communication_action": c}


@pytest.mark.parametrize("production,communication,plan", TABLE_V)
def test_decide_reproduces_every_row_of_table_v(server, production, communication, plan):
    with server.client(ROBOT_1) as c:
        r = c.post("/v1/planner/decide", json={"features": _features(production, communication)})
    assert r.status_code == 200, r.text
    body = r.json()
    assert body["decision"] == plan
    assert all(step["matched"] for step in body["path"])


def test_built_in_tree_is_trained_on_table_v_and_splits_on_communication_first(server):
    with server.client() as c:
        body = c.get("/v1/planner/tree").json()
    assert body["version"] == 1
    assert sorted(
        (e["features"]["production_action"], e["features"]["communication_action"], e["decision"])
        for e in body["examples"]
    ) == sorted(TABLE_V)
    tree = body["tree"]
    # gain(communication) = 1.0 bit > gain(production) = 0.459 bit on table V
    assert tree["attribute"] == "communication_action"
    assert tree["branches"]["robot_leaving"] == {"decision": "RP1"}
    assert tree["default"] == "RP1"  # 3 of 6 rows
    guiding = tree["branches"]["robot_guiding"]
    assert guiding["attribute"] == "production_action"
    assert guiding["default"] == "RP2"


def test_a_missing_feature_gives_no_decision_not_the_nodes_majority(server):
    with server.client() as c:
        r = c.post(
            "/v1/planner/decide", json={"features": {"communication_action": "robot_guiding"}}
        )
    body = r.json()
    assert body["decision"] is None  # the tree's default (RP2) would be a guess
    assert body["path"][-1] == {"attribute": "production_action", "value": None, "matched": False}


# Three examples: the root splits on production (gain tie, first in order), so station
# changing (A5) is a value the tree has never seen; its majority would be RP1 (a move).
PARTIAL = [
    ("part_picking", "robot_guiding", "RP2"),
    ("bracket_fixing", "robot_guiding", "RP3"),
    ("part_picking", "robot_leaving", "RP1"),
]


def test_a_path_that_ends_in_an_unseen_value_holds_instead_of_the_majority_plan(make_server):
    live = make_server()
    examples = [{"features": _features(p, c), "decision": d} for p, c, d in PARTIAL]
    with live.client(EDGE) as edge, live.client() as admin:
        assert admin.put("/v1/planner/examples", json={"examples": examples}).status_code == 200
        decided = admin.post(
            "/v1/planner/decide", json={"features": _features("station_changing", "robot_leaving")}
        ).json()
        assert decided["decision"] is None
        step = {"attribute": "production_action", "value": "station_changing", "matched": False}
        assert decided["path"] == [step]
        inst = _instruction_after(edge, "cell-1", "station_changing", "robot_leaving")
    assert inst["plan"] is None
    assert inst["command"]["kind"] == "hold" and inst["command"]["speed_scale"] == 0.0
    assert inst["basis"]["reason"] == "no_plan"


def test_put_examples_retrains_a_new_version(make_server):
    live = make_server()
    examples = [
        {"features": _features(p, c), "decision": "RP3" if c == "robot_guiding" else "RP1"}
        for p, c, _ in TABLE_V
    ]
    with live.client() as c:
        r = c.put("/v1/planner/examples", json={"examples": examples})
        assert r.status_code == 200, r.text
        assert r.json()["version"] == 2
        assert r.json()["tree"] == {
            "attribute": "communication_action",
            "branches": {
                "robot_guiding": {"decision": "RP3"},
                "robot_leaving": {"decision": "RP1"},
            },
            "default": "RP1",
        }
        d = c.post(
            "/v1/planner/decide", json={"features": _features("part_picking", "robot_guiding")}
        )
        assert d.json() == {
            "decision": "RP3",
            "path": [
                {"attribute": "communication_action", "value": "robot_guiding", "matched": True}
            ],
            "tree_version": 2,
        }


def _example(features, decision="RP1"):
    return {"features": features, "decision": decision}


@pytest.mark.parametrize(
    "example,field",
    [
        (_example(_features("dancing", "robot_guiding")), "production_action"),
        # a communication action is not a production action
        (_example(_features("robot_guiding", "robot_guiding")), "production_action"),
        (_example(_features("part_picking", "robot_guiding"), "RP9"), "decision"),
        (_example({"production_action": "part_picking"}), "communication_action"),
        (_example({**_features("part_picking", "robot_guiding"), "mood": "x"}), "mood"),
    ],
)
def test_put_examples_refuses_unknown_labels_and_features_with_422(make_server, example, field):
    live = make_server()
    with live.client() as c:
        r = c.put("/v1/planner/examples", json={"examples": [example]})
        assert r.status_code == 422
        assert any(field in map(str, e["loc"]) for e in r.json()["detail"]), r.json()
        assert c.get("/v1/planner/tree").json()["version"] == 1


def test_put_examples_refuses_an_empty_list(server):
    with server.client() as c:
        assert c.put("/v1/planner/examples", json={"examples": []}).status_code == 422


def _instruction_after(c, cell, production, communication, **kw):
    r = post(
        c,
        prediction(cell, action=production, safety="passing"),
        prediction(cell, action=communication, safety="passing", **kw),
    )
    assert r.status_code == 200, r.text
    (inst,) = r.json()["instructions"]
    return inst


def test_instructions_carry_table_v_plans_with_the_cells_targets(make_server, tmp_path):
    cells = tmp_path / "cells.json"
    cells.write_text(
        json.dumps(
            {"cells": {"cell-1": {"tool_storage": {"x": 4.0, "y": -1.0, "theta": 3.14},
                                  "handover": {"x": 1.0, "y": 2.0, "theta": 0.5},
                                  "follow_distance": 0.7}}}
        )
    )  # fmt: skip
    live = make_server(cells_file=cells)
    with live.client(EDGE) as c:
        inst = _instruction_after(c, "cell-1", "part_picking", "robot_leaving")
        assert inst["plan"] == "RP1"
        assert inst["command"] == {
            "kind": "move", "target": {"x": 4.0, "y": -1.0, "theta": 3.14},
            "speed_scale": 1.0, "follow_distance": None,
        }  # fmt: skip
        inst = _instruction_after(c, "cell-1", "bracket_fixing", "robot_guiding")
        assert inst["plan"] == "RP2"
        assert inst["command"]["target"] == {"x": 1.0, "y": 2.0, "theta": 0.5}
        inst = _instruction_after(
            c, "cell-1", "station_changing", "robot_guiding", position=[2.5, 3.5, 0.9]
        )
        assert inst["plan"] == "RP3"
        assert inst["command"] == {
            "kind": "follow", "target": {"x": 2.5, "y": 3.5, "theta": 0.0},
            "speed_scale": 1.0, "follow_distance": 0.7,
        }  # fmt: skip
        assert inst["basis"]["production_action"] == "station_changing"
        assert inst["basis"]["communication_action"] == "robot_guiding"
        assert inst["basis"]["tree_version"] == 1


def test_follow_without_a_known_operator_position_holds(server):
    cell = new_cell()
    with server.client(EDGE) as c:
        inst = _instruction_after(c, cell, "station_changing", "robot_guiding")
    assert inst["plan"] == "RP3"
    assert inst["command"]["kind"] == "hold" and inst["command"]["speed_scale"] == 0.0
    assert inst["basis"]["reason"] == "no_plan"


def test_without_a_communication_action_the_robot_holds(server):
    cell = new_cell()
    with server.client(EDGE) as c:
        r = post(c, prediction(cell, action="part_picking", safety="passing"))
    inst = r.json()["instructions"][0]
    assert inst["plan"] is None
    assert inst["command"] == {"kind": "hold", "target": None, "speed_scale": 0.0,
                               "follow_distance": None}  # fmt: skip
    assert inst["basis"]["reason"] == "no_plan"


def test_retrained_examples_change_the_plans_of_live_cells(make_server):
    live = make_server()
    with live.client(EDGE) as edge, live.client() as admin:
        inst = _instruction_after(edge, "cell-1", "part_picking", "robot_guiding")
        assert inst["plan"] == "RP2"
        examples = [{"features": _features(p, c), "decision": "RP1"} for p, c, _ in TABLE_V]
        assert admin.put("/v1/planner/examples", json={"examples": examples}).status_code == 200
        now = admin.get("/v1/cells/cell-1/instruction").json()
    assert now["plan"] == "RP1"
    assert now["seq"] == inst["seq"] + 1
    assert now["basis"]["tree_version"] == 2
