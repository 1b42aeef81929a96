"""Scale-out (DESIGN.md section 8, docs/scaling.md "Replicas"): two real ``hrc cloud``
replicas on one real PostgreSQL behind one round-robin address. Instructions reach long-polls
on either replica, predictions posted to either reach their cell's owner, and when a replica
is killed under concurrent ingestion its cells are taken over, seq only grows per cell and
no accepted prediction is lost."""

from __future__ import annotations

import json
import threading
from pathlib import Path

import httpx
import pytest
from sqlalchemy import select

from cloud.store import Store, instruction_history
from hrc.benchmarks.replicas import Edges, Replica, RoundRobin, batch, owner_pid, prediction
from tests.cloud.conftest import ADMIN, EDGE, auth, empty_postgres, write_tokens
from tests.polling import wait_until

pytestmark = pytest.mark.postgres
STALE_AFTER = 2.0
EPOCH = 32  # seq = epoch << 32 | n


@pytest.fixture
def start_replicas(tmp_path: Path):
    """Two replicas on one empty database: ``start_replicas(stale_after)``."""
    url = empty_postgres()
    tokens = write_tokens(tmp_path / "tokens.json")
    started: list[Replica] = []
    stores: list[Store] = []

    def start(stale_after: float, env: dict[str, str] | None = None, verify=True, tls=None):
        for name in ("a", "b"):
            (tmp_path / name).mkdir()
            started.append(Replica(url, tokens, stale_after, tmp_path / name, env))
        with httpx.Client(verify=verify) as c:
            for r in started:
                wait_until(lambda r=r: c.get(f"{r.url}/readyz",
                                             extensions=tls or {}).status_code == 200,
                           timeout=20, what=f"replica {r.url} ready")  # fmt: skip
        stores.append(Store(url))
        return started, stores[0]

    yield start
    for r in started:
        r.stop()
    for store in stores:
        store.close()


@pytest.fixture
def replicas(start_replicas):
    """Two replicas whose instructions do not go stale during a test (10 s)."""
    return start_replicas(10.0)


def _stored(store: Store, cell: str, seq: int) -> dict | None:
    """The instruction ``seq`` of ``cell`` as the history stored it."""
    h = instruction_history.c
    with store.engine.connect() as conn:
        body = conn.scalar(select(h.body).where(h.cell_id == cell, h.seq == seq))
    return json.loads(body) if body else None


def _post(url: str, *predictions: dict) -> httpx.Response:
    return httpx.post(f"{url}/v1/predictions", json=batch(*predictions), headers=auth(EDGE),
                      timeout=10)  # fmt: skip


def _instruction(url: str, cell: str, after: int | None = None, wait: float = 0) -> dict:
    q = f"?after={after}&wait={wait}" if after is not None else ""
    r = httpx.get(f"{url}/v1/cells/{cell}/instruction{q}", headers=auth(ADMIN),
                  timeout=wait + 10)  # fmt: skip
    r.raise_for_status()
    return r.json()


def test_a_long_poll_on_the_replica_that_does_not_own_the_cell_wakes_with_the_owners_instruction(
    replicas,
):
    (a, b), store = replicas
    first = _post(a.url, prediction("cell-1"))
    assert first.status_code == 200
    assert owner_pid(store, "cell-1") == a.p.pid
    seq = first.json()["instructions"][0]["seq"]
    # b learns it from a (LISTEN/NOTIFY): the same instruction, not a not_owner stop
    seen = wait_until(lambda: (i := _instruction(b.url, "cell-1"))["seq"] == seq and i,
                      timeout=10, what="b showing a's instruction")  # fmt: skip
    assert seen == first.json()["instructions"][0]
    polled: dict = {}
    poll = threading.Thread(
        target=lambda: polled.update(_instruction(b.url, "cell-1", after=seq, wait=20))
    )
    poll.start()
    wait_until(lambda: "hrc_cloud_instruction_waiters 1.0" in httpx.get(f"{b.url}/metrics",
               headers=auth(ADMIN)).text, what="the long-poll waiting on b")  # fmt: skip
    danger = _post(a.url, prediction("cell-1", safety="dangerous_observation"))
    poll.join(30)
    issued = danger.json()["instructions"][0]
    assert polled == issued and issued["seq"] > seq
    assert issued["command"]["kind"] == "stop"


def test_predictions_posted_to_any_replica_reach_their_cells_owners(replicas):
    (a, b), store = replicas
    assert _post(a.url, prediction("cell-1")).status_code == 200
    assert _post(b.url, prediction("cell-2")).status_code == 200
    assert owner_pid(store, "cell-1") == a.p.pid and owner_pid(store, "cell-2") == b.p.pid
    # one batch to b naming a's cell and b's: b ingests its part, forwards a's, one reply
    mixed = _post(b.url, prediction("cell-1"), prediction("cell-2"))
    assert mixed.status_code == 200, mixed.text
    reply = mixed.json()
    assert reply["accepted"] == 2
    by_cell = {i["cell_id"]: i for i in reply["instructions"]}
    assert by_cell["cell-1"] == _instruction(a.url, "cell-1")  # issued by the owner
    assert by_cell["cell-2"] == _instruction(b.url, "cell-2")
    forwarded = httpx.get(f"{b.url}/metrics", headers=auth(ADMIN)).text
    assert 'hrc_cloud_forwarded_total{result="ok"} 1.0' in forwarded
    # the owner stays the owner: nothing was decided twice
    assert owner_pid(store, "cell-1") == a.p.pid


