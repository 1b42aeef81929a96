"""The replica relay on a real PostgreSQL (LISTEN/NOTIFY): what one replica sends, another
hears; an instruction too long for a notification arrives by reference to its stored row;
an invalid notification is counted and ignored; its own are never handed back."""

from __future__ import annotations

import threading

import psycopg
import pytest

from cloud.metrics import Metrics
from cloud.replicas.relay import CHANNEL, MAX_PAYLOAD, Relay
from cloud.store import Store
from shared.messages import CameraState, Instruction
from shared.vocab import SafetyState
from tests.cloud.api.test_hub import _foreign
from tests.cloud.conftest import empty_postgres
from tests.polling import wait_until

pytestmark = pytest.mark.postgres


class _Heard:
    def __init__(self) -> None:
        self.instructions: list[Instruction] = []
        self.versions = 0
        self._lock = threading.Lock()

    def on_instructions(self, batch: list[Instruction]) -> None:
        with self._lock:
            self.instructions.extend(batch)

    def on_versions(self) -> None:
        self.versions += 1

    def seqs(self, cell: str) -> list[int]:
        with self._lock:
            return [i.seq for i in self.instructions if i.cell_id == cell]


@pytest.fixture
def pair():
    url = empty_postgres()
    store = Store(url)
    store.create_schema()
    relays, heard = [], []
    for owner in ("replica-x", "replica-y"):
        h = _Heard()
        r = Relay(store, owner, Metrics(), h.on_instructions, h.on_versions, stale_after=2.0)
        r.start()
        relays.append(r)
        heard.append(h)
    for r in relays:
        wait_until(lambda r=r: r.problem is None, what="the relay listening")
    yield store, relays, heard
    for r in relays:
        r.close()
    store.close()


def test_what_one_replica_sends_the_other_hears_and_the_sender_does_not(pair):
    _, (x, _y), (heard_x, heard_y) = pair
    x.send([_foreign("cell-1", 7, valid_for=2)])
    wait_until(lambda: heard_y.seqs("cell-1") == [7], what="y hearing x's instruction")
    x.versions_changed()
    wait_until(lambda: heard_y.versions == 1, what="y hearing of a new version")
    assert heard_x.seqs("cell-1") == [] and heard_x.versions == 0


def test_an_instruction_too_long_for_a_notification_is_read_from_its_stored_row(pair):
    store, (x, _y), (_, heard_y) = pair
    seen = CameraState(state=SafetyState.PASSING, fresh=True, prediction_id="p" * 60)
    cameras = {f"camera-{n:04d}": seen for n in range(120)}
    big = _foreign("cell-2", 9, valid_for=2)
    big = big.model_copy(update={"basis": big.basis.model_copy(update={"cameras": cameras})})
    assert len(big.model_dump_json()) > MAX_PAYLOAD
    x.send([big])  # goes out before it is stored: y waits for the row
    with store.transaction() as conn:
        store.save_instructions(conn, [big])
    wait_until(lambda: heard_y.seqs("cell-2") == [9], what="y reading the stored row")
    assert x._metrics.relay_references._value.get() == 1


def test_an_invalid_notification_is_counted_and_the_relay_keeps_listening(pair):
    store, (x, y), (_, heard_y) = pair
    url = store.engine.url.set(drivername="postgresql").render_as_string(hide_password=False)
    with psycopg.connect(url, autocommit=True) as conn:
        conn.execute("SELECT pg_notify(%s, %s)", (CHANNEL, "not json {"))
        conn.execute("SELECT pg_notify(%s, %s)", (CHANNEL, '{"o": "z", "i": {"seq": "x"}}'))
    invalid = y._metrics.relay_messages.labels("invalid")
    wait_until(lambda: invalid._value.get() == 2, what="both counted as invalid")
    x.send([_foreign("cell-3", 3, valid_for=2)])
    wait_until(lambda: heard_y.seqs("cell-3") == [3], what="y still hearing x")
