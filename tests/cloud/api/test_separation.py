"""The edge's separation through the real app: merged with the CDM, said in the basis."""

from __future__ import annotations

from tests.cloud.conftest import EDGE, ROBOT_1, new_cell, post, prediction


def _separation(level: str, speed: float, distance: float) -> dict:
    return {
        "level": level,
        "speed_scale": speed,
        "separation_m": distance,
        "protective_m": 1.04,
        "closest": {"human_part": "hand_right", "robot_link": "panda_link6"},
        "reason": "separation",
    }


def test_a_passing_prediction_with_a_separation_danger_is_a_stop_decided_by_it(server):
    cell = "cell-1"
    with server.client(EDGE) as edge, server.client(ROBOT_1) as robot:
        plain = prediction(cell, action="part_picking", safety="passing")
        first = post(edge, plain).json()["instructions"][0]
        assert first["basis"]["decided_by"] is None  # an edge without separations: as before
        p = prediction(cell, "cam-2", action="robot_leaving", safety="passing")
        p["separation"] = _separation("danger", 0.0, 0.21)
        r = post(edge, p)
        assert r.status_code == 200, r.text
        inst = robot.get(f"/v1/cells/{cell}/instruction").json()
    assert inst["safety_level"] == "danger"
    assert inst["command"]["kind"] == "stop" and inst["command"]["speed_scale"] == 0.0
    basis = inst["basis"]
    assert basis["reason"] == "danger" and basis["safety_state"] == "passing"
    assert basis["decided_by"] == "separation"
    used = basis["separation"]
    assert used["level"] == "danger" and used["separation_m"] == 0.21
    assert used["closest"] == {"human_part": "hand_right", "robot_link": "panda_link6"}
    assert (used["prediction_id"], used["camera_id"], used["edge_id"]) == (
        p["id"],
        "cam-2",
        "edge-1",
    )
    assert p["id"] in basis["prediction_ids"]


def test_the_separation_caps_the_speed_of_a_move(server):
    cell = new_cell()
    with server.client(EDGE) as edge:
        post(edge, prediction(cell, action="part_picking", safety="passing"))
        p = prediction(cell, action="robot_leaving", safety="passing")
        p["separation"] = _separation("caution", 0.42, 1.2)
        inst = post(edge, p).json()["instructions"][0]
    assert inst["safety_level"] == "caution"
    assert inst["command"]["kind"] == "move" and inst["command"]["speed_scale"] == 0.42
    assert inst["basis"]["decided_by"] == "separation"
