"""Freshness by capture time on the server's clock (DESIGN.md section 8): each batch's
``sent_at`` gives a per-edge clock offset (the minimum of received - sent_at over a window),
``captured_at`` is mapped onto the server's clock, old predictions are stored but never
applied, and ones from the future are refused."""

from __future__ import annotations

import time
from datetime import UTC, datetime, timedelta

import pytest

from cloud.clock import EdgeClocks, ServerClock
from tests.cloud.conftest import ADMIN, EDGE, EDGE_7, EDGE_CELL_1, auth, new_cell, prediction


def _post(client, *predictions, sent_at: datetime | None = None):
    body = {"predictions": list(predictions)}
    if sent_at is not None:
        body["sent_at"] = sent_at.isoformat()
    return client.post("/v1/predictions", json=body)


def _plan(cell, captured_at, **kw):
    return [
        prediction(cell, action="part_picking", safety="passing", captured_at=captured_at, **kw),
        prediction(cell, action="robot_leaving", safety="passing", captured_at=captured_at, **kw),
    ]


def _metric(client, line: str) -> float:
    for row in client.get("/metrics", headers=auth(ADMIN)).text.splitlines():
        if row.startswith(line + " "):
            return float(row.split()[-1])
    return 0.0


def test_a_prediction_captured_an_hour_ago_is_stored_but_never_applied(server):
    # The probe: a spool backlog from an hour ago was applied and reported fresh.
    cell = new_cell()
    now = datetime.now(UTC)
    with server.client(EDGE) as c:
        r = _post(c, *_plan(cell, now - timedelta(hours=1)), sent_at=now)
    assert r.status_code == 200, r.text
    body = r.json()
    assert (body["accepted"], body["old"]) == (2, 2)
    inst = body["instructions"][0]
    assert inst["command"]["kind"] == "stop" and inst["basis"]["reason"] in ("no_data", "stale")
    with server.client(ADMIN) as c:
        audit = c.get(f"/v1/cells/{cell}/predictions").json()["predictions"]
        assert [(a["applied"], a["status"]) for a in audit] == [(False, "old"), (False, "old")]
        assert 'hrc_cloud_predictions_total{result="old"}' in c.get("/metrics").text


def test_a_prediction_stamped_a_day_ahead_is_refused_and_the_real_danger_is_applied(server):
    # The probe: a prediction a day ahead made the camera's later real dangerous_observation
    # "late", so the instruction stayed safe/move.
    cell = new_cell()
    now = datetime.now(UTC)
    ahead = prediction(cell, safety="passing", captured_at=now + timedelta(days=1))
    with server.client(EDGE) as c:
        assert (
            _post(c, *_plan(cell, now), sent_at=now).json()["instructions"][0]["command"]["kind"]
            == "move"
        )
        r = _post(c, ahead, sent_at=now)
        assert r.status_code == 422
        assert [e["loc"] for e in r.json()["detail"]] == [["body", "predictions", 0, "captured_at"]]
        assert "future" in r.json()["detail"][0]["msg"]
        danger = prediction(cell, safety="dangerous_observation", captured_at=datetime.now(UTC))
        inst = _post(c, danger, sent_at=datetime.now(UTC)).json()["instructions"][0]
    assert inst["command"]["kind"] == "stop" and inst["basis"]["reason"] == "danger"
    with server.client(None) as c:
        assert _metric(c, 'hrc_cloud_predictions_refused_total{reason="future"}') >= 1


def test_an_edge_clock_an_hour_behind_is_corrected_by_sent_at(server):
    cell = new_cell()
    edge_now = datetime.now(UTC) - timedelta(hours=1)  # the edge's clock is wrong, not old
    with server.client(EDGE) as c:
        r = _post(c, *_plan(cell, edge_now, edge_id="edge-behind"), sent_at=edge_now)
        body = r.json()
        assert (body["accepted"], body["old"]) == (2, 0)
        assert body["instructions"][0]["command"]["kind"] == "move"
        # from the same edge, a backlog an hour older than its clock is old
        backlog = _plan(cell, edge_now - timedelta(hours=1), edge_id="edge-behind")
        assert _post(c, *backlog, sent_at=edge_now).json()["old"] == 2


def test_an_edge_clock_ahead_is_corrected_too_so_its_predictions_are_not_future(server):
    cell = new_cell()
    edge_now = datetime.now(UTC) + timedelta(minutes=10)
    with server.client(EDGE) as c:
        r = _post(c, *_plan(cell, edge_now, edge_id="edge-ahead"), sent_at=edge_now)
    assert r.status_code == 200, r.text
    assert r.json()["instructions"][0]["command"]["kind"] == "move"


def test_a_batch_without_sent_at_is_taken_at_offset_0_and_counted(server):
    cell = new_cell()
    with server.client(EDGE) as c, server.client(None) as anon:
        before = _metric(anon, "hrc_cloud_batches_without_sent_at_total")
        r = _post(c, *_plan(cell, datetime.now(UTC)))
        assert r.json()["instructions"][0]["command"]["kind"] == "move"
        assert _metric(anon, "hrc_cloud_batches_without_sent_at_total") == before + 1
        # offset 0: an edge clock ten minutes ahead is now the future
        ahead = prediction(
            cell, safety="passing", captured_at=datetime.now(UTC) + timedelta(minutes=10)
        )
        assert _post(c, ahead).status_code == 422


def _offset_of(client, edge: str) -> float | None:
    line = f'hrc_cloud_edge_clock_offset_seconds{{edge="{edge}"}}'
    for row in client.get("/metrics").text.splitlines():
        if row.startswith(line + " "):
            return float(row.split()[-1])
    return None


