"""P2 fig. 3 as DESIGN.md section 8 reads it: every cell of the table, and its replacement."""

from __future__ import annotations

import pytest

from cloud.decide.cdm import PAPER_RULES, RuleTable
from shared.vocab import ContactType, SafetyLevel, SafetyState
from tests.cloud.conftest import ROBOT_1

# Written out from the paper (columns passing, observation, interaction, dangerous_obs., fail);
# row 3 is the paper's second "Intentional L5", read as L6.
STATES = ["passing", "observation", "interaction", "dangerous_observation", "fail"]
PAPER = {
    "no_contact": ["safe", "safe", "safe", "danger", "caution"],
    "intentional_link5": ["danger", "caution", "safe", "danger", "caution"],
    "intentional_link6": ["danger", "caution", "safe", "danger", "caution"],
    "incidental_link5": ["danger"] * 5,
    "incidental_link6": ["danger"] * 5,
}
CELLS = [(c, s, PAPER[c][i]) for c in PAPER for i, s in enumerate(STATES)]


@pytest.mark.parametrize("contact,safety,level", CELLS)
def test_paper_table_gives_the_papers_level(contact, safety, level):
    table = RuleTable(1, PAPER_RULES)
    assert table.level(SafetyState(safety), ContactType(contact)) is SafetyLevel(level)


@pytest.mark.parametrize("contact,safety,level", CELLS)
def test_evaluate_endpoint_gives_every_cell_of_the_paper_table(server, contact, safety, level):
    with server.client(ROBOT_1) as c:  # any role may evaluate
        r = c.post("/v1/cdm/evaluate", json={"safety": safety, "contact": contact})
    assert r.status_code == 200, r.text
    assert r.json()["level"] == level


def test_a_table_with_a_missing_cell_is_refused():
    rules = {c: dict(row) for c, row in PAPER_RULES.items()}
    del rules[ContactType.INTENTIONAL_LINK6][SafetyState.FAIL]
    with pytest.raises(ValueError, match=r"intentional_link6, fail"):
        RuleTable(2, rules)


def test_a_table_with_an_unknown_label_is_refused():
    wire = RuleTable(1, PAPER_RULES).to_wire()
    wire["no_contact"]["passing"] = "maybe"
    with pytest.raises(ValueError, match="unknown level 'maybe'"):
        RuleTable.from_wire(2, wire)


def test_rules_endpoint_serves_the_paper_table_as_version_1(make_server):
    live = make_server()
    with live.client() as c:
        body = c.get("/v1/cdm/rules").json()
    assert body["version"] == 1
    assert {k: [body["rules"][k][s] for s in STATES] for k in PAPER} == PAPER


def test_put_rules_stores_a_new_version_that_decides(make_server):
    live = make_server()
    with live.client() as c:
        rules = c.get("/v1/cdm/rules").json()["rules"]
        rules["no_contact"]["passing"] = "caution"
        r = c.put("/v1/cdm/rules", json={"rules": rules})
        assert r.status_code == 200, r.text
        assert r.json()["version"] == 2
        level = c.post("/v1/cdm/evaluate", json={"safety": "passing", "contact": "no_contact"})
        assert level.json() == {"level": "caution", "rules_version": 2}
        assert c.get("/v1/cdm/rules").json()["version"] == 2


@pytest.mark.parametrize(
    "mutate,field",
    [
        (lambda r: r["incidental_link6"].pop("fail"), "fail"),
        (lambda r: r.pop("no_contact"), "no_contact"),
        (lambda r: r["no_contact"].__setitem__("passing", "fine"), "passing"),
        (lambda r: r.__setitem__("hugging", r["no_contact"]), "hugging"),
    ],
)
def test_put_rules_refuses_incomplete_or_unknown_tables_with_422_naming_the_field(
    make_server, mutate, field
):
    live = make_server()
    with live.client() as c:
        rules = c.get("/v1/cdm/rules").json()["rules"]
        mutate(rules)
        r = c.put("/v1/cdm/rules", json={"rules": rules})
        assert r.status_code == 422
        assert any(field in map(str, e["loc"]) for e in r.json()["detail"]), r.json()
        assert c.get("/v1/cdm/rules").json()["version"] == 1  # nothing changed


def test_evaluate_refuses_unknown_labels_with_422(server):
    with server.client() as c:
        r = c.post("/v1/cdm/evaluate", json={"safety": "dancing", "contact": "no_contact"})
    assert r.status_code == 422
    assert r.json()["detail"][0]["loc"] == ["body", "safety"]


def test_a_table_where_incidental_contact_is_not_danger_is_refused():
    rules = {c: dict(row) for c, row in PAPER_RULES.items()}
    rules[ContactType.INCIDENTAL_LINK5][SafetyState.INTERACTION] = SafetyLevel.CAUTION
    with pytest.raises(ValueError, match=r"incidental_link5, interaction.*must be danger"):
        RuleTable(2, rules)


@pytest.mark.parametrize("contact", ["incidental_link5", "incidental_link6"])
def test_put_rules_refuses_incidental_contact_that_is_not_danger_with_422(make_server, contact):
    live = make_server()
    with live.client() as c:
        rules = c.get("/v1/cdm/rules").json()["rules"]
        rules[contact]["passing"] = "safe"
        r = c.put("/v1/cdm/rules", json={"rules": rules})
        assert r.status_code == 422
        detail = r.json()["detail"]
        assert any(e["loc"] == ["body", "rules", contact, "passing"] for e in detail), detail
        assert "danger" in detail[0]["msg"]
        assert c.get("/v1/cdm/rules").json()["version"] == 1  # nothing changed


