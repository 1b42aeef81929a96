"""One event stream per dashboard: a snapshot of every cell the viewer may see, then each
change of those cells (and nothing of the others), and for a cell view every instruction of
its cell with the predictions it rests on."""

from __future__ import annotations

import httpx

from tests.cloud.conftest import auth, new_cell, post, prediction
from tests.cloud.dashboard.conftest import (
    ADMIN,
    ROBOT_1,
    VIEWER_2,
    Events,
    browser,
    edge_client,
    start,
)


def _cells(data: dict) -> dict[str, dict]:
    return {c["cell_id"]: c for c in data["cells"]}


def test_the_snapshot_holds_every_visible_cell_and_a_no_data_stop_for_silent_ones(live):
    cell = new_cell()
    post(edge_client(live), prediction(cell, safety="passing"))
    admin = Events(browser(live, ADMIN), "/dashboard/api/stream")
    robot = Events(browser(live, ROBOT_1), "/dashboard/api/stream")
    try:
        seen = _cells(admin.next("snapshot"))
        assert seen[cell]["safety_level"] == "safe" and seen[cell]["perceived_at"] is not None
        mine = _cells(robot.next("snapshot"))
        assert list(mine) == ["cell-1"]  # its one cell, although it never reported
        assert mine["cell-1"]["basis"]["reason"] == "no_data"
        assert mine["cell-1"]["command"]["kind"] == "stop" and mine["cell-1"]["seq"] == 0
    finally:
        admin.close()
        robot.close()


def test_a_change_reaches_the_streams_that_may_see_the_cell_and_no_other(live):
    admin = Events(browser(live, ADMIN), "/dashboard/api/stream")
    viewer = Events(browser(live, VIEWER_2), "/dashboard/api/stream")
    try:
        admin.next("snapshot")
        viewer.next("snapshot")
        edge = edge_client(live)
        post(edge, prediction("cell-1", safety="dangerous_observation"))
        post(edge, prediction("cell-2", safety="passing"))
        change = admin.next("cells", where=lambda d: "cell-1" in _cells(d))
        assert _cells(change)["cell-1"]["safety_level"] == "danger"
        assert _cells(change)["cell-1"]["command"]["kind"] == "stop"
        seen = viewer.next("cells", where=lambda d: "cell-2" in _cells(d))
        assert set(_cells(seen)) == {"cell-2"}  # never cell-1
        assert "prediction_ids" not in _cells(seen)["cell-2"]["basis"]  # tiles stay small
    finally:
        admin.close()
        viewer.close()


def test_a_cell_view_gets_every_instruction_of_its_cell_with_its_predictions(live):
    cell = new_cell()
    events = Events(browser(live, ADMIN), f"/dashboard/api/stream?cell={cell}")
    try:
        events.next("snapshot")
        edge = edge_client(live)
        first = prediction(cell, "cam-1", safety="observation", action="part_picking")
        second = prediction(cell, "cam-2", safety="interaction", contact="no_contact")
        post(edge, first)
        post(edge, second)
        rows: list[dict] = []
        predictions: dict[str, dict] = {}
        while len(rows) < 2:
            focus = events.next("focus")
            rows += focus["rows"]
            predictions |= focus["predictions"]
        assert [r["instruction"]["seq"] for r in rows] == [1, 2]  # none skipped
        assert rows[1]["trigger"] == second["id"]
        assert set(rows[1]["instruction"]["basis"]["prediction_ids"]) <= set(predictions)
        got = predictions[first["id"]]
        assert got["action"] == {"label": "part_picking", "confidence": 0.9}
        assert got["applied"] is True and got["received_at"]
        assert rows[1]["latency_ms"]["receive"] >= 0
    finally:
        events.close()


def test_the_stream_ticks_with_the_server_clock_when_nothing_changes(live):
    events = Events(browser(live, VIEWER_2), "/dashboard/api/stream")
    try:
        events.next("snapshot")
        tick = events.next("tick", timeout=5)
        assert isinstance(tick["now"], float)
    finally:
        events.close()


def test_streams_beyond_the_limit_are_refused_with_503(tmp_path):
    server = start(tmp_path, dashboard_max_streams=1)
    try:
        first = Events(browser(server, ADMIN), "/dashboard/api/stream")
        first.next("snapshot")
        refused = browser(server, ADMIN).get("/dashboard/api/stream")
        assert refused.status_code == 503
        assert (
            "hrc_cloud_dashboard_streams_refused_total 1.0"
            in httpx.get(server.url + "/metrics", headers=auth(ADMIN)).text
        )
        first.close()
    finally:
        server.stop()


def test_a_cell_view_that_falls_behind_drops_its_oldest_rows_and_says_how_many():
    import asyncio

    from cloud.auth import Principal, Role
    from cloud.dashboard.feed import Subscriber
    from tests.cloud.test_store import _instruction

    async def offer() -> Subscriber:
        sub = Subscriber(Principal(Role.ADMIN, None, "a"), "cell-1", focus_limit=2)
        kept = [sub.offer(_instruction("cell-1", seq), "{}") for seq in (1, 2, 3)]
        assert kept == [True, True, False]
        return sub

    sub = asyncio.run(offer())
    assert [i.seq for i in sub.rows] == [2, 3] and sub.dropped == 1
    assert list(sub.dirty) == ["cell-1"]  # the tile keeps only the newest
