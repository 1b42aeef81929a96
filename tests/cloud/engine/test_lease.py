"""One engine per cell (DESIGN.md section 8): on SQLite one engine per database file (a second
process exits non-zero with one line), on PostgreSQL a lease per cell (advisory locks). A
process that cannot own a cell answers it only with a stop; seq stays strictly increasing
across restarts and owner changes (an owner epoch in the seq)."""

from __future__ import annotations

import os
import subprocess
import sys

import httpx
import pytest
from sqlalchemy import text

from cloud.engine.lease import AdvisoryLease, lock_key, open_lease
from cloud.engine.writer import Batch, Owed, Work, Writer
from cloud.errors import NotOwnerError
from cloud.store import Store
from tests.cloud.conftest import (
    EDGE,
    ROBOT_1,
    auth,
    empty_postgres,
    post,
    prediction,
    start_live,
    write_tokens,
)
from tests.cloud.test_cli import Proc, _env
from tests.polling import wait_until

# ---- SQLite: one engine per database file ------------------------------------------------


def test_a_second_hrc_cloud_on_the_same_sqlite_file_exits_non_zero_with_one_line(tmp_path):
    # The probe: two workers answered the same cell with seq 9 stop and seq 3 hold alternately.
    env = _env(tmp_path, HRC_CLOUD_TOKENS_FILE=str(write_tokens(tmp_path / "tokens.json")))
    first = Proc(["cloud", "--port", "0"], env, tmp_path)
    second = None
    try:
        url = first.value("HRC_CLOUD_URL")
        second = Proc(["cloud", "--port", "0"], env, tmp_path)
        assert second.p.wait(30) == 1
        err = second.p.stderr.read().strip().splitlines()
        assert len(err) == 1, err
        assert "cli.db" in err[0] and "another" in err[0] and "one engine" in err[0]
        with httpx.Client(base_url=url, headers=auth(EDGE), timeout=10) as c:
            assert post(c, prediction("cell-1", safety="passing")).status_code == 200
    finally:
        first.stop()
        if second is not None and second.p.poll() is None:  # (it started: a failure)
            second.stop()


@pytest.mark.parametrize("link", ["symlink", "hardlink"])
def test_a_second_hrc_cloud_on_another_name_of_the_same_file_is_refused_naming_the_holder(
    tmp_path, link
):
    # The probe: a second engine through a symlink started (the lock was named after the path
    # as given), and the two answered safe move and danger stop for one cell.
    tokens = str(write_tokens(tmp_path / "tokens.json"))
    first = Proc(["cloud", "--port", "0"], _env(tmp_path, HRC_CLOUD_TOKENS_FILE=tokens), tmp_path)
    second = None
    try:
        url = first.value("HRC_CLOUD_URL")
        other = tmp_path / "other" / "alias.db"
        other.parent.mkdir()
        if link == "symlink":
            other.symlink_to(tmp_path / "cli.db")
        else:
            os.link(tmp_path / "cli.db", other)
        env = _env(tmp_path, HRC_CLOUD_TOKENS_FILE=tokens, HRC_DATABASE_URL=f"sqlite:///{other}")
        second = Proc(["cloud", "--port", "0"], env, tmp_path)
        assert second.p.wait(30) == 1
        err = second.p.stderr.read().strip().splitlines()
        assert len(err) == 1, err
        assert "alias.db" in err[0] and "another engine" in err[0], err[0]
        assert f"pid {first.p.pid}" in err[0], err[0]  # the holder
        with httpx.Client(base_url=url, headers=auth(EDGE), timeout=10) as c:
            assert post(c, prediction("cell-1", safety="passing")).status_code == 200
    finally:
        first.stop()
        if second is not None and second.p.poll() is None:  # (it started: a failure)
            second.stop()


def test_an_engine_whose_database_file_was_taken_by_another_writes_nothing_more(tmp_path):
    # Should the file lock ever fail to exclude (a lock lost on a network file system, the
    # file swapped under a running engine), the ownership epoch still fences every write.
    url = f"sqlite:///{tmp_path / 'cloud.db'}"
    a_store, b_store = Store(url), Store(url)
    a_store.create_schema()
    a = open_lease(a_store, 2.0, owner="owner-a")
    writer = Writer(a_store, a)
    ran = []
    b = None
    try:
        assert a.claim(["cell-x"]) == {"cell-x": 0}
        a.lock.release()  # the lock no longer excludes anybody
        b = open_lease(b_store, 2.0, owner="owner-b")
        work = Work(lambda conn: ran.append(1), frozenset({"cell-x"}))
        outcome = writer.submit(Batch(set(), Owed(), [work])).result(30)
        assert ran == []
        assert isinstance(outcome.results[0], NotOwnerError)
        assert outcome.claimed == {"cell-x": None} and not a.owns("cell-x")
        assert a.problem is not None and "another engine" in a.problem
        # nor may it take the cell again (a new epoch would be a write)
        again = writer.submit(Batch({"cell-x"}, Owed(), [work])).result(30)
        assert ran == [] and isinstance(again.results[0], NotOwnerError)
        assert b.claim(["cell-x"]) == {"cell-x": 1}
    finally:
        writer.close(wait=True)
        a.close()
        if b is not None:
            b.close()
        a_store.close(), b_store.close()


