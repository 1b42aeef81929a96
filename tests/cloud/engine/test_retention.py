"""Retention: predictions and instruction history older than ``retention_days`` are pruned
by a background job in bounded batches; what the engine still needs stays (each cell's latest
instruction, owner epochs, an unacknowledged latch with its stop and its evidence). SQLite, and
PostgreSQL when HRC_TEST_POSTGRES_URL is set."""

from __future__ import annotations

import re
import sqlite3
import time
from datetime import UTC, datetime, timedelta

import pytest
from sqlalchemy import event, insert, select, text

from cloud.engine import records
from cloud.engine.retention import _LOCK_KEY, Pruner
from cloud.metrics import Metrics
from cloud.settings import Settings
from cloud.store import Store, Stored, cell_latches, instruction_history, predictions
from shared.messages import Basis, Command, Instruction, Prediction
from shared.vocab import CommandKind, Reason, SafetyLevel
from tests.cloud.conftest import EDGE, empty_postgres, post, prediction

DAY = 86400.0
NOW = time.time()


def _at(days_ago: float) -> datetime:
    return datetime.fromtimestamp(NOW - days_ago * DAY, UTC)


def _stored(pid: str, cell: str, days_ago: float) -> Stored:
    at = _at(days_ago)
    p = Prediction(id=pid, cell_id=cell, camera_id="cam", edge_id="e", captured_at=at)
    return Stored(p, at, at, "applied")


def _instruction(cell: str, seq: int, days_ago: float) -> Instruction:
    at = _at(days_ago)
    return Instruction(
        cell_id=cell, seq=seq, issued_at=at, valid_until=at + timedelta(seconds=2),
        safety_level=SafetyLevel.DANGER, plan=None,
        command=Command(kind=CommandKind.STOP, speed_scale=0.0), basis=Basis(reason=Reason.DANGER),
    )  # fmt: skip


def _history(store: Store, *items: tuple[str, int, float]) -> None:
    rows = [
        {
            "cell_id": c,
            "seq": s,
            "issued_at": _at(d),
            "body": _instruction(c, s, d).model_dump_json(),
        }
        for c, s, d in items
    ]
    with store.transaction() as conn:
        conn.execute(insert(instruction_history), rows)


def _ids(store: Store) -> set[str]:
    with store.reading("test") as conn:
        return set(conn.scalars(select(predictions.c.id)))


def _history_rows(store: Store) -> set[tuple[str, int]]:
    h = instruction_history.c
    with store.reading("test") as conn:
        return {(c, s) for c, s in conn.execute(select(h.cell_id, h.seq))}


def _pruned(metrics: Metrics, table: str) -> float:
    return metrics.pruned.labels(table)._value.get()


@pytest.fixture
def store(database_url):
    # no history prune of its own while the test saves instructions
    s = Store(database_url, history_seconds=1000 * DAY, clock=lambda: NOW)
    s.create_schema()
    yield s
    s.close()


def _deletes(store: Store, table: str) -> list[int]:
    """The row counts of the DELETE statements on ``table`` from now on (what the database
    reported, statement by statement)."""
    counts: list[int] = []

    def seen(conn, cursor, statement, parameters, context, executemany) -> None:
        if re.match(rf"\s*DELETE FROM {table}\b", statement, re.IGNORECASE):
            counts.append(cursor.rowcount)

    event.listen(store.engine, "after_cursor_execute", seen)
    return counts


def _pruner(store: Store, metrics: Metrics, batch: int, retention_days: float = 30.0) -> Pruner:
    return Pruner(
        store, metrics, retention=retention_days * DAY, batch=batch, pause=0.0, clock=lambda: NOW
    )


def test_rows_older_than_retention_are_removed_in_batches_of_the_configured_size(store):
    with store.transaction() as conn:
        old = [_stored(f"old-{i}", "cell-a", 31 + i / 10) for i in range(25)]
        store.insert_predictions(conn, old)
        store.insert_predictions(conn, [_stored(f"new-{i}", "cell-a", 29) for i in range(5)])
    _history(store, *[("cell-a", s, 40) for s in range(1, 13)], ("cell-a", 13, 1))
    metrics = Metrics()
    removed = _deletes(store, "predictions")
    history_removed = _deletes(store, "instruction_history")

    _pruner(store, metrics, batch=10).prune()

    assert _ids(store) == {f"new-{i}" for i in range(5)}
    assert removed == [10, 10, 5]
    assert _history_rows(store) == {("cell-a", 13)}
    assert history_removed == [10, 2]
    assert _pruned(metrics, "predictions") == 25
    assert _pruned(metrics, "instruction_history") == 12
    # nothing left to prune: a second pass deletes nothing and counts nothing
    _pruner(store, metrics, batch=10).prune()
    assert _pruned(metrics, "predictions") == 25


