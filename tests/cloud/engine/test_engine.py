"""The decision engine's queue bound and failure isolation, with a real SQLite store that a
test can hold up or make fail (fault injection at the database seam)."""

from __future__ import annotations

import itertools
import threading
import time
from datetime import UTC, datetime, timedelta

import pytest

from cloud.cells import CellsConfig
from cloud.clock import ServerClock
from cloud.engine.loop import Engine, IngestResult
from cloud.errors import OverloadedError, StoreError
from cloud.metrics import Metrics
from cloud.settings import Settings
from cloud.store import Store
from shared.messages import Prediction


class HeldStore(Store):
    """Blocks the first insert until released; fails any insert holding a 'poison' id."""

    def __init__(self, url: str) -> None:
        super().__init__(url)
        self.entered = threading.Event()
        self.release = threading.Event()
        self._held = False

    def insert_predictions(self, conn, items):
        if not self._held:
            self._held = True
            self.entered.set()
            self.release.wait(10)
        if any(row.prediction.id.startswith("poison") for row in items):
            raise StoreError("database: injected failure")
        return super().insert_predictions(conn, items)


def _p(pid: str, cell: str = "cell-1") -> Prediction:
    return Prediction(
        id=pid, cell_id=cell, camera_id="cam", edge_id="e", captured_at=datetime.now(UTC),
        safety={"label": "passing", "confidence": 1.0},
    )  # fmt: skip


@pytest.fixture
def engine_and_store(tmp_path):
    store = HeldStore(f"sqlite:///{tmp_path / 'e.db'}")
    store.create_schema()
    published = []
    engine = Engine(store, Settings(queue_size=5), CellsConfig(), Metrics(), published.extend)
    engine.start()
    yield engine, store, published
    store.release.set()
    engine.stop()
    store.close()


def test_a_job_that_does_not_fit_the_queue_is_refused_not_queued(engine_and_store):
    engine, store, _ = engine_and_store
    first = engine.ingest([_p("a1"), _p("a2"), _p("a3")])
    assert store.entered.wait(10)  # the engine holds "first" (3 of 5 places)
    with pytest.raises(OverloadedError, match="queue full"):
        engine.ingest([_p("b1"), _p("b2"), _p("b3")])
    fits = engine.ingest([_p("c1"), _p("c2")])
    store.release.set()
    assert first.result(10).accepted == 3
    assert fits.result(10).accepted == 2


def test_a_failing_request_does_not_fail_the_others_grouped_with_it(engine_and_store):
    engine, store, published = engine_and_store
    first = engine.ingest([_p("x1")])
    assert store.entered.wait(10)
    bad = engine.ingest([_p("poison-1", "cell-2")])
    good = engine.ingest([_p("y1", "cell-3")])
    store.release.set()  # bad and good are taken together as one group
    assert first.result(10).accepted == 1
    with pytest.raises(StoreError, match="injected"):
        bad.result(10)
    result = good.result(10)
    assert isinstance(result, IngestResult) and result.accepted == 1
    assert {i.cell_id for i in published} == {"cell-1", "cell-3"}  # nothing for cell-2
    assert engine.current("cell-2").basis.reason == "no_data"


def test_a_single_failing_request_gets_the_error_and_the_engine_goes_on(engine_and_store):
    engine, store, _ = engine_and_store
    store.release.set()
    with pytest.raises(StoreError, match="injected"):
        engine.ingest([_p("poison-2")]).result(10)
    assert engine.ingest([_p("z1")]).result(10).accepted == 1
    assert engine.alive


def _published_for(published: list, cell: str, reason: str) -> list:
    return [i for i in list(published) if i.cell_id == cell and i.basis.reason == reason]


def test_a_backward_wall_clock_step_does_not_keep_perception_fresh(tmp_path):
    shift = [0.0]
    clock = ServerClock(wall=lambda: time.time() + shift[0])
    store = Store(f"sqlite:///{tmp_path / 'e.db'}")
    store.create_schema()
    published: list = []
    settings = Settings(stale_after=0.5)
    engine = Engine(store, settings, CellsConfig(), Metrics(), published.extend, clock=clock)
    engine.start()
    try:
        fresh = engine.ingest([_p("s1")]).result(10).instructions[0]
        assert fresh.basis.prediction_ids == ["s1"]
        shift[0] = -10.0  # the server's wall clock steps back, no perception follows
        stepped = time.monotonic()
        while not _published_for(published, "cell-1", "stale"):
            assert time.monotonic() - stepped < 5.0, "no stale stop: the step kept it fresh"
            time.sleep(0.02)
        stop = _published_for(published, "cell-1", "stale")[0]
        # its deadline, on the server's clock, is stale_after after the perception's
        assert stop.issued_at >= fresh.valid_until
        assert stop.valid_until - stop.issued_at == timedelta(seconds=settings.stale_after)
    finally:
        engine.stop()
        store.close()


def test_a_stale_stop_is_issued_again_before_it_runs_out(tmp_path):
    store = Store(f"sqlite:///{tmp_path / 'e.db'}")
    store.create_schema()
    published: list = []
    engine = Engine(store, Settings(stale_after=0.4), CellsConfig(), Metrics(), published.extend)
    engine.start()
    try:
        engine.ingest([_p("r1")]).result(10)
        since = time.monotonic()
        while len(_published_for(published, "cell-1", "stale")) < 5:
            assert time.monotonic() - since < 10.0, "the stale stop was not issued again"
            time.sleep(0.05)
        stops = _published_for(published, "cell-1", "stale")
        seqs = [i.seq for i in stops]
        assert seqs == sorted(set(seqs))  # each a new seq: a long-poll hears it
        for older, newer in itertools.pairwise(stops):
            assert newer.issued_at < older.valid_until  # never a moment without a valid stop
            assert newer.command == older.command and newer.basis == older.basis
        stored = {i.cell_id: i.seq for i in store.load_instructions()}
        assert stored["cell-1"] < seqs[-1]  # renewals repeat the decision: not stored again
    finally:
        engine.stop()
        store.close()