def test_a_running_engine_whose_file_was_taken_answers_only_stops_and_is_not_ready(tmp_path):
    from cloud.settings import Settings

    url = f"sqlite:///{tmp_path / 'cloud.db'}"
    settings = Settings(database_url=url, tokens_file=write_tokens(tmp_path / "t.json"))
    a = start_live(settings)
    b_store, b = Store(url), None
    try:
        with a.client(EDGE) as edge, a.client(ROBOT_1) as robot:
            plan = [prediction("cell-1", action=act, safety="passing")
                    for act in ("part_picking", "robot_leaving")]  # fmt: skip
            assert post(edge, *plan).json()["instructions"][0]["command"]["kind"] == "move"
            a.server.config.app.state.services.engine.lease.lock.release()
            b = open_lease(b_store, 2.0, owner="owner-b")
            wait_until(
                lambda: _instruction(robot)["basis"]["reason"] == "not_owner",
                timeout=10,
                what="the engine the file was taken from answering not_owner",
            )
            assert post(edge, *plan).status_code == 503
            assert _instruction(robot)["command"]["kind"] == "stop"
            ready = robot.get("/readyz")
            assert ready.status_code == 503 and "another engine" in ready.json()["detail"]
    finally:
        a.stop()
        if b is not None:
            b.close()
        b_store.close()