def test_a_stored_table_with_incidental_contact_not_danger_is_corrected_on_start(make_server):
    # A table stored before this rule existed: the engine stores a corrected version (toward
    # danger) instead of deciding with it.
    live = make_server()
    url = live.settings.database_url
    live.stop()
    from cloud.store import Store

    bad = RuleTable(1, PAPER_RULES).to_wire()
    bad["incidental_link6"]["observation"] = "caution"
    store = Store(url)
    with store.transaction() as conn:
        store.add_rules(conn, 2, bad)
    store.close()
    again = make_server(database_url=url)
    with again.client() as c:
        body = c.get("/v1/cdm/rules").json()
        level = c.post(
            "/v1/cdm/evaluate", json={"safety": "observation", "contact": "incidental_link6"}
        ).json()
    assert body["version"] == 3
    assert body["rules"]["incidental_link6"]["observation"] == "danger"
    assert level == {"level": "danger", "rules_version": 3}


# The floors: the paper's dangerous_observation column (danger for every contact) and fail
# column (caution, or danger where the paper says danger); an admin may raise them only.
FLOORED = [
    (c, s)
    for c in PAPER
    for s in ("dangerous_observation", "fail")
    if c not in ("incidental_link5", "incidental_link6")
]


def _below(level: str) -> str:
    return {"danger": "caution", "caution": "safe"}[level]


@pytest.mark.parametrize("contact,safety", FLOORED)
def test_a_table_below_a_floor_is_refused(contact, safety):
    floor = PAPER[contact][STATES.index(safety)]
    wire = RuleTable(1, PAPER_RULES).to_wire()
    wire[contact][safety] = _below(floor)
    with pytest.raises(ValueError, match=rf"{contact}, {safety}.*at least {floor}"):
        RuleTable.from_wire(2, wire)


BELOW = [
    (c, s, level)
    for c, s in FLOORED
    for level in ("safe", "caution")
    if SafetyLevel(level).rank < SafetyLevel(PAPER[c][STATES.index(s)]).rank
]


@pytest.mark.parametrize("contact,safety,level", BELOW)
def test_put_rules_refuses_a_table_below_a_floor_with_422_naming_row_and_column(
    make_server, contact, safety, level
):
    floor = PAPER[contact][STATES.index(safety)]
    live = make_server()
    with live.client() as c:
        rules = c.get("/v1/cdm/rules").json()["rules"]
        rules[contact][safety] = level
        r = c.put("/v1/cdm/rules", json={"rules": rules})
        assert r.status_code == 422, r.text
        detail = r.json()["detail"]
        assert [e["loc"] for e in detail] == [["body", "rules", contact, safety]], detail
        assert floor in detail[0]["msg"]
        assert c.get("/v1/cdm/rules").json()["version"] == 1  # nothing changed
        check = c.post("/v1/cdm/evaluate", json={"safety": safety, "contact": contact})
        assert check.json()["level"] == floor


def test_put_rules_accepts_a_floor_raised(make_server):
    live = make_server()
    with live.client() as c:
        rules = c.get("/v1/cdm/rules").json()["rules"]
        rules["no_contact"]["fail"] = "danger"
        rules["intentional_link5"]["passing"] = "danger"
        r = c.put("/v1/cdm/rules", json={"rules": rules})
        assert r.status_code == 200, r.text
        level = c.post("/v1/cdm/evaluate", json={"safety": "fail", "contact": "no_contact"})
        assert level.json() == {"level": "danger", "rules_version": 2}


@pytest.mark.parametrize("safety", STATES)
def test_unknown_contact_stays_at_its_floor_under_the_softest_table_allowed(make_server, safety):
    # Every cell an admin may lower set to safe: unknown contact is still at least caution,
    # and danger with the operator at the robot.
    live = make_server()
    floor = "danger" if safety in ("interaction", "dangerous_observation") else "caution"
    with live.client() as c:
        rules = c.get("/v1/cdm/rules").json()["rules"]
        for contact in ("no_contact", "intentional_link5", "intentional_link6"):
            for s in ("passing", "observation", "interaction"):
                rules[contact][s] = "safe"
        assert c.put("/v1/cdm/rules", json={"rules": rules}).status_code == 200
        r = c.post("/v1/cdm/evaluate", json={"safety": safety, "contact": None})
    assert r.json() == {"level": floor, "rules_version": 2}


def test_a_stored_table_below_a_floor_is_raised_to_it_on_start(make_server):
    live = make_server()
    url = live.settings.database_url
    live.stop()
    from cloud.store import Store

    bad = RuleTable(1, PAPER_RULES).to_wire()
    bad["no_contact"]["dangerous_observation"] = "safe"
    bad["intentional_link6"]["fail"] = "safe"
    store = Store(url)
    with store.transaction() as conn:
        store.add_rules(conn, 2, bad)
    store.close()
    again = make_server(database_url=url)
    with again.client() as c:
        body = c.get("/v1/cdm/rules").json()
    assert body["version"] == 3
    assert body["rules"]["no_contact"]["dangerous_observation"] == "danger"
    assert body["rules"]["intentional_link6"]["fail"] == "caution"