def test_a_killed_replicas_cells_are_taken_over_with_growing_seq_and_no_accepted_prediction_lost(
    start_replicas,
):
    (a, b), store = start_replicas(STALE_AFTER)
    cells = [f"cell-{i}" for i in range(1, 5)]
    for i, cell in enumerate(cells):  # a owns cell-1 and cell-3, b the others
        assert _post((a, b)[i % 2].url, prediction(cell)).status_code == 200
    lb = RoundRobin([a.address, b.address])
    seen: dict[str, list[dict]] = {c: [] for c in cells}
    done = threading.Event()

    def robot(cell: str) -> None:  # a robot controller long-polling through the one address
        last = 0
        while not done.is_set():
            try:
                inst = _instruction(lb.url, cell, after=last, wait=1)
            except httpx.HTTPError:
                continue
            seen[cell].append(inst)
            last = max(last, inst["seq"])

    robots = [threading.Thread(target=robot, args=(c,)) for c in cells]
    for t in robots:
        t.start()
    edges = Edges(lb.url, EDGE, cells, n=2, interval=0.05)
    try:
        wait_until(lambda: len(edges.accepted) >= 80, timeout=30, what="ingestion")
        a.kill()
        # b takes a's cells over (a's lease sessions ended with its sockets)
        wait_until(lambda: all(owner_pid(store, c) == b.p.pid for c in cells),
                   timeout=6 * STALE_AFTER, what="b owning every cell")  # fmt: skip
        after_kill = len(edges.accepted)
        wait_until(lambda: len(edges.accepted) >= after_kill + 40, timeout=30,
                   what="ingestion after the takeover")  # fmt: skip
    finally:
        edges.stop()
        done.set()
        for t in robots:
            t.join(15)
        lb.close()
    for cell in cells:
        seqs = [i["seq"] for i in seen[cell] if i["seq"] != 0]
        assert seqs == sorted(seqs), f"{cell}: seq went down: {seqs}"
        assert len(set(seqs)) > 2
    for cell in ("cell-1", "cell-3"):  # a's: b took them in a later epoch, from a stop
        epochs = [i["seq"] >> EPOCH for i in seen[cell] if i["seq"] != 0]
        assert epochs[0] < epochs[-1]
        seq = (epochs[-1] << EPOCH) + 1
        first = wait_until(lambda cell=cell, seq=seq: _stored(store, cell, seq),
                           what="b's first instruction stored")  # fmt: skip
        assert first["command"]["kind"] == "stop"  # (robots may have read a newer one first)
    stored = set()
    for cell in cells:
        r = httpx.get(f"{b.url}/v1/cells/{cell}/predictions?limit=1000", headers=auth(ADMIN))
        stored |= {e["prediction"]["id"] for e in r.json()["predictions"]}
    assert set(edges.accepted) <= stored


def test_replicas_reached_by_address_forward_over_https_checked_against_their_service_name(
    start_replicas, tmp_path
):
    """As on Kubernetes: each replica advertises its address (a pod IP), its certificate
    names only the Service (``hrc-cloud``), and the forwarder checks it against that name."""
    import ssl

    import trustme

    ca = trustme.CA()
    cert = ca.issue_cert("hrc-cloud")
    cert.private_key_pem.write_to_path(tmp_path / "tls.key")
    (tmp_path / "tls.crt").write_bytes(b"".join(p.bytes() for p in cert.cert_chain_pems))
    ca.cert_pem.write_to_path(tmp_path / "ca.crt")
    trust = ssl.create_default_context()
    ca.configure_trust(trust)
    name = {"sni_hostname": "hrc-cloud"}
    env = {
        "HRC_CLOUD_TLS_CERTFILE": str(tmp_path / "tls.crt"),
        "HRC_CLOUD_TLS_KEYFILE": str(tmp_path / "tls.key"),
        "HRC_CLOUD_REPLICA_CA_FILE": str(tmp_path / "ca.crt"),
        "HRC_CLOUD_REPLICA_TLS_NAME": "hrc-cloud",
    }
    (a, b), store = start_replicas(10.0, env, verify=trust, tls=name)
    assert a.url.startswith("https://127.0.0.1:")

    def post(url: str, cell: str) -> httpx.Response:
        with httpx.Client(verify=trust, headers=auth(EDGE), timeout=10) as c:
            return c.post(f"{url}/v1/predictions", json=batch(prediction(cell)), extensions=name)

    assert post(a.url, "cell-1").status_code == 200
    forwarded = post(b.url, "cell-1")
    assert forwarded.status_code == 200, forwarded.text
    assert forwarded.json()["accepted"] == 1
    assert owner_pid(store, "cell-1") == a.p.pid
