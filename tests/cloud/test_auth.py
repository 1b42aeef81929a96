"""Bearer tokens: 401 without a valid one, 403 for the wrong role or cell."""

from __future__ import annotations

import json

import pytest

from cloud.app import load_tokens
from cloud.auth import Role, TokenTable, hash_token, read_tokens_file
from cloud.errors import ConfigError
from cloud.settings import Settings
from tests.cloud.conftest import (
    ADMIN,
    EDGE,
    EDGE_7,
    EDGE_CELL_1,
    ROBOT_1,
    ROBOT_2,
    post,
    prediction,
)

PROTECTED = [
    ("POST", "/v1/predictions"),
    ("GET", "/v1/cells/cell-1/instruction"),
    ("GET", "/v1/cells/cell-1/instructions/stream"),
    ("GET", "/v1/cells/cell-1/predictions"),
    ("GET", "/v1/cdm/rules"),
    ("PUT", "/v1/cdm/rules"),
    ("POST", "/v1/cdm/evaluate"),
    ("GET", "/v1/planner/tree"),
    ("PUT", "/v1/planner/examples"),
    ("POST", "/v1/planner/decide"),
    ("POST", "/v1/cells/cell-1/acknowledge"),
    ("GET", "/v1/cells/cell-1/acknowledgements"),
]


@pytest.mark.parametrize("method,path", PROTECTED)
@pytest.mark.parametrize("token", [None, "not-a-token", "Bearer"])
def test_every_api_route_needs_a_known_bearer_token(server, method, path, token):
    headers = {} if token is None else {"Authorization": f"Bearer {token}"}
    with server.client(None) as c:
        r = c.request(method, path, headers=headers, json={})
    assert r.status_code == 401
    assert r.headers["www-authenticate"] == "Bearer"


def test_a_non_bearer_scheme_is_401(server):
    with server.client(None) as c:
        r = c.get("/v1/cdm/rules", headers={"Authorization": f"Basic {ADMIN}"})
    assert r.status_code == 401


def test_probes_need_no_token_and_metrics_do(server):
    with server.client(None) as c:
        assert c.get("/healthz").json() == {"status": "ok", "detail": None}
        assert c.get("/readyz").json()["status"] == "ready"
        assert c.get("/metrics").status_code == 401
    with server.client() as c:
        assert "hrc_cloud_predictions_total" in c.get("/metrics").text


@pytest.mark.parametrize(
    "token,method,path,body",
    [
        (ROBOT_1, "POST", "/v1/predictions", {"predictions": [prediction("cell-1")]}),
        (EDGE, "PUT", "/v1/cdm/rules", {"rules": {}}),
        (ROBOT_1, "PUT", "/v1/planner/examples", {"examples": []}),
        (EDGE, "GET", "/v1/cells/cell-1/predictions", None),
        (ROBOT_1, "GET", "/v1/cells/cell-1/predictions", None),
        (EDGE, "GET", "/v1/cells/cell-1/instruction", None),
    ],
)
def test_a_token_of_the_wrong_role_is_403(server, token, method, path, body):
    with server.client(token) as c:
        r = c.request(method, path, json=body)
    assert r.status_code == 403
    assert "role" in r.json()["detail"]


def test_a_robot_reads_only_its_own_cells(server):
    with server.client(ROBOT_1) as c:
        assert c.get("/v1/cells/cell-1/instruction").status_code == 200
        r = c.get("/v1/cells/cell-2/instruction")
        assert r.status_code == 403 and "cell-2" in r.json()["detail"]
        assert c.get("/v1/cells/cell-2/instructions/stream").status_code == 403
    with server.client(ROBOT_2) as c:
        assert c.get("/v1/cells/cell-2/instruction").status_code == 200
        assert c.get("/v1/cells/cell-1/instruction").status_code == 403


def _refused(r) -> list[tuple[list, str]]:
    assert r.status_code == 422, r.text
    return [(e["loc"], e["msg"]) for e in r.json()["detail"]]


def test_a_cell_scoped_edge_token_posts_only_for_its_cells_refused_per_prediction(server):
    # 422 naming the index (the uplink splits the batch and parks that one), never a 403
    # for the whole batch, which an edge would retry forever.
    with server.client(EDGE_CELL_1) as c:
        assert post(c, prediction("cell-1")).status_code == 200
        refused = _refused(post(c, prediction("cell-1"), prediction("cell-2")))
    assert [loc for loc, _ in refused] == [["body", "predictions", 1, "cell_id"]]
    assert "cell-2" in refused[0][1]


