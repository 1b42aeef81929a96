"""The admin editors: a CDM edit or an examples edit through the dashboard is the API's own
PUT (same validation, same error), versioned with its diff, and recorded with who made it."""

from __future__ import annotations

import copy

import httpx
import pytest

from tests.cloud.conftest import auth
from tests.cloud.dashboard.conftest import ADMIN, browser, start


@pytest.fixture
def server(tmp_path):
    live = start(tmp_path)
    yield live
    live.stop()


def _put_rules(client: httpx.Client, rules: dict) -> httpx.Response:
    return client.put("/dashboard/api/admin/rules", json={"rules": rules},
                      headers={"X-CSRF-Token": client.csrf})  # fmt: skip


def test_a_cdm_edit_is_stored_as_the_next_version_with_its_diff_and_author(server):
    client = browser(server, ADMIN)
    data = client.get("/dashboard/api/admin/rules").json()
    rules = copy.deepcopy(data["current"]["rules"])
    rules["no_contact"]["passing"] = "caution"
    r = _put_rules(client, rules)
    assert r.status_code == 200 and r.json()["version"] == 2
    api = httpx.get(server.url + "/v1/cdm/rules", headers=auth(ADMIN)).json()
    assert api["version"] == 2 and api["rules"]["no_contact"]["passing"] == "caution"
    versions = client.get("/dashboard/api/admin/rules").json()["versions"]
    assert [(v["version"], v["actor"]) for v in versions] == [(2, "alice"), (1, "built-in")]
    assert versions[0]["diff"] == [
        {"contact": "no_contact", "state": "passing", "old": "safe", "new": "caution"}
    ]
    audit = client.get("/dashboard/api/admin/audit").json()["changes"]
    assert [(c["actor"], c["kind"], c["version"]) for c in audit] == [("alice", "cdm_rules", 2)]


def test_an_invalid_cdm_edit_gets_exactly_the_apis_error_and_changes_nothing(server):
    client = browser(server, ADMIN)
    rules = copy.deepcopy(client.get("/dashboard/api/admin/rules").json()["current"]["rules"])
    rules["incidental_link5"]["passing"] = "fast"
    del rules["no_contact"]["fail"]
    through_dashboard = _put_rules(client, rules)
    through_api = httpx.put(server.url + "/v1/cdm/rules", json={"rules": rules},
                            headers=auth(ADMIN))  # fmt: skip
    assert through_dashboard.status_code == through_api.status_code == 422
    assert through_dashboard.json() == through_api.json()
    locs = [e["loc"] for e in through_dashboard.json()["detail"]]
    assert ["body", "rules", "incidental_link5", "passing"] in locs
    assert client.get("/dashboard/api/admin/rules").json()["current"]["version"] == 1


def test_a_change_through_the_api_is_audited_with_the_tokens_name(server):
    rules = httpx.get(server.url + "/v1/cdm/rules", headers=auth(ADMIN)).json()["rules"]
    r = httpx.put(server.url + "/v1/cdm/rules", json={"rules": rules}, headers=auth(ADMIN))
    assert r.status_code == 200
    audit = browser(server, ADMIN).get("/dashboard/api/admin/audit").json()["changes"]
    assert audit[0]["actor"] == "alice" and audit[0]["version"] == 2


def test_an_examples_edit_retrains_the_tree_and_lists_what_was_added_and_removed(server):
    client = browser(server, ADMIN)
    planner = client.get("/dashboard/api/admin/planner").json()
    examples = planner["current"]["examples"]
    assert planner["current"]["tree"]["attribute"] == "communication_action"  # table V
    changed = copy.deepcopy(examples)
    changed[-1]["decision"] = "RP3"  # (station_changing, robot_leaving): RP1 -> RP3
    r = client.put("/dashboard/api/admin/planner/examples", json={"examples": changed},
                   headers={"X-CSRF-Token": client.csrf})  # fmt: skip
    assert r.status_code == 200 and r.json()["version"] == 2
    decide = httpx.post(server.url + "/v1/planner/decide", headers=auth(ADMIN), json={
        "features": {"production_action": "station_changing",
                     "communication_action": "robot_leaving"}}).json()  # fmt: skip
    assert decide["decision"] == "RP3" and decide["tree_version"] == 2
    latest = client.get("/dashboard/api/admin/planner").json()["versions"][0]
    assert latest["actor"] == "alice"
    assert latest["diff"]["added"] == [changed[-1]] and latest["diff"]["removed"] == [examples[-1]]


def test_an_empty_examples_list_gets_the_apis_error(server):
    client = browser(server, ADMIN)
    r = client.put("/dashboard/api/admin/planner/examples", json={"examples": []},
                   headers={"X-CSRF-Token": client.csrf})  # fmt: skip
    assert r.status_code == 422 and r.json()["detail"][0]["loc"] == ["body", "examples"]
