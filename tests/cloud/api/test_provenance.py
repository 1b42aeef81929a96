"""Provenance through the real service and database: an instruction's basis names
the models of the predictions it rests on, the audit trail shows them, and a prediction that
names none (an older edge) is accepted but shows as unattributed and is counted."""

from __future__ import annotations

import json

from tests.cloud.conftest import ADMIN, EDGE, model_refs, post, prediction


def _cells_file(tmp_path):
    path = tmp_path / "cells.json"
    path.write_text(json.dumps({"cells": {"cell-1": {
        "tool_storage": {"x": 1, "y": 0}, "handover": {"x": 2, "y": 0}, "follow_distance": 1,
        "robots": ["panda"]}}}))  # fmt: skip
    return path


def _metric(client, line: str) -> float | None:
    for row in client.get("/metrics").text.splitlines():
        if row.startswith(line + " "):
            return float(row.split()[-1])
    return None


def test_the_basis_names_the_models_behind_each_camera_and_the_contact(
    make_server, database_url, tmp_path
):
    live = make_server(database_url=database_url, cells_file=_cells_file(tmp_path))
    fusion, safety, contact = model_refs("fusion", "safety", "contact")
    # cam-2 runs another (int8) safety build: each camera names its own
    safety_2 = model_refs("safety", sha="9999999999ab", version="edge-v1-int8")[0]
    with live.client(EDGE) as edge, live.client(ADMIN) as admin:
        sent = [
            prediction("cell-1", "cam-1", action="part_picking", safety="passing",
                       contact="no_contact", threshold=False,
                       models=[fusion, safety, contact]),
            prediction("cell-1", "cam-2", action="robot_leaving", safety="observation",
                       models=[fusion, safety_2]),
        ]  # fmt: skip
        assert post(edge, *sent).status_code == 200
        basis = admin.get("/v1/cells/cell-1/instruction").json()["basis"]
        audit = admin.get("/v1/cells/cell-1/predictions").json()["predictions"]
    assert basis["cameras"]["cam-1"]["model"] == safety
    assert basis["cameras"]["cam-2"]["model"] == safety_2
    assert basis["robots"]["panda"] == {"fresh": True, "prediction_id": sent[0]["id"],
                                        "model": contact}  # fmt: skip
    # the actions' fusion model, the chosen camera's safety model (observation outranks
    # passing), the contact model: each once
    assert basis["models"] == [fusion, safety_2, contact]
    assert basis["unattributed"] == []
    assert {a["prediction"]["id"]: a["prediction"]["models"] for a in audit} == {
        sent[0]["id"]: [fusion, safety, contact],
        sent[1]["id"]: [fusion, safety_2],
    }


def test_a_prediction_of_an_older_edge_is_accepted_counted_and_unattributed_in_the_basis(
    make_server, database_url
):
    live = make_server(database_url=database_url)
    old = prediction("cell-1", action="part_picking", safety="passing")  # no models field
    rule = prediction("cell-1", "cam-2", safety="fail", models=[])  # nobody in view
    with live.client(EDGE) as edge, live.client(ADMIN) as admin:
        reply = post(edge, old, rule)
        assert reply.status_code == 200 and reply.json()["accepted"] == 2
        basis = admin.get("/v1/cells/cell-1/instruction").json()["basis"]
        audit = admin.get("/v1/cells/cell-1/predictions").json()["predictions"]
        counted = _metric(admin, 'hrc_cloud_predictions_unattributed_total{edge="edge-1"}')
    assert old["id"] in basis["prediction_ids"]
    assert basis["unattributed"] == [old["id"]]  # cam-2's fail is ignored: cam-1 sees the cell
    assert basis["models"] == [] and basis["cameras"]["cam-1"]["model"] is None
    assert {a["prediction"]["id"]: a["prediction"]["models"] for a in audit} == {
        old["id"]: None,
        rule["id"]: [],
    }
    assert counted == 1


def test_provenance_that_does_not_match_the_outputs_is_422_naming_the_field(server):
    bad_hex = prediction("cell-1", safety="passing",
                         models=model_refs("safety", sha="0123456789AB"))  # fmt: skip
    no_fusion = prediction("cell-1", action="part_picking", safety="passing",
                           models=model_refs("safety"))  # fmt: skip
    with server.client(EDGE) as edge:
        r = post(edge, bad_hex)
        assert r.status_code == 422
        assert any(e["loc"][:3] == ["body", "predictions", 0] and "models" in e["loc"]
                   for e in r.json()["detail"]), r.json()  # fmt: skip
        r = post(edge, no_fusion)
        assert r.status_code == 422 and "fusion" in r.text


def test_the_audit_trail_finds_the_predictions_a_model_file_made(make_server, database_url):
    server = make_server(database_url=database_url)
    cell = "cell-1"
    int8 = model_refs("safety", sha="1111111111ab", version="edge-v1-int8")
    fp32 = model_refs("safety", sha="2222222222ab")
    made = [prediction(cell, safety="passing", models=int8) for _ in range(2)]
    other = prediction(cell, "cam-2", safety="passing", models=fp32)
    old = prediction(cell, "cam-3", safety="passing")
    with server.client(EDGE) as edge, server.client(ADMIN) as admin:
        assert post(edge, *made, other, old).status_code == 200
        found = admin.get(f"/v1/cells/{cell}/predictions", params={"model": int8[0]["sha256"]})
        bad = admin.get(f"/v1/cells/{cell}/predictions", params={"model": "%"})
    assert {a["prediction"]["id"] for a in found.json()["predictions"]} == {p["id"] for p in made}
    assert bad.status_code == 422 and "model" in bad.text
