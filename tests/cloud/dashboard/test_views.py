"""What the cell view lists: the edges feeding a cell, and the diffs between versions."""

from __future__ import annotations

from datetime import UTC, datetime, timedelta

from cloud.dashboard.views import edges_of, examples_diff, rules_diff
from cloud.store import PredictionRecord
from shared.messages import Prediction
from tests.cloud.conftest import new_cell, post, prediction
from tests.cloud.dashboard.conftest import ADMIN, browser, edge_client

T0 = datetime(2026, 3, 1, 12, 0, tzinfo=UTC)


def _record(edge: str, camera: str, received_s: float, delay_s: float) -> PredictionRecord:
    received = T0 + timedelta(seconds=received_s)
    p = Prediction(id=f"{edge}-{camera}-{received_s}", cell_id="c", camera_id=camera,
                   edge_id=edge, captured_at=received - timedelta(seconds=delay_s))  # fmt: skip
    return PredictionRecord(p, received, True)


def test_edges_are_listed_with_their_cameras_and_the_newest_capture_to_receive_delay():
    edges = edges_of(
        [_record("e2", "cam-9", 1, 0.5), _record("e1", "cam-2", 3, 0.02),
         _record("e1", "cam-1", 2, 0.9)]
    )  # fmt: skip
    assert [e["edge_id"] for e in edges] == ["e1", "e2"]
    assert edges[0]["cameras"] == ["cam-1", "cam-2"] and edges[0]["predictions"] == 2
    assert edges[0]["last_received_at"] == (T0 + timedelta(seconds=3)).isoformat()
    assert round(edges[0]["capture_to_receive_ms"]) == 20  # of the newest, not the mean


def test_the_cell_detail_names_the_edges_and_the_predictions_of_the_current_instruction(live):
    cell = new_cell()
    edge = edge_client(live)
    a = prediction(cell, "cam-1", safety="passing")
    b = prediction(cell, "cam-2", safety="observation") | {"edge_id": "edge-2"}
    post(edge, a, b)
    detail = browser(live, ADMIN).get(f"/dashboard/api/cells/{cell}").json()
    assert [e["edge_id"] for e in detail["edges"]] == ["edge-1", "edge-2"]
    assert detail["summary"]["basis"]["cameras"].keys() == {"cam-1", "cam-2"}
    assert {a["id"], b["id"]} <= set(detail["current"]["predictions"])


def test_the_cell_detail_and_timeline_carry_the_separation_the_chart_plots(live):
    cell = new_cell()
    edge = edge_client(live)
    separation = {
        "level": "caution",
        "speed_scale": 0.4,
        "separation_m": 1.16,
        "protective_m": 1.04,
        "closest": {"human_part": "head", "robot_link": "panda_link5"},
        "reason": "separation",
    }
    p = prediction(cell, "cam-1", safety="passing") | {"separation": separation}
    post(edge, p)
    viewer = browser(live, ADMIN)
    detail = viewer.get(f"/dashboard/api/cells/{cell}").json()
    assert detail["current"]["predictions"][p["id"]]["separation"] == separation
    basis = detail["summary"]["basis"]
    assert basis["decided_by"] == "separation" and basis["separation"]["separation_m"] == 1.16
    timeline = viewer.get(f"/dashboard/api/cells/{cell}/timeline").json()
    (row,) = timeline["rows"]
    assert row["instruction"]["basis"]["separation"]["prediction_id"] == p["id"]
    assert timeline["predictions"][p["id"]]["separation"]["protective_m"] == 1.04


def test_a_rules_diff_names_each_changed_cell_in_vocabulary_order():
    old = {"no_contact": {"passing": "safe", "fail": "caution"}}
    new = {"no_contact": {"passing": "danger", "fail": "caution"}}
    assert rules_diff(old, new) == [
        {"contact": "no_contact", "state": "passing", "old": "safe", "new": "danger"}
    ]
    assert rules_diff(new, new) == []


def test_an_examples_diff_counts_repeated_examples():
    e = {"features": {"production_action": "part_picking", "communication_action": "robot_leaving"},
         "decision": "RP1"}  # fmt: skip
    assert examples_diff([e], [e, e]) == {"added": [e], "removed": []}
    assert examples_diff([e, e], []) == {"added": [], "removed": [e, e]}
