"""GET /v1/whoami: what a token may do, so a process can check its token when it starts."""

from __future__ import annotations

from tests.cloud.conftest import ADMIN, EDGE, EDGE_7, EDGE_CELL_1, ROBOT_1


def test_each_token_learns_its_role_cells_and_edge_binding(server):
    seen = {}
    for token in (ADMIN, EDGE, EDGE_CELL_1, EDGE_7, ROBOT_1):
        with server.client(token) as c:
            r = c.get("/v1/whoami")
        assert r.status_code == 200, r.text
        seen[token] = r.json()
    assert seen[ADMIN]["role"] == "admin" and seen[ADMIN]["cells"] is None
    assert seen[EDGE]["role"] == "edge" and seen[EDGE]["edge_id"] is None
    assert seen[EDGE_CELL_1]["cells"] == ["cell-1"]
    assert seen[EDGE_7] == {**seen[EDGE_7], "role": "edge", "edge_id": "edge-7"}
    assert seen[ROBOT_1]["role"] == "robot" and seen[ROBOT_1]["cells"] == ["cell-1"]
    # the reply names the token, never repeats it
    assert all(token not in str(body) for token, body in seen.items())


def test_an_unknown_or_missing_token_is_401(server):
    with server.client("not-a-token") as c:
        assert c.get("/v1/whoami").status_code == 401
    with server.client(None) as c:
        r = c.get("/v1/whoami")
    assert r.status_code == 401
    assert r.headers["www-authenticate"] == "Bearer"
