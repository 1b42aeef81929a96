"""The store on a real database: SQLite, and PostgreSQL when HRC_TEST_POSTGRES_URL is set."""

from __future__ import annotations

from datetime import UTC, datetime, timedelta, timezone

import pytest

from cloud.errors import StoreError
from cloud.store import Store, Stored, metadata
from shared.messages import Basis, Command, Instruction, ModelRef, Prediction, SafetyEstimate
from shared.vocab import CommandKind, Reason, SafetyLevel

NOW = datetime(2026, 3, 1, 12, 0, tzinfo=UTC)


def _p(pid: str, cell: str = "cell-1", offset_h: int = 0, **kw) -> Prediction:
    tz = timezone(timedelta(hours=offset_h))
    return Prediction(id=pid, cell_id=cell, camera_id="cam", edge_id="e",
                      captured_at=NOW.astimezone(tz), **kw)  # fmt: skip


def _instruction(cell: str, seq: int) -> Instruction:
    return Instruction(
        cell_id=cell, seq=seq, issued_at=NOW, valid_until=NOW + timedelta(seconds=2),
        safety_level=SafetyLevel.DANGER, plan=None,
        command=Command(kind=CommandKind.STOP, speed_scale=0.0), basis=Basis(reason=Reason.STALE),
    )  # fmt: skip


def _row(p: Prediction, status: str = "applied") -> Stored:
    return Stored(p, NOW, NOW - timedelta(seconds=1), status)


@pytest.fixture
def store(database_url):
    s = Store(database_url)
    s.create_schema()
    yield s
    s.close()


def test_insert_returns_only_new_ids_and_keeps_the_first_copy(store):
    with store.transaction() as conn:
        assert store.insert_predictions(conn, [_row(_p("a")), _row(_p("b", offset_h=5))]) == {
            "a", "b"}  # fmt: skip
    with store.transaction() as conn:
        assert store.insert_predictions(conn, [_row(_p("a", "cell-9")), _row(_p("c"))]) == {"c"}
    records = store.predictions_of("cell-1", 10)
    assert [r.prediction.id for r in records] == ["c", "b", "a"]  # newest first
    assert records[1].prediction.captured_at == NOW  # same instant, offset kept in the body
    assert store.predictions_of("cell-9", 10) == []
    assert store.count_predictions() == 3


def test_a_failed_transaction_stores_nothing_and_the_next_one_works(store):
    with pytest.raises(RuntimeError), store.transaction() as conn:
        store.insert_predictions(conn, [_row(_p("x"))])
        raise RuntimeError("boom")
    assert store.count_predictions() == 0
    with store.transaction() as conn:
        assert store.insert_predictions(conn, [_row(_p("x"))]) == {"x"}


def test_statuses_and_the_server_clock_capture_time_are_kept_for_the_audit(store):
    with store.transaction() as conn:
        store.insert_predictions(conn, [_row(_p("late")), _row(_p("old"), "old"), _row(_p("ok"))])
        store.mark_late(conn, ["late"])
    got = {r.prediction.id: r for r in store.predictions_of("cell-1", 10)}
    assert [(got[i].applied, got[i].status) for i in ("late", "old", "ok")] == [
        (False, "late"), (False, "old"), (True, "applied")]  # fmt: skip
    assert got["ok"].captured_server_at == NOW - timedelta(seconds=1)


def test_an_instruction_upsert_never_lowers_the_stored_seq(store):
    # An engine that lost a cell must not overwrite its new owner's newer instruction.
    with store.transaction() as conn:
        store.save_instructions(conn, [_instruction("cell-1", 1), _instruction("cell-2", 1)])
    with store.transaction() as conn:
        store.save_instructions(conn, [_instruction("cell-1", 7)])
    with store.transaction() as conn:
        store.save_instructions(conn, [_instruction("cell-1", 5), _instruction("cell-2", 2)])
    assert sorted((i.cell_id, i.seq) for i in store.load_instructions()) == [
        ("cell-1", 7), ("cell-2", 2)]  # fmt: skip


def test_a_database_from_before_the_audit_columns_gets_them_on_start(database_url):
    from sqlalchemy import Column, Integer, MetaData, Table, Text

    old = Store(database_url)
    try:
        metadata.drop_all(old.engine)
        legacy = MetaData()
        Table("predictions", legacy, Column("num", Integer, primary_key=True),
              Column("id", Text), Column("body", Text))  # fmt: skip
        legacy.create_all(old.engine)
        old.create_schema()
        with old.engine.connect() as conn:
            names = {r[0] for r in conn.exec_driver_sql(
                "SELECT * FROM predictions LIMIT 0").cursor.description}  # fmt: skip
    finally:
        old.close()
    assert {"status", "captured_server_at", "models"} <= names


def test_versions_are_kept_and_the_latest_is_loaded(store):
    with store.transaction() as conn:
        store.add_rules(conn, 1, {"no_contact": {"passing": "safe"}})
        store.add_rules(conn, 2, {"no_contact": {"passing": "caution"}})
        store.add_planner(conn, 1, [{"features": {}, "decision": "RP1"}], {"decision": "RP1"})
    assert store.latest_rules().version == 2
    assert store.latest_rules().rules == {"no_contact": {"passing": "caution"}}
    assert store.latest_planner().tree == {"decision": "RP1"}
    assert store.versions() == ([1, 2], [1])
    with pytest.raises(StoreError, match="write transaction failed"), store.transaction() as conn:
        store.add_rules(conn, 2, {})  # a version is written once


