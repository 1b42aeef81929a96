"""Optional latched stop (off by default): a cell configured with ``latch_danger`` keeps a
danger stop until an authenticated acknowledgement, even when perception says safe again;
acknowledgements are audited."""

from __future__ import annotations

import json
import sqlite3
import threading
import time

import pytest

from cloud.engine.records import acknowledgements_of
from cloud.store import Store
from tests.cloud.conftest import ADMIN, EDGE, ROBOT_1, ROBOT_2, post, prediction


def _cells_file(tmp_path, latch: bool):
    path = tmp_path / "cells.json"
    path.write_text(json.dumps({"cells": {"cell-1": {
        "tool_storage": {"x": 1, "y": 0}, "handover": {"x": 2, "y": 0}, "follow_distance": 1,
        "latch_danger": latch}}}))  # fmt: skip
    return path


def _plan():
    return [
        prediction("cell-1", action="part_picking", safety="passing"),
        prediction("cell-1", action="robot_leaving", safety="passing"),
    ]


def _danger_then_safe(edge):
    first = post(edge, *_plan()).json()["instructions"][0]
    danger = post(edge, prediction("cell-1", safety="dangerous_observation"))
    safe = post(edge, prediction("cell-1", safety="passing"))
    return first, danger.json()["instructions"][0], safe.json()["instructions"][0]


def test_without_latching_a_danger_stop_ends_when_perception_is_safe_again(make_server, tmp_path):
    live = make_server(cells_file=_cells_file(tmp_path, latch=False))
    with live.client(EDGE) as edge:
        _, danger, safe = _danger_then_safe(edge)
    assert danger["command"]["kind"] == "stop"
    assert safe["command"]["kind"] == "move"


def test_a_latched_danger_stop_holds_until_acknowledged_and_the_ack_is_audited(
    make_server, tmp_path
):
    live = make_server(cells_file=_cells_file(tmp_path, latch=True))
    with live.client(EDGE) as edge, live.client(ADMIN) as admin:
        first, danger, safe = _danger_then_safe(edge)
        assert first["command"]["kind"] == "move"
        assert danger["command"]["kind"] == "stop" and danger["basis"]["reason"] == "danger"
        assert safe["command"]["kind"] == "stop" and safe["basis"]["reason"] == "latched"
        assert safe["safety_level"] == "danger"
        assert safe["basis"]["safety_state"] == "passing"  # what perception says now
        r = admin.post("/v1/cells/cell-1/acknowledge")
        assert r.status_code == 200, r.text
        after = r.json()
        assert after["command"]["kind"] == "move" and after["seq"] > safe["seq"]
        again = admin.post("/v1/cells/cell-1/acknowledge")
        assert again.status_code == 409 and "not latched" in again.json()["detail"]
        audit = admin.get("/v1/cells/cell-1/acknowledgements").json()["acknowledgements"]
        assert [(a["by"], a["latched_seq"]) for a in audit] == [("admin#0", danger["seq"])]
    live.stop()
    store = Store(live.settings.database_url)
    try:
        acks = acknowledgements_of(store, "cell-1")
    finally:
        store.close()
    assert [(a.cell_id, a.by, a.latched_seq) for a in acks] == [
        ("cell-1", "admin#0", danger["seq"])
    ]


def test_an_acknowledgement_while_perception_still_says_danger_is_refused(make_server, tmp_path):
    live = make_server(cells_file=_cells_file(tmp_path, latch=True))
    with live.client(EDGE) as edge, live.client(ADMIN) as admin:
        post(edge, prediction("cell-1", safety="dangerous_observation"))
        r = admin.post("/v1/cells/cell-1/acknowledge")
        assert r.status_code == 409 and "danger" in r.json()["detail"]
        assert admin.get("/v1/cells/cell-1/instruction").json()["command"]["kind"] == "stop"


def test_a_latched_stop_survives_a_restart(make_server, tmp_path):
    cells = _cells_file(tmp_path, latch=True)
    live = make_server(cells_file=cells)
    with live.client(EDGE) as edge:
        _danger_then_safe(edge)
    live.stop()
    again = make_server(cells_file=cells)
    with again.client(EDGE) as edge:
        inst = post(edge, *_plan()).json()["instructions"][0]
    assert inst["command"]["kind"] == "stop" and inst["basis"]["reason"] == "latched"


def test_only_admin_or_an_allowed_role_may_acknowledge_and_only_its_own_cells(
    make_server, tmp_path
):
    cells = _cells_file(tmp_path, latch=True)
    live = make_server(cells_file=cells)
    with live.client(ROBOT_1) as robot, live.client(EDGE) as edge:
        _danger_then_safe(edge)
        assert robot.post("/v1/cells/cell-1/acknowledge").status_code == 403
    live.stop()
    allowed = make_server(cells_file=cells, acknowledge_roles=["robot"])
    with allowed.client(ROBOT_1) as robot, allowed.client(ROBOT_2) as other:
        with allowed.client(EDGE) as edge:  # fresh perception after the restart
            post(edge, prediction("cell-1", safety="passing"))
        assert other.post("/v1/cells/cell-1/acknowledge").status_code == 403  # not its cell
        assert robot.post("/v1/cells/cell-1/acknowledge").status_code == 200


# ---- durability: the latch is stored before its danger stop reaches a robot ----------------


def _latching_engine(tmp_path, published):
    from cloud.cells import DEFAULT_CELL, CellsConfig
    from cloud.engine.loop import Engine
    from cloud.metrics import Metrics
    from cloud.settings import Settings

    store = Store(f"sqlite:///{tmp_path / 'latch.db'}")
    store.create_schema()
    cells = CellsConfig({"cell-1": DEFAULT_CELL.model_copy(update={"latch_danger": True})})
    engine = Engine(store, Settings(stale_after=5.0), cells, Metrics(), published)
    engine.start()
    return engine, store