@pytest.mark.slow
def test_uvicorn_with_two_workers_on_one_sqlite_file_stops_instead_of_splitting_cells(tmp_path):
    env = _env(tmp_path, HRC_CLOUD_TOKENS_FILE=str(write_tokens(tmp_path / "tokens.json")))
    proc = subprocess.run(
        [sys.executable, "-m", "uvicorn", "--factory", "cloud.app:create_app",
         "--workers", "2", "--port", "0", "--host", "127.0.0.1"],
        env=env, cwd=tmp_path, capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert "one engine per database file" in proc.stderr
    assert "failed to start, stopping the parent process" in proc.stderr


# ---- PostgreSQL: a lease per cell ----------------------------------------------------------


@pytest.fixture
def pg_url():
    return empty_postgres()


def _holder_of(url: str, cell: str) -> list[int]:
    """Backend pids holding the cell's advisory lock (pg_locks splits a bigint key)."""
    key = lock_key(cell) & 0xFFFFFFFFFFFFFFFF
    store = Store(url)
    try:
        with store.engine.connect() as conn:
            return list(conn.execute(text(
                "SELECT pid FROM pg_locks WHERE locktype = 'advisory' AND granted "
                "AND classid::bigint = :hi AND objid::bigint = :lo AND objsubid = 1"),
                {"hi": key >> 32, "lo": key & 0xFFFFFFFF}).scalars())  # fmt: skip
    finally:
        store.close()


def _kill_backends(url: str, pids: list[int]) -> None:
    """Terminate the sessions and wait until they are gone (termination is a signal: the
    session, and its locks, end a moment after pg_terminate_backend returns)."""
    store = Store(url)
    try:
        # (autocommit: pg_stat_activity is a snapshot per transaction)
        with store.engine.connect().execution_options(isolation_level="AUTOCOMMIT") as conn:
            for pid in pids:
                conn.execute(text("SELECT pg_terminate_backend(:p)"), {"p": pid})

            def gone() -> bool:
                q = text("SELECT count(*) FROM pg_stat_activity WHERE pid = ANY(:p)")
                return conn.execute(q, {"p": list(pids)}).scalar_one() == 0

            wait_until(gone, timeout=10, what="the terminated sessions gone")
    finally:
        store.close()


@pytest.mark.postgres
def test_two_leases_on_one_postgres_never_own_the_same_cell_and_epochs_increase(pg_url):
    a_store, b_store = Store(pg_url), Store(pg_url)
    a_store.create_schema()
    a, b = AdvisoryLease(a_store, "owner-a"), AdvisoryLease(b_store, "owner-b")
    try:
        a.open(), b.open()
        assert a.claim(["cell-x", "cell-y"]) == {"cell-x": 0, "cell-y": 0}
        assert b.claim(["cell-x"]) == {"cell-x": None}
        assert a.owns("cell-x") and not b.owns("cell-x")
        a.close()  # a's session ends: PostgreSQL releases its locks
        assert b.claim(["cell-x"]) == {"cell-x": 1}
        assert b.owns("cell-x")
    finally:
        a.close(), b.close()
        a_store.close(), b_store.close()


@pytest.mark.postgres
def test_a_write_for_a_cell_taken_over_meanwhile_is_fenced_off_by_its_epoch(pg_url):
    # a's lease session dies and b takes the cell before a's keeper has noticed: a's next
    # write for it must not happen (its writer connection still works).
    a_store, b_store = Store(pg_url), Store(pg_url)
    a_store.create_schema()
    a, b = AdvisoryLease(a_store, "owner-a"), AdvisoryLease(b_store, "owner-b")
    writer = Writer(a_store, a)
    ran = []
    try:
        a.open(), b.open()
        assert a.claim(["cell-x"]) == {"cell-x": 0}
        _kill_backends(pg_url, _holder_of(pg_url, "cell-x"))
        assert b.claim(["cell-x"]) == {"cell-x": 1}
        assert a.owns("cell-x")  # a has not noticed yet
        work = Work(lambda conn: ran.append(1), frozenset({"cell-x"}))
        outcome = writer.submit(Batch(set(), Owed(), [work])).result(30)
    finally:
        writer.close(wait=True)
        a.close(), b.close()
        a_store.close(), b_store.close()
    assert ran == []
    assert isinstance(outcome.results[0], NotOwnerError)
    assert outcome.claimed == {"cell-x": None} and not a.owns("cell-x")


def _instruction(client) -> dict:
    return client.get("/v1/cells/cell-1/instruction").json()


def _owns(live, cell: str) -> bool:
    return live.server.config.app.state.services.engine.lease.owns(cell)


@pytest.mark.postgres
def test_a_second_engine_on_postgres_shows_the_owners_instruction_and_can_take_the_cell_over(
    pg_url, tmp_path
):
    from cloud.settings import Settings

    tokens = write_tokens(tmp_path / "t.json")
    settings = Settings(database_url=pg_url, tokens_file=tokens, stale_after=5.0)
    a = start_live(settings)
    b = None
    try:
        with a.client(EDGE) as edge:
            plan = [prediction("cell-1", action=a, safety="passing")
                    for a in ("part_picking", "robot_leaving")]  # fmt: skip
            moving = post(edge, *plan)
            last_a = moving.json()["instructions"][0]
            assert last_a["command"]["kind"] == "move"
        b = start_live(settings)
        with b.client(ROBOT_1) as robot_b, b.client(EDGE) as edge_b, a.client(ROBOT_1) as robot_a:
            # b decides nothing for the cell: it shows what its owner issued (LISTEN/NOTIFY)
            wait_until(lambda: _instruction(robot_b) == last_a, what="b showing a's instruction")
            assert not _owns(b, "cell-1")
            # and has no address of a to forward to (these servers advertise none): 503
            r = post(edge_b, prediction("cell-1", safety="passing"))
            assert r.status_code == 503 and "another engine" in r.json()["detail"]
            # a's lease session dies (a cut connection, a killed replica's socket)
            holders = _holder_of(pg_url, "cell-1")
            assert len(holders) == 1
            _kill_backends(pg_url, holders)

            def owner():
                owners = [live for live in (a, b) if _owns(live, "cell-1")]
                if len(owners) != 1:
                    return None
                robot = robot_a if owners[0] is a else robot_b
                inst = _instruction(robot)
                return (owners[0], inst) if inst["seq"] >> 32 == 1 else None

            new_owner, taken = wait_until(owner, timeout=15, what="one engine owning the cell")
            assert taken["command"]["kind"] == "stop"  # its new owner has no fresh perception
            assert taken["seq"] > last_a["seq"]  # in owner epoch 1
            other = robot_b if new_owner is a else robot_a
            wait_until(lambda: _instruction(other) == taken, what="the other showing it")
            with new_owner.client(EDGE) as edge_owner:
                now = post(edge_owner, prediction("cell-1", safety="passing")).json()
            assert now["instructions"][0]["seq"] == taken["seq"] + 1
    finally:
        a.stop()
        if b is not None:
            b.stop()