@pytest.mark.parametrize(
    ("token", "cell"),
    [(EDGE_7, None), (EDGE_CELL_1, "cell-not-allowed")],
    ids=["another-edge-id", "a-cell-not-allowed"],
)
def test_a_refused_batch_leaves_the_named_edges_clock_alone(server, token, cell):
    # A token posting as another edge (or for a cell it may not post for) with sent_at 30 s
    # ahead: were its sample kept, that edge's offset would drop by 30 s and every one of its
    # predictions would look 30 s old (a stop) until the window forgot the sample.
    cell = cell or new_cell()
    victim = f"edge-victim-{new_cell()}"
    own = new_cell()
    with server.client(EDGE) as c, server.client(token) as forger, server.client() as admin:
        now = datetime.now(UTC)
        assert _post(c, *_plan(own, now, edge_id=victim), sent_at=now).json()["old"] == 0
        before = _offset_of(admin, victim)
        assert before is not None and abs(before) < 5.0
        forged = prediction(cell, safety="passing", edge_id=victim)
        r = _post(forger, forged, sent_at=datetime.now(UTC) + timedelta(seconds=30))
        assert r.status_code == 422, r.text
        assert _offset_of(admin, victim) == before
        now = datetime.now(UTC)
        body = _post(c, *_plan(own, now, edge_id=victim), sent_at=now).json()
        assert (body["accepted"], body["old"]) == (2, 0)
        assert body["instructions"][0]["command"]["kind"] == "move"


def test_a_previewed_offset_is_not_recorded():
    clocks = EdgeClocks()
    assert clocks.offset("e", 100.0, 100.5) == pytest.approx(0.5)
    assert clocks.offset("e", 130.0, 100.6, record=False) == pytest.approx(-29.4)
    assert clocks.snapshot() == {"e": pytest.approx(0.5)}
    assert clocks.offset("e", 101.0, 101.6) == pytest.approx(0.5)


# ---- the offset estimate ---------------------------------------------------------------------


def test_the_offset_is_the_minimum_of_received_minus_sent_over_the_window():
    clocks = EdgeClocks(window_samples=4)
    assert clocks.offset("e", 100.0, 130.5) == pytest.approx(30.5)
    assert clocks.offset("e", 101.0, 131.2) == pytest.approx(30.2)  # less delay: lower
    assert clocks.offset("e", 102.0, 132.9) == pytest.approx(30.2)  # more delay: kept
    assert clocks.offset("other", 100.0, 100.0) == 0.0  # per edge
    for t in range(3):  # the low sample leaves the window of 4
        clocks.offset("e", 103.0 + t, 133.4 + t)
    assert clocks.offset("e", 106.0, 136.4) == pytest.approx(30.4)


def test_a_batch_without_sent_at_has_offset_0_and_leaves_the_estimate_alone():
    clocks = EdgeClocks()
    clocks.offset("e", 100.0, 110.0)
    assert clocks.offset("e", None, 111.0) == 0.0
    assert clocks.offset("e", 101.0, 111.5) == pytest.approx(10.0)


def test_an_edge_clock_stepping_back_is_adopted_after_a_few_samples_not_a_whole_window():
    clocks = EdgeClocks(window_samples=1000, step=1.0, step_samples=3)
    for t in range(10):
        clocks.offset("e", 100.0 + t, 100.01 + t)
    # the edge clock steps back by 10 s: received - sent jumps by +10 s
    assert clocks.offset("e", 100.0, 120.01) == pytest.approx(0.01)
    assert clocks.offset("e", 101.0, 121.01) == pytest.approx(0.01)
    assert clocks.offset("e", 102.0, 122.01) == pytest.approx(20.01)  # adopted
    assert clocks.steps == 1


def test_the_number_of_edges_tracked_is_bounded():
    clocks = EdgeClocks(max_edges=2)
    for e in ("a", "b", "c"):
        clocks.offset(e, 0.0, 5.0)
    assert len(clocks) == 2
    assert clocks.offset("a", None, 6.0) == 0.0


def test_a_sent_at_millennia_ahead_maps_old_captures_to_old_not_to_an_error(server):
    # (found by schemathesis: the offset put the capture time before year 1)
    cell = new_cell()
    p = prediction(cell, safety="passing", captured_at=datetime(964, 2, 7, tzinfo=UTC))
    with server.client(EDGE) as c:
        r = _post(c, p, sent_at=datetime(5230, 12, 28, tzinfo=UTC))
    assert r.status_code == 200, r.text
    assert r.json()["old"] == 1


def test_the_server_clock_ignores_steps_of_the_wall_clock():
    wall, mono = [1000.0], [5.0]
    clock = ServerClock(wall=lambda: wall[0], mono=lambda: mono[0])
    assert clock() == 1000.0  # epoch seconds: the wall clock at start
    wall[0] -= 10.0  # stepped back
    mono[0] += 1.0
    assert clock() == 1001.0
    wall[0] += 3600.0  # and forward
    mono[0] += 1.0
    assert clock() == 1002.0


def test_a_backward_step_of_the_servers_wall_clock_makes_no_old_perception_fresh(
    server, monkeypatch
):
    cell = new_cell()
    captured = datetime.now(UTC) - timedelta(seconds=10.5)  # older than stale_after (5 s)
    real = time.time
    monkeypatch.setattr(time, "time", lambda: real() - 10.0)  # the server's clock steps back
    with server.client(EDGE) as c:
        # an edge without sent_at: its captured_at is taken as it is on the server's clock
        r = _post(c, prediction(cell, safety="passing", captured_at=captured))
    assert r.status_code == 200, r.text
    assert r.json()["old"] == 1  # 10.5 s old, as on the server's clock before the step
    assert r.json()["instructions"][0]["basis"]["reason"] == "no_data"
