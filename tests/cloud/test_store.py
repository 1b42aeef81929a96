"""The store on a real database: SQLite, and PostgreSQL when HRC_TEST_POSTGRES_URL is set."""

from __future__ import annotations

from datetime import UTC, datetime, timedelta, timezone

import pytest

from cloud.errors import StoreError
from cloud.store import Store
from shared.messages import Basis, Command, Instruction, Prediction
from shared.vocab import CommandKind, Reason, SafetyLevel

NOW = datetime(2026, 3, 1, 12, 0, tzinfo=UTC)


def _p(pid: str, cell: str = "cell-1", offset_h: int = 0) -> Prediction:
    tz = timezone(timedelta(hours=offset_h))
    return Prediction(id=pid, cell_id=cell, camera_id="cam", edge_id="e",
                      captured_at=NOW.astimezone(tz))  # fmt: skip


def _instruction(cell: str, seq: int) -> Instruction:
    return Instruction(
        cell_id=cell, seq=seq, issued_at=NOW, valid_until=NOW + timedelta(seconds=2),
        safety_level=SafetyLevel.DANGER, plan=None,
        command=Command(kind=CommandKind.STOP, speed_scale=0.0), basis=Basis(reason=Reason.STALE),
    )  # fmt: skip


@pytest.fixture
def store(database_url):
    s = Store(database_url)
    s.create_schema()
    yield s
    s.close()


def test_insert_returns_only_new_ids_and_keeps_the_first_copy(store):
    with store.transaction() as conn:
        assert store.insert_predictions(conn, [(_p("a"), NOW), (_p("b", offset_h=5), NOW)]) == {
            "a", "b"}  # fmt: skip
    with store.transaction() as conn:
        assert store.insert_predictions(conn, [(_p("a", "cell-9"), NOW), (_p("c"), NOW)]) == {"c"}
    records = store.predictions_of("cell-1", 10)
    assert [r.prediction.id for r in records] == ["c", "b", "a"]  # newest first
    assert records[1].prediction.captured_at == NOW  # same instant, offset kept in the body
    assert store.predictions_of("cell-9", 10) == []
    assert store.count_predictions() == 3


def test_a_failed_transaction_stores_nothing_and_the_next_one_works(store):
    with pytest.raises(RuntimeError), store.transaction() as conn:
        store.insert_predictions(conn, [(_p("x"), NOW)])
        raise RuntimeError("boom")
    assert store.count_predictions() == 0
    with store.transaction() as conn:
        assert store.insert_predictions(conn, [(_p("x"), NOW)]) == {"x"}


def test_not_applied_flag_and_instruction_upsert(store):
    with store.transaction() as conn:
        store.insert_predictions(conn, [(_p("late"), NOW)])
        store.mark_not_applied(conn, ["late"])
        store.save_instructions(conn, [_instruction("cell-1", 1), _instruction("cell-2", 1)])
    with store.transaction() as conn:
        store.save_instructions(conn, [_instruction("cell-1", 7)])
    assert store.predictions_of("cell-1", 1)[0].applied is False
    assert sorted((i.cell_id, i.seq) for i in store.load_instructions()) == [
        ("cell-1", 7), ("cell-2", 1)]  # fmt: skip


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