def _p(safety: str, action: str | None = None):
    from shared.messages import Prediction

    return Prediction.model_validate(prediction("cell-1", action=action, safety=safety))


def _latches_on_disk(path) -> dict[str, int]:
    """The latch table as another process would read it (its own connection)."""
    db = sqlite3.connect(path, timeout=10)
    try:
        return dict(db.execute("SELECT cell_id, seq FROM cell_latches").fetchall())
    finally:
        db.close()


def test_a_danger_stop_reaches_robots_only_after_its_latch_is_stored(tmp_path):
    seen_on_disk: list[tuple[str, int, dict[str, int]]] = []

    def publish(instructions) -> None:
        for inst in instructions:
            if inst.cell_id == "cell-1" and inst.command.kind == "stop" and inst.seq:
                reason = inst.basis.reason.value
                seen_on_disk.append((reason, inst.seq, _latches_on_disk(tmp_path / "latch.db")))

    engine, store = _latching_engine(tmp_path, publish)
    try:
        engine.ingest([_p("passing", "part_picking"), _p("passing", "robot_leaving")]).result(10)
        engine.ingest([_p("dangerous_observation")]).result(10)
        engine.ingest([_p("passing")]).result(10)
    finally:
        engine.stop()
        store.close()
    dangers = [(seq, disk) for reason, seq, disk in seen_on_disk if reason in ("danger", "latched")]
    assert dangers, seen_on_disk
    first_seq = dangers[0][0]
    assert all(disk == {"cell-1": first_seq} for _, disk in dangers), seen_on_disk


def test_a_latch_that_cannot_be_stored_still_stops_the_cell_and_holds_it(tmp_path, monkeypatch):
    from cloud.engine import records
    from cloud.errors import ConflictError, StoreError

    failing = threading.Event()
    failing.set()
    real = records.set_latches

    def set_latches(conn, latched):
        if latched and failing.is_set():
            raise StoreError("database: injected failure (latch)")
        return real(conn, latched)

    monkeypatch.setattr(records, "set_latches", set_latches)
    published = []
    engine, store = _latching_engine(tmp_path, published.extend)
    try:
        engine.ingest([_p("passing", "part_picking"), _p("passing", "robot_leaving")]).result(10)
        assert engine.current("cell-1").command.kind == "move"
        danger = engine.ingest([_p("dangerous_observation")]).result(10)
        assert danger.instructions[0].command.kind == "stop"  # stopped, though not stored
        assert published[-1].command.kind == "stop"
        engine.ingest([_p("passing")]).result(10)
        assert engine.current("cell-1").command.kind == "stop"  # not left while owed
        with pytest.raises(ConflictError, match="not stored"):
            engine.acknowledge("cell-1", "admin#0").result(10)
        assert engine.current("cell-1").command.kind == "stop"
        failing.clear()  # the database recovers: the owed latch is written
        deadline = time.monotonic() + 20
        while "cell-1" not in _latches_on_disk(tmp_path / "latch.db"):
            assert time.monotonic() < deadline, "the owed latch was never stored"
            time.sleep(0.05)
        engine.ingest([_p("passing")]).result(10)
        assert engine.current("cell-1").command.kind == "stop"  # latched, and stored now
        after = engine.acknowledge("cell-1", "admin#0").result(10)
        assert after.command.kind == "move"
    finally:
        engine.stop()
        store.close()


def test_an_acknowledgement_while_perception_is_stale_is_refused(make_server, tmp_path):
    live = make_server(cells_file=_cells_file(tmp_path, latch=True), stale_after=1.0)
    with live.client(EDGE) as edge, live.client(ADMIN) as admin:
        _danger_then_safe(edge)
        time.sleep(1.5)  # no perception since: the cell is stale
        r = admin.post("/v1/cells/cell-1/acknowledge")
        assert r.status_code == 409, r.text
        assert "stale" in r.json()["detail"]
        inst = admin.get("/v1/cells/cell-1/instruction").json()
        assert inst["command"]["kind"] == "stop" and inst["basis"]["reason"] == "latched"
        post(edge, prediction("cell-1", safety="passing"))  # fresh and not danger: released
        assert admin.post("/v1/cells/cell-1/acknowledge").status_code == 200


def test_a_latching_stop_is_published_though_the_database_does_not_answer(tmp_path, monkeypatch):
    from cloud.engine import records
    from cloud.errors import ConflictError

    stuck, entered = threading.Event(), threading.Event()
    real = records.set_latches

    def set_latches(conn, latched):
        if latched:
            entered.set()
            stuck.wait(30)  # a locked database: the latch write does not return
        return real(conn, latched)

    monkeypatch.setattr(records, "set_latches", set_latches)
    published = []
    engine, store = _latching_engine(tmp_path, published.extend)
    try:
        engine.ingest([_p("passing", "part_picking"), _p("passing", "robot_leaving")]).result(10)
        danger = engine.ingest([_p("dangerous_observation")]).result(10)
        assert entered.is_set()  # answered while the latch write hangs
        assert danger.instructions[0].command.kind == "stop"
        assert [i.command.kind for i in published if i.cell_id == "cell-1"][-1] == "stop"
        with pytest.raises(ConflictError, match="not stored"):
            engine.acknowledge("cell-1", "admin#0").result(10)
        stuck.set()
        deadline = time.monotonic() + 20
        while "cell-1" not in _latches_on_disk(tmp_path / "latch.db"):
            assert time.monotonic() < deadline, "the latch was never stored"
            time.sleep(0.05)
    finally:
        stuck.set()
        engine.stop()
        store.close()