def test_an_edge_token_bound_to_an_edge_id_refuses_predictions_of_another_edge(server):
    cell = "cell-bound"
    mine = prediction(cell, edge_id="edge-7")
    with server.client(EDGE_7) as c, server.client() as admin:
        refused = _refused(post(c, mine, prediction(cell, edge_id="edge-1"), mine))
        assert [loc for loc, _ in refused] == [["body", "predictions", 1, "edge_id"]]
        assert "edge-7" in refused[0][1] and "edge-1" in refused[0][1]
        assert admin.get(f"/v1/cells/{cell}/predictions").json()["predictions"] == []
        assert post(c, mine).json()["accepted"] == 1


def test_a_bound_edge_token_entry_names_its_edge_id_and_refuses_a_bad_one(tmp_path):
    path = tmp_path / "tokens.json"
    path.write_text(json.dumps({"tokens": [{"token": "t", "role": "edge", "edge_id": "e-1"}]}))
    assert TokenTable(read_tokens_file(path)).authenticate("t").edge_id == "e-1"
    path.write_text(json.dumps({"tokens": [{"token": "t", "role": "robot", "cells": ["c"],
                                            "edge_id": "e-1"}]}))  # fmt: skip
    with pytest.raises(ConfigError, match="edge_id"):
        read_tokens_file(path)


def test_admin_may_do_everything_and_a_hashed_token_works(server):
    with server.client(ADMIN) as c:
        assert c.get("/v1/cells/cell-2/instruction").status_code == 200
        assert post(c, prediction("cell-7")).status_code == 200
    with server.client(EDGE) as c:  # stored as sha256:<hex> in the tokens file
        assert post(c, prediction("cell-7")).status_code == 200


def test_token_table_authenticates_clear_and_hashed_tokens():
    from cloud.auth import TokenEntry

    table = TokenTable(
        [
            TokenEntry(token="a", role=Role.ADMIN),
            TokenEntry(token=hash_token("r"), role=Role.ROBOT, cells=["c1"]),
        ]
    )
    assert table.authenticate("a").role is Role.ADMIN
    robot = table.authenticate("r")
    assert robot.role is Role.ROBOT and robot.may_access_cell("c1")
    assert not robot.may_access_cell("c2")
    assert table.authenticate(hash_token("r")) is None  # the hash itself is not a token
    assert table.authenticate("b") is None


@pytest.mark.parametrize(
    "content,message",
    [
        ("{", "not JSON"),
        ('{"tokens": []}', "tokens"),
        ('{"tokens": [{"token": "x", "role": "robot"}]}', "must list the cells"),
        ('{"tokens": [{"token": "x", "role": "king"}]}', "role"),
        ('{"tokens": [{"token": "sha256:abc", "role": "edge"}]}', "64 hex"),
        (
            '{"tokens": [{"token": "x", "role": "edge"}, {"token": "x", "role": "admin"}]}',
            "repeats",
        ),
    ],
)
def test_a_bad_tokens_file_is_a_config_error_saying_what_is_wrong(tmp_path, content, message):
    path = tmp_path / "tokens.json"
    path.write_text(content)
    with pytest.raises(ConfigError, match=message):
        TokenTable(read_tokens_file(path))


def test_without_tokens_file_and_dev_mode_there_are_no_tokens_and_the_service_refuses(tmp_path):
    with pytest.raises(ConfigError, match="HRC_CLOUD_TOKENS_FILE"):
        load_tokens(Settings(database_url=f"sqlite:///{tmp_path}/x.db"))
    with pytest.raises(ConfigError, match="cannot read"):
        load_tokens(Settings(tokens_file=tmp_path / "missing.json"))


def test_dev_mode_adds_the_dev_token_as_admin(tmp_path):
    path = tmp_path / "tokens.json"
    path.write_text(json.dumps({"tokens": [{"token": "e", "role": "edge"}]}))
    table = load_tokens(Settings(tokens_file=path, dev=True, dev_token="d"))
    assert table.authenticate("d").role is Role.ADMIN
    assert table.authenticate("e").role is Role.EDGE


BODY_ROUTES = [
    ("POST", "/v1/predictions"),
    ("PUT", "/v1/cdm/rules"),
    ("POST", "/v1/cdm/evaluate"),
    ("PUT", "/v1/planner/examples"),
    ("POST", "/v1/planner/decide"),
]


@pytest.mark.parametrize("method,path", BODY_ROUTES)
def test_auth_is_decided_before_the_body_is_parsed(server, method, path):
    # A caller without a valid token learns nothing about the body and costs no parsing.
    broken = {"content": b"{not json", "headers": {"Content-Type": "application/json"}}
    with server.client(None) as c:
        assert c.request(method, path, **broken).status_code == 401
    wrong_role = ROBOT_1 if method == "POST" and path == "/v1/predictions" else EDGE
    if path in ("/v1/cdm/evaluate", "/v1/planner/decide"):
        return  # every role may call these
    with server.client(wrong_role) as c:
        assert c.request(method, path, **broken).status_code == 403
