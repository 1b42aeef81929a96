"""The database is slow or locked: stale stops are still served (from memory), /readyz says
the writes fail (without echoing the database's error), every POST gets an answer within its
deadline, and a batch is acknowledged only after a durable commit."""

from __future__ import annotations

import sqlite3
import threading
from contextlib import contextmanager
from pathlib import Path

from cloud.store import Store
from tests.cloud.conftest import EDGE, ROBOT_1, post, prediction
from tests.polling import wait_until


def _db_path(live) -> Path:
    return Path(live.settings.database_url.removeprefix("sqlite:///"))


@contextmanager
def locked(path: Path, release_after: float | None = None):
    """Another process's write transaction holding the SQLite file (what a stuck migration,
    a backup tool or a second writer does), until the block ends or ``release_after`` s."""
    # (timeout: wait for a write of the service's own that is under way)
    conn = sqlite3.connect(path, isolation_level=None, timeout=10, check_same_thread=False)
    conn.execute("BEGIN EXCLUSIVE")
    state = {"held": True}
    guard = threading.Lock()

    def release() -> None:
        with guard:
            if state["held"]:
                conn.execute("ROLLBACK")
                conn.close()
                state["held"] = False

    timer = threading.Timer(release_after, release) if release_after else None
    if timer:
        timer.start()
    try:
        yield state
    finally:
        if timer:
            timer.cancel()
        release()


def _plan(cell="cell-1"):
    return [
        prediction(cell, action="part_picking", safety="passing"),
        prediction(cell, action="robot_leaving", safety="passing"),
    ]


def _stale_stop(robot, what: str) -> dict:
    """The cell's stale stop, once it is served (polling, within 8 s)."""
    return wait_until(
        lambda: (i := robot.get("/v1/cells/cell-1/instruction").json())["basis"]["reason"]
        == "stale" and i,
        timeout=8, what=what,
    )  # fmt: skip


def test_with_the_database_locked_the_stale_stop_is_served_and_readyz_fails(make_server):
    # The probe: with the database locked for 12 s a GET kept serving `move` 7 s past
    # valid_until, and /readyz stayed 200.
    live = make_server(stale_after=1.0)
    with live.client(EDGE) as edge, live.client(ROBOT_1) as robot, live.client(None) as anon:
        moving = post(edge, *_plan()).json()["instructions"][0]
        assert moving["command"]["kind"] == "move"
        with locked(_db_path(live)) as lock:
            stop = _stale_stop(robot, "the stale stop while the database is locked")
            assert lock["held"]
            not_ready = wait_until(
                lambda: (r := anon.get("/readyz")).status_code == 503 and r, timeout=8,
                what="/readyz failing while writes fail",
            )  # fmt: skip
            assert lock["held"]
        assert stop["command"]["kind"] == "stop" and stop["seq"] == moving["seq"] + 1
        detail = not_ready.json()["detail"]
        assert "writ" in detail and "locked" not in detail and "sqlite" not in detail.lower()
        wait_until(lambda: anon.get("/readyz").status_code == 200, what="ready again")
    live.stop()
    store = Store(live.settings.database_url)  # the stop was persisted once the lock went
    try:
        saved = {i.cell_id: i for i in store.load_instructions()}
    finally:
        store.close()
    assert saved["cell-1"].seq == stop["seq"]


def test_a_post_while_the_database_is_locked_gets_503_within_its_deadline(make_server):
    # The lock goes after 4 s, before SQLite's own busy timeout (5 s) would give up: without
    # a deadline the POST would wait for it and succeed late.
    live = make_server(ingest_timeout=1.0)
    with live.client(EDGE) as edge, locked(_db_path(live), release_after=4.0) as lock:
        r = post(edge, prediction("cell-1", safety="passing"))
        held = lock["held"]
    assert held  # answered while the database was still locked, not after
    assert r.status_code == 503 and r.headers["retry-after"] == "1"
    assert "retry" in r.json()["detail"]


def test_seq_keeps_increasing_across_a_restart_after_a_stop_served_only_from_memory(
    make_server,
):
    live = make_server(stale_after=0.5)
    with live.client(EDGE) as edge, live.client(ROBOT_1) as robot:
        first = post(edge, *_plan()).json()["instructions"][0]
        with locked(_db_path(live)):
            stop = _stale_stop(robot, "the stale stop from memory")
            stopper = threading.Thread(target=live.stop)  # shuts down with the write owed
            stopper.start()
            stopper.join(20)
    again = make_server(stale_after=0.5)
    with again.client(ROBOT_1) as robot:
        after = robot.get("/v1/cells/cell-1/instruction").json()
    assert first["seq"] < stop["seq"] < after["seq"]


def test_sqlite_commits_are_durable_before_a_batch_is_acknowledged(tmp_path):
    store = Store(f"sqlite:///{tmp_path / 'd.db'}")
    try:
        with store.transaction() as conn:
            level = conn.exec_driver_sql("PRAGMA synchronous").scalar_one()
    finally:
        store.close()
    assert level == 2  # FULL: fsync on every commit, so an acknowledged batch survives a crash
