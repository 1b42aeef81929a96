"""Restarts: a new server on the same database keeps predictions, examples, rule and tree
versions, and numbers every cell's instructions in a new owner epoch (seq = epoch * 2**32 +
n, strictly increasing); a repeated id stays a duplicate across the restart."""

from __future__ import annotations

import itertools

from cloud.store import Store
from tests.cloud.conftest import EDGE, ROBOT_1, post, prediction


def test_everything_survives_a_restart_and_seq_continues(make_server, database_url):
    first = make_server(database_url=database_url)
    sent = [
        prediction("cell-1", action="part_picking", safety="passing"),
        prediction("cell-1", action="robot_guiding", safety="passing"),
    ]
    with first.client(EDGE) as edge, first.client() as admin:
        inst = post(edge, *sent).json()["instructions"][0]
        assert inst["plan"] == "RP2"
        rules = admin.get("/v1/cdm/rules").json()["rules"]
        rules["no_contact"]["passing"] = "caution"
        assert admin.put("/v1/cdm/rules", json={"rules": rules}).status_code == 200
        examples = admin.get("/v1/planner/tree").json()["examples"][:4]
        assert admin.put("/v1/planner/examples", json={"examples": examples}).status_code == 200
        before = admin.get("/v1/cells/cell-1/instruction").json()
        tree_before = admin.get("/v1/planner/tree").json()
    first.stop()

    second = make_server(database_url=database_url)
    with second.client(EDGE) as edge, second.client() as admin, second.client(ROBOT_1) as robot:
        after = robot.get("/v1/cells/cell-1/instruction").json()
        # no perception since the restart: a stop, numbered in the next owner epoch
        assert after["seq"] == (1 << 32) + 1 > before["seq"]
        assert after["basis"]["reason"] == "stale" and after["command"]["kind"] == "stop"
        assert admin.get("/v1/cdm/rules").json() == {"version": 2, "rules": rules}
        assert admin.get("/v1/planner/tree").json() == tree_before
        assert tree_before["version"] == 2
        audit = admin.get("/v1/cells/cell-1/predictions").json()["predictions"]
        assert [a["prediction"]["id"] for a in audit] == [sent[1]["id"], sent[0]["id"]]
        again = post(edge, sent[0]).json()
        assert (again["accepted"], again["duplicates"]) == (0, 1)
        fresh = post(edge, prediction("cell-1", safety="passing")).json()["instructions"][0]
        assert fresh["seq"] == after["seq"] + 1
        assert fresh["basis"]["rules_version"] == 2 and fresh["basis"]["tree_version"] == 2
        assert fresh["safety_level"] == "caution"  # the replaced rules decide
    second.stop()

    store = Store(database_url)
    try:
        assert store.versions() == ([1, 2], [1, 2])
        assert store.count_predictions() == 3
    finally:
        store.close()


def test_seq_never_repeats_over_several_restarts(make_server, database_url):
    seqs = []
    for _ in range(3):
        live = make_server(database_url=database_url)
        with live.client(EDGE) as edge, live.client() as admin:
            seqs.append(admin.get("/v1/cells/cell-1/instruction").json()["seq"])
            seqs.append(
                post(edge, prediction("cell-1", safety="passing")).json()["instructions"][0]["seq"]
            )
        live.stop()
    assert seqs[0] == 0  # never reported yet: no_data
    assert all(a < b for a, b in itertools.pairwise(seqs))  # each restart: a new stop
