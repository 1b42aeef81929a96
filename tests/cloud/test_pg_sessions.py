"""PostgreSQL sessions carry keepalives and timeouts, so a hung or vanished replica does not
keep its locks: every connection's statement, lock and idle-in-transaction timeouts and TCP
keepalives (both ends), and the lease connection's idle-session timeout, which frees a hung
replica's advisory locks for another replica to take its cells."""

from __future__ import annotations

import pytest
from sqlalchemy import text

from cloud.engine.lease import AdvisoryLease
from cloud.errors import StoreError
from cloud.settings import Settings
from cloud.store import SessionLimits, Store
from tests.cloud.conftest import empty_postgres
from tests.polling import wait_until


@pytest.fixture
def pg_url():
    return empty_postgres()


def _show(conn, name: str) -> str:
    return conn.execute(text(f"SHOW {name}")).scalar_one()


def _client_parameters(conn) -> dict[str, str]:
    return conn.connection.dbapi_connection.info.get_parameters()


@pytest.mark.postgres
def test_the_settings_reach_every_connection_of_a_running_service(pg_url, make_server):
    live = make_server(
        database_url=pg_url,
        database_statement_timeout=7.5,
        database_lock_timeout=2.5,
        database_idle_in_transaction_timeout=12,
        database_keepalives_idle=11,
        database_keepalives_interval=4,
        database_keepalives_count=2,
        database_lease_idle_timeout=20,
    )
    services = live.server.config.app.state.services
    with services.store.reading("checking the session") as conn:
        assert _show(conn, "statement_timeout") == "7500ms"
        assert _show(conn, "lock_timeout") == "2500ms"
        assert _show(conn, "idle_in_transaction_session_timeout") == "12s"
        # the server's end probes a client that vanished (its locks go with the session)
        assert _show(conn, "tcp_keepalives_idle") == "11"
        assert _show(conn, "tcp_keepalives_interval") == "4"
        assert _show(conn, "tcp_keepalives_count") == "2"
        # and the client's end probes a server that vanished
        params = _client_parameters(conn)
        assert (params["keepalives"], params["keepalives_idle"]) == ("1", "11")
        assert (params["keepalives_interval"], params["keepalives_count"]) == ("4", "2")
    with services.store.transaction() as conn:  # the writer's own connection
        assert _show(conn, "statement_timeout") == "7500ms"
    lease = services.engine.lease
    with lease._lock:
        assert _show(lease._conn, "idle_session_timeout") == "20s"
        assert _show(lease._conn, "statement_timeout") == "7500ms"


@pytest.mark.postgres
def test_the_defaults_are_the_settings_defaults_and_are_on(pg_url):
    assert SessionLimits.from_settings(Settings()) == SessionLimits()
    store = Store(pg_url)
    try:
        with store.reading("checking the session") as conn:
            assert _show(conn, "statement_timeout") != "0"
            assert _show(conn, "lock_timeout") != "0"
            assert _show(conn, "idle_in_transaction_session_timeout") != "0"
            assert _client_parameters(conn)["keepalives"] == "1"
    finally:
        store.close()


@pytest.mark.postgres
def test_a_statement_over_its_timeout_fails_instead_of_hanging(pg_url):
    store = Store(pg_url, session=SessionLimits(statement_timeout=0.3))
    try:
        with pytest.raises(StoreError, match="statement timeout"), store.reading("sl") as conn:
            conn.execute(text("SELECT pg_sleep(30)"))
    finally:
        store.close()


@pytest.mark.postgres
def test_a_hung_replicas_lease_session_ends_and_another_replica_takes_its_cells(pg_url):
    # a claims the cell and then never comes back to its lease connection (a SIGSTOPped or
    # hung process: its TCP connection stays up, so only the server's idle timeout helps)
    a_store = Store(pg_url, session=SessionLimits(lease_idle_timeout=1.0))
    b_store = Store(pg_url)
    a_store.create_schema()
    a, b = AdvisoryLease(a_store, "owner-a"), AdvisoryLease(b_store, "owner-b")
    try:
        a.open(), b.open()
        assert a.claim(["cell-h"]) == {"cell-h": 0}
        assert b.claim(["cell-h"]) == {"cell-h": None}
        got = wait_until(
            lambda: b.claim(["cell-h"])["cell-h"] is not None and b.epoch("cell-h"),
            timeout=15,
            interval=0.2,
            what="b taking the hung replica's cell",
        )
        assert got == 1
        assert a.check() == {"cell-h"}  # a, awake again, learns it lost the cell
    finally:
        a.close(), b.close()
        a_store.close(), b_store.close()


def test_the_lease_idle_timeout_follows_stale_after_unless_set():
    assert Settings().lease_idle_timeout == 10.0
    assert Settings(stale_after=30).lease_idle_timeout == 60.0  # a long stale_after starts
    assert Settings(stale_after=30, database_lease_idle_timeout=0).lease_idle_timeout == 0
    with pytest.raises(ValueError, match="database_lease_idle_timeout"):
        Settings(stale_after=30, database_lease_idle_timeout=5)
