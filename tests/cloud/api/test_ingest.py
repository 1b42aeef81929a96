"""POST /v1/predictions: idempotency, limits (413), invalid bodies (422), the audit trail."""

from __future__ import annotations

import json
from datetime import UTC, datetime, timedelta

import pytest

from tests.cloud.conftest import EDGE, new_cell, post, prediction
from tests.polling import wait_until


def test_a_repeated_id_in_the_batch_and_across_batches_is_a_duplicate_and_changes_nothing(
    server,
):
    cell = new_cell()
    first = prediction(cell, action="part_picking", safety="passing")
    with server.client(EDGE) as c:
        r = post(c, first, first)
        assert r.json()["accepted"] == 1 and r.json()["duplicates"] == 1
        seq = r.json()["instructions"][0]["seq"]
        # same id, different content: still a duplicate; the state keeps the first
        again = {**first, "safety": {"label": "dangerous_observation", "confidence": 1.0}}
        r = post(c, again)
        assert (r.json()["accepted"], r.json()["duplicates"]) == (0, 1)
        inst = r.json()["instructions"][0]
        assert inst["seq"] == seq
        assert inst["basis"]["safety_state"] == "passing"
    with server.client() as c:
        audit = c.get(f"/v1/cells/{cell}/predictions").json()["predictions"]
    assert [a["prediction"]["id"] for a in audit] == [first["id"]]
    assert audit[0]["prediction"]["safety"]["label"] == "passing"


def test_the_reply_names_the_current_instruction_of_every_cell_in_the_batch(server):
    a, b = new_cell(), new_cell()
    with server.client(EDGE) as c:
        r = post(c, prediction(a, safety="passing"), prediction(b, safety="passing"))
    assert [i["cell_id"] for i in r.json()["instructions"]] == [a, b]


def test_audit_trail_is_newest_first_with_server_receive_times_and_limit(server):
    cell = new_cell()
    ids = []
    with server.client(EDGE) as c:
        for _ in range(3):
            p = prediction(cell, safety="passing")
            ids.append(p["id"])
            post(c, p)
    with server.client() as c:
        audit = c.get(f"/v1/cells/{cell}/predictions", params={"limit": 2}).json()
    assert [a["prediction"]["id"] for a in audit["predictions"]] == ids[::-1][:2]
    received = [datetime.fromisoformat(a["received_at"]) for a in audit["predictions"]]
    assert received[0] >= received[1]
    assert abs(received[0] - datetime.now(UTC)) < timedelta(minutes=1)


def test_the_audit_trail_pages_back_to_the_first_prediction_without_repeats(server):
    cell = new_cell()
    with server.client(EDGE) as c:
        ids = []
        for _ in range(5):
            p = prediction(cell, safety="passing")
            ids.append(p["id"])
            post(c, p)
    seen, before, pages = [], None, 0
    with server.client() as c:
        while True:
            params = {"limit": 2} | ({"before": before} if before else {})
            page = c.get(f"/v1/cells/{cell}/predictions", params=params).json()
            seen += [a["prediction"]["id"] for a in page["predictions"]]
            pages += 1
            before = page["next_before"]
            if before is None:
                break
            with server.client(EDGE) as e:  # a newer one arriving meanwhile shifts nothing
                post(e, prediction(cell, safety="passing"))
    assert seen == ids[::-1] and pages == 3


def test_a_late_prediction_is_stored_but_not_applied(server):
    cell = new_cell()
    now = datetime.now(UTC)
    newer = prediction(cell, safety="passing", captured_at=now)
    older = prediction(cell, safety="dangerous_observation", captured_at=now - timedelta(seconds=1))
    with server.client(EDGE) as c:
        post(c, newer)
        r = post(c, older).json()
    assert (r["accepted"], r["late"]) == (1, 1)
    assert r["instructions"][0]["basis"]["safety_state"] == "passing"
    # The late mark is an owed write (docs/cloud.md, "Stops from memory"): stored with the
    # next batch or after a 50 ms linger, so the audit may show it a moment after the reply.
    expected = [(older["id"], False), (newer["id"], True)]
    with server.client() as c:

        def audit() -> list:
            rows = c.get(f"/v1/cells/{cell}/predictions").json()["predictions"]
            return [(a["prediction"]["id"], a["applied"]) for a in rows]

        wait_until(lambda: audit() == expected, timeout=5.0)


def test_more_than_1000_predictions_is_413_not_422(server):
    cell = new_cell()
    with server.client(EDGE) as c:
        r = post(c, *[prediction(cell) for _ in range(1001)])
        assert r.status_code == 413
        assert "1000" in r.json()["detail"]
        assert post(c, *[prediction(cell) for _ in range(1000)]).json()["accepted"] == 1000


def test_a_body_over_the_size_limit_is_413(make_server):
    live = make_server(max_body_bytes=4096)
    cell = new_cell()
    with live.client(EDGE) as c:
        r = post(c, *[prediction(cell) for _ in range(40)])
        assert r.status_code == 413
        assert post(c, prediction(cell)).status_code == 200  # the service goes on
    with live.client() as c:
        assert 'hrc_cloud_requests_rejected_total{status="413"} 1.0' in c.get("/metrics").text


@pytest.mark.parametrize(
    "change,field",
    [
        ({"action": {"label": "dancing", "confidence": 0.5}}, "action"),
        ({"safety": {"label": "passing", "confidence": 1.5}}, "confidence"),
        ({"contact": {"label": "hug", "confidence": 0.5}}, "contact"),
        ({"captured_at": "2026-01-01T00:00:00"}, "captured_at"),  # no offset
        ({"captured_at": "yesterday"}, "captured_at"),
        ({"operator_position": [1.0, 2.0]}, "operator_position"),
        ({"id": ""}, "id"),
        ({"id": "x" * 129}, "id"),
        ({"id": "a\u0000b"}, "id"),  # no control characters (PostgreSQL refuses NUL)
        ({"captured_at": "0001-01-01T00:00:00+01:00"}, "captured_at"),  # no UTC form
        ({"cell_id": "cell/../1"}, "cell_id"),
        ({"colour": "red"}, "colour"),
        ({"contact_threshold": "maybe"}, "contact_threshold"),
    ],
)
def test_invalid_predictions_are_422_naming_the_field(server, change, field):
    p = {**prediction(new_cell()), **change}
    with server.client(EDGE) as c:
        r = post(c, p)
    assert r.status_code == 422
    locs = [e["loc"] for e in r.json()["detail"]]
    assert any(field in map(str, loc) for loc in locs), locs
    assert all("input" not in e for e in r.json()["detail"])  # bodies are not echoed


@pytest.mark.parametrize(
    "content",
    [
        b"{not json",
        b"[]",
        b'{"predictions": []}',
        b'{"predictions": "x"}',
        b"",
        b"\xff\xfe",
        b"\x8f\x06\xa4\x04Ml>\xc0",  # not UTF-8 at all
    ],
)
def test_malformed_bodies_are_422_and_the_service_goes_on(server, content):
    with server.client(EDGE) as c:
        r = c.post("/v1/predictions", content=content, headers={"Content-Type": "application/json"})
        assert r.status_code == 422, r.text
        assert post(c, prediction(new_cell())).status_code == 200


def test_nan_in_operator_position_is_refused(server):
    body = json.dumps({"predictions": [prediction(new_cell(), position=[0.0, 1.0, 2.0])]})
    body = body.replace("1.0", "NaN")
    with server.client(EDGE) as c:
        r = c.post("/v1/predictions", content=body, headers={"Content-Type": "application/json"})
    assert r.status_code == 422