def test_an_unusable_url_is_a_store_error():
    with pytest.raises(StoreError, match="not a SQLAlchemy URL"):
        Store("::not a url::")


def _issued(cell: str, seq: int, at: datetime) -> Instruction:
    return _instruction(cell, seq).model_copy(update={"issued_at": at})


def test_every_saved_instruction_enters_the_history_until_it_ages_out(database_url):
    from cloud.dashboard.queries import history_of

    now = [NOW.timestamp()]
    store = Store(database_url, history_seconds=60, clock=lambda: now[0])
    store.create_schema()
    try:
        with store.transaction() as conn:
            store.save_instructions(conn, [_issued("cell-1", 1, NOW), _issued("cell-2", 1, NOW)])
            store.save_instructions(conn, [_issued("cell-1", 2, NOW + timedelta(seconds=1))])
        assert [i.seq for i in history_of(store, "cell-1", NOW, 100)] == [1, 2]  # oldest first
        assert [i.seq for i in history_of(store, "cell-1", NOW, 1)] == [2]  # the newest `limit`
        now[0] += 60.5  # seq 1 of both cells (not seq 2) is now older than history_seconds
        with store.transaction() as conn:
            store.save_instructions(conn, [_issued("cell-1", 3, NOW + timedelta(seconds=60.5))])
        assert [i.seq for i in history_of(store, "cell-1", NOW, 100)] == [2, 3]
        assert history_of(store, "cell-2", NOW, 100) == []
    finally:
        store.close()


def test_the_history_keeps_at_most_history_max_rows(database_url):
    from cloud.dashboard.queries import history_of

    now = [NOW.timestamp()]
    store = Store(database_url, history_max_rows=3, clock=lambda: now[0])
    store.create_schema()
    try:
        for seq in range(1, 8):
            now[0] += 2  # past the pruning interval each time
            with store.transaction() as conn:
                store.save_instructions(conn, [_issued("cell-1", seq, NOW)])
        assert [i.seq for i in history_of(store, "cell-1", NOW, 100)] == [5, 6, 7]
    finally:
        store.close()


def test_history_seconds_zero_keeps_no_history(database_url):
    from cloud.dashboard.queries import history_of

    store = Store(database_url, history_seconds=0)
    store.create_schema()
    try:
        with store.transaction() as conn:
            store.save_instructions(conn, [_instruction("cell-1", 1)])
        assert history_of(store, "cell-1", NOW - timedelta(days=1), 100) == []
        assert [i.seq for i in store.load_instructions()] == [1]  # the current one still is
    finally:
        store.close()


def test_predictions_are_found_by_id_in_any_number(store):
    from cloud.dashboard.queries import predictions_by_id

    items = [_row(_p(f"id-{i}")) for i in range(1200)]  # more than one IN (...) chunk
    with store.transaction() as conn:
        store.insert_predictions(conn, items)
    found = predictions_by_id(store, [f"id-{i}" for i in range(0, 1200, 7)] + ["unknown"])
    assert sorted(found) == sorted(f"id-{i}" for i in range(0, 1200, 7))
    assert found["id-7"].prediction.cell_id == "cell-1" and found["id-7"].applied


def test_changes_name_who_stored_which_version(store):
    from cloud.dashboard.queries import changes, rules_history

    with store.transaction() as conn:
        store.add_rules(conn, 1, {"a": {}})
        store.add_rules(conn, 2, {"b": {}})
        store.add_change(conn, "alice", "cdm_rules", 2)
    assert [(c.actor, c.kind, c.version) for c in changes(store, 10)] == [("alice", "cdm_rules", 2)]
    assert [(v.version, v.body) for v in rules_history(store, 10)] == [
        (2, {"b": {}}),
        (1, {"a": {}}),
    ]


def test_the_models_of_a_prediction_are_kept_in_a_column_of_their_own_null_when_unnamed(store):
    import json

    from sqlalchemy import select

    from cloud.store import predictions

    refs = [ModelRef(name="safety", version="edge-v1-int8", sha256="5123456789ab")]
    named = _p("named", safety=SafetyEstimate(label="passing", confidence=0.8), models=refs)
    with store.transaction() as conn:
        store.insert_predictions(conn, [_row(named), _row(_p("old")), _row(_p("rule", models=[]))])
    with store.engine.connect() as conn:
        column = dict(conn.execute(select(predictions.c.id, predictions.c.models)).all())
    assert json.loads(column["named"]) == [refs[0].model_dump(mode="json")]
    assert column["old"] is None  # unknown, not "no model"
    assert json.loads(column["rule"]) == []
    got = {r.prediction.id: r.prediction for r in store.predictions_of("cell-1", 10)}
    assert got["named"].models == refs and got["old"].models is None


def test_a_predictions_separation_is_stored_and_read_back(store):
    from shared.messages import Separation, SeparationPair

    separation = Separation(level="danger", speed_scale=0.0, separation_m=0.3, protective_m=0.9,
                            closest=SeparationPair(human_part="head", robot_link="panda_link5"),
                            reason="separation")  # fmt: skip
    with store.transaction() as conn:
        store.insert_predictions(conn, [_row(_p("s", separation=separation)), _row(_p("n"))])
    got = {r.prediction.id: r.prediction for r in store.predictions_of("cell-1", 10)}
    assert got["s"].separation == separation
    assert got["n"].separation is None