def test_an_unacknowledged_latch_keeps_its_stop_its_evidence_and_the_cells_latest_instruction(
    store,
):
    latched_seq = 7 << records.EPOCH_SHIFT | 3
    with store.transaction() as conn:
        store.insert_predictions(
            conn,
            [
                _stored("latched-evidence", "cell-l", 35.001),  # just before its latch
                _stored("latched-ancient", "cell-l", 70),  # retention before the latch
                _stored("other-old", "cell-n", 35.001),
            ],
        )
        store.save_instructions(conn, [_instruction("cell-n", 5, 40)])  # its latest, old
        conn.execute(
            insert(cell_latches), [{"cell_id": "cell-l", "seq": latched_seq, "latched_at": _at(35)}]
        )
    _history(store, ("cell-l", latched_seq - 1, 35.01), ("cell-l", latched_seq, 35))
    epoch_before = records.bump_epochs(store, ["cell-n"], "test")["cell-n"].epoch
    metrics = Metrics()

    _pruner(store, metrics, batch=2).prune()

    assert _ids(store) == {"latched-evidence"}
    assert ("cell-l", latched_seq) in _history_rows(store)
    assert ("cell-l", latched_seq - 1) not in _history_rows(store)
    assert records.load_latches(store) == {"cell-l": latched_seq}
    assert [(i.cell_id, i.seq) for i in store.load_instructions()] == [("cell-n", 5)]
    assert records.bump_epochs(store, ["cell-n"], "test")["cell-n"].epoch == epoch_before + 1

    # once acknowledged, the cell's old rows age out like every other cell's
    with store.transaction() as conn:
        records.acknowledge(conn, "cell-l", "admin", latched_seq)
    _pruner(store, metrics, batch=2).prune()
    assert _ids(store) == set()
    assert _history_rows(store) == set()


def test_the_history_prune_while_saving_instructions_keeps_an_unacknowledged_latched_stop(
    database_url,
):
    clock = [NOW]
    store = Store(database_url, history_seconds=600, clock=lambda: clock[0])
    store.create_schema()
    try:
        with store.transaction() as conn:
            conn.execute(
                insert(cell_latches), [{"cell_id": "cell-l", "seq": 9, "latched_at": _at(1)}]
            )
            store.save_instructions(conn, [_instruction("cell-l", 9, 1), _instruction("n", 2, 1)])
        _history(store, ("cell-l", 8, 1))
        clock[0] += 2.0  # the next save prunes again
        with store.transaction() as conn:
            store.save_instructions(conn, [_instruction("n", 3, 0)])
        assert _history_rows(store) == {("cell-l", 9), ("n", 3)}
    finally:
        store.close()


@pytest.mark.postgres
def test_replicas_on_one_postgresql_database_prune_one_at_a_time():
    store = Store(empty_postgres(), clock=lambda: NOW)
    store.create_schema()
    try:
        with store.transaction() as conn:
            store.insert_predictions(conn, [_stored("old", "cell-a", 40)])
        metrics = Metrics()
        with store.engine.begin() as other:  # another replica, part way through a batch
            other.execute(text("SELECT pg_advisory_xact_lock(:k)"), {"k": _LOCK_KEY})
            _pruner(store, metrics, batch=10).prune()
            assert _ids(store) == {"old"}
        _pruner(store, metrics, batch=10).prune()
        assert _ids(store) == set()
        assert _pruned(metrics, "predictions") == 1
    finally:
        store.close()


def test_without_retention_nothing_is_pruned(store):
    with store.transaction() as conn:
        store.insert_predictions(conn, [_stored("ancient", "cell-a", 3650)])
    metrics = Metrics()
    _pruner(store, metrics, batch=10, retention_days=0).prune()
    assert _ids(store) == {"ancient"}


def test_a_new_sqlite_file_gives_pruned_pages_back(tmp_path):
    path = tmp_path / "cloud.db"
    store = Store(f"sqlite:///{path}", clock=lambda: NOW)
    store.create_schema()
    try:
        with store.transaction() as conn:
            store.insert_predictions(
                conn, [_stored(f"old-{i}-" + "x" * 100, "cell-a", 40) for i in range(3000)]
            )
        with sqlite3.connect(path) as db:
            assert db.execute("PRAGMA auto_vacuum").fetchone()[0] == 2  # incremental
            before = db.execute("PRAGMA page_count").fetchone()[0]
        _pruner(store, Metrics(), batch=500).prune()
        with sqlite3.connect(path) as db:
            after = db.execute("PRAGMA page_count").fetchone()[0]
            free = db.execute("PRAGMA freelist_count").fetchone()[0]
        assert after < before / 2
        assert free == 0
    finally:
        store.close()


def test_the_retention_settings_are_read_from_the_environment(monkeypatch):
    monkeypatch.setenv("HRC_CLOUD_RETENTION_DAYS", "7")
    monkeypatch.setenv("HRC_CLOUD_RETENTION_BATCH", "250")
    s = Settings()
    assert (s.retention_days, s.retention_batch) == (7.0, 250)
    assert Settings.model_fields["retention_days"].default == 30.0


def _metric(live, table: str) -> float:
    return _pruned(live.server.config.app.state.services.metrics, table)


def test_the_engine_keeps_answering_while_old_rows_are_pruned(make_server, tmp_path):
    url = f"sqlite:///{tmp_path / 'cloud.db'}"
    old = 20_000
    store = Store(url)
    store.create_schema()
    with store.transaction() as conn:
        store.insert_predictions(conn, [_stored(f"old-{i}", "cell-1", 40) for i in range(old)])
    store.close()

    live = make_server(
        database_url=url, retention_days=30, retention_batch=100, retention_pause=0.02
    )
    answered, during = [], 0
    with live.client(EDGE) as edge:
        deadline = time.monotonic() + 120
        pruned = _metric(live, "predictions")
        while pruned < old and time.monotonic() < deadline:
            r = post(edge, prediction("cell-1", action="part_picking", safety="passing"))
            answered.append((r.status_code, r.json().get("accepted")))
            after = _metric(live, "predictions")
            if pruned > 0 and after < old:
                during += 1  # answered while the pruner was part way through
            pruned = after
        assert pruned == old
        assert answered and all(a == (200, 1) for a in answered)
        assert during >= 1, (during, len(answered))
    check = Store(url)
    try:
        assert check.count_predictions() == len(answered)  # the old ones gone, the new kept
    finally:
        check.close()
