"""Sign-in sets an HttpOnly, SameSite=Strict session cookie for /dashboard only; mutating
requests need the CSRF token and this origin; sign-out ends the session; roles decide which
cells and pages a session may open."""

from __future__ import annotations

import httpx
import pytest

from tests.cloud.conftest import auth, prediction
from tests.cloud.dashboard.conftest import ADMIN, EDGE, ROBOT_1, VIEWER, browser


def test_sign_in_sets_a_session_cookie_valid_for_the_dashboard_routes_only(live):
    r = httpx.post(live.url + "/dashboard/api/session", json={"token": ADMIN})
    assert r.status_code == 200
    cookie = r.headers["set-cookie"]
    attributes = {a.strip().split("=")[0].lower(): a.strip() for a in cookie.split(";")}
    assert cookie.startswith("hrc_session=")
    assert "httponly" in attributes
    assert attributes["samesite"].lower() == "samesite=strict"
    assert attributes["path"] == "Path=/dashboard"
    assert "secure" not in attributes  # plain HTTP here (HTTPS or the setting adds it)
    assert r.json()["name"] == "alice" and r.json()["role"] == "admin"
    assert ADMIN not in cookie  # the cookie holds a session id, not the token


def test_the_cookie_is_not_a_bearer_token_for_the_api(live):
    client = browser(live, ADMIN)
    assert client.get("/v1/cdm/rules").status_code == 401
    client.cookies.set("hrc_session", client.cookies["hrc_session"], path="/")
    assert client.get("/v1/cdm/rules").status_code == 401  # even when sent there


@pytest.mark.parametrize(
    ("token", "status"), [("not-a-token", 401), (EDGE, 403)], ids=["unknown", "edge"]
)
def test_an_unknown_or_edge_token_cannot_sign_in(live, token, status):
    r = httpx.post(live.url + "/dashboard/api/session", json={"token": token})
    assert r.status_code == status and "set-cookie" not in r.headers


def test_repeated_failed_sign_ins_from_one_address_are_refused_for_a_while(tmp_path):
    from tests.cloud.dashboard.conftest import start

    server = start(tmp_path)
    try:
        codes = [
            httpx.post(server.url + "/dashboard/api/session", json={"token": "x"}).status_code
            for _ in range(11)
        ]
        assert codes == [401] * 10 + [429]
        # even the right token waits out the window: the address is refused, not the token
        ok = httpx.post(server.url + "/dashboard/api/session", json={"token": ADMIN})
        assert ok.status_code == 429
        metrics = httpx.get(server.url + "/metrics", headers=auth(ADMIN)).text
        assert 'hrc_cloud_dashboard_signins_total{result="refused"} 10.0' in metrics
        assert 'hrc_cloud_dashboard_signins_total{result="limited"} 2.0' in metrics
    finally:
        server.stop()


def test_without_a_session_pages_redirect_to_sign_in_and_the_api_says_401(live):
    client = httpx.Client(base_url=live.url)
    r = client.get("/dashboard/", follow_redirects=False)
    assert r.status_code == 303 and r.headers["location"] == "/dashboard/login"
    assert client.get("/dashboard/api/me").status_code == 401
    assert client.get("/dashboard/api/stream").status_code == 401
    assert client.get("/dashboard/login").status_code == 200


def test_a_mutating_request_needs_the_csrf_token(live):
    client = browser(live, ADMIN)
    rules = client.get("/dashboard/api/admin/rules").json()["current"]["rules"]
    body = {"rules": rules}
    assert client.put("/dashboard/api/admin/rules", json=body).status_code == 403
    wrong = {"X-CSRF-Token": "forged"}
    assert client.put("/dashboard/api/admin/rules", json=body, headers=wrong).status_code == 403
    right = {"X-CSRF-Token": client.csrf}
    assert client.put("/dashboard/api/admin/rules", json=body, headers=right).status_code == 200


def test_a_mutating_request_from_another_origin_is_refused(live):
    client = browser(live, ADMIN)
    headers = {"X-CSRF-Token": client.csrf, "Origin": "http://evil.example"}
    assert client.delete("/dashboard/api/session", headers=headers).status_code == 403
    assert client.get("/dashboard/api/me").status_code == 200  # still signed in


def test_sign_out_ends_the_session_and_clears_the_cookie(live):
    client = browser(live, VIEWER)
    sid = client.cookies["hrc_session"]
    r = client.delete("/dashboard/api/session", headers={"X-CSRF-Token": client.csrf})
    assert r.status_code == 200
    assert 'hrc_session=""' in r.headers["set-cookie"] or "Max-Age=0" in r.headers["set-cookie"]
    replay = httpx.Client(base_url=live.url, cookies={"hrc_session": sid})
    assert replay.get("/dashboard/api/me").status_code == 401  # the old id is dead


def test_a_robot_session_sees_only_its_cells_and_no_admin_page(live):
    client = browser(live, ROBOT_1)
    me = client.get("/dashboard/api/me").json()
    assert me["cells"] == ["cell-1"] and not me["may_edit"] and not me["may_read_admin"]
    assert client.get("/dashboard/cells/cell-1").status_code == 200
    page = client.get("/dashboard/cells/cell-2")
    assert page.status_code == 403 and "may not open cell cell-2" in page.text
    assert client.get("/dashboard/api/cells/cell-2").status_code == 403
    assert client.get("/dashboard/api/cells/cell-2/timeline").status_code == 403
    assert client.get("/dashboard/api/stream", params={"cell": "cell-2"}).status_code == 403
    assert client.get("/dashboard/admin").status_code == 403
    assert client.get("/dashboard/api/admin/rules").status_code == 403
    assert client.get("/dashboard/api/admin/audit").status_code == 403


def test_a_viewer_reads_the_admin_pages_but_cannot_change_anything(live):
    client = browser(live, VIEWER)
    assert client.get("/dashboard/admin").status_code == 200
    rules = client.get("/dashboard/api/admin/rules")
    assert rules.status_code == 200
    r = client.put("/dashboard/api/admin/rules", json={"rules": rules.json()["current"]["rules"]},
                   headers={"X-CSRF-Token": client.csrf})  # fmt: skip
    assert r.status_code == 403 and "viewer" in r.json()["detail"]
    assert client.get("/dashboard/cells/any-cell").status_code == 200


def test_a_viewer_token_reads_rules_through_the_api_like_every_role(live):
    assert httpx.get(live.url + "/v1/cdm/rules", headers=auth(VIEWER)).status_code == 200
    body = {"predictions": [prediction("cell-1", safety="passing")]}
    r = httpx.post(live.url + "/v1/predictions", headers=auth(VIEWER), json=body)
    assert r.status_code == 403  # viewers only look


def test_pages_forbid_inline_scripts_framing_and_caching(live):
    r = browser(live, ADMIN).get("/dashboard/")
    csp = r.headers["content-security-policy"]
    assert "script-src 'self'" in csp and "frame-ancestors 'none'" in csp
    assert r.headers["cache-control"] == "no-store" and r.headers["x-frame-options"] == "DENY"
    assert "<script>" not in r.text  # only external scripts of our own
