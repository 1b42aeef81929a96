"""The uplink against a real HTTP server whose replies are not the cloud's ingest reply: an
HTML page with 200, JSON of the wrong shape, counts that do not cover the batch, a body that
is not the gzip it says it is, a refusal. Nothing leaves the spool until a real ingest reply
accounts for it, and the thread lives on."""

from __future__ import annotations

import threading
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

import pytest

from edge.delivery.spool import Spool
from edge.delivery.uplink import Uplink, UplinkConfig
from edge.metrics import EdgeMetrics
from shared.messages import IngestReply, PredictionBatch
from tests.edge.support.helpers import prediction, wait_until

HTML = b"<!doctype html><html><body>Welcome to the captive portal</body></html>"


class OddCloud:
    """Answers every POST with ``reply`` (status, headers, body); ``honest`` answers a real
    ingest reply for the batch it got and keeps the ids."""

    def __init__(self) -> None:
        self.reply: tuple[int, dict[str, str], bytes] = (200, {"content-type": "text/html"}, HTML)
        self.honest = False
        self.posts = 0
        self.stored: list[str] = []
        self._lock = threading.Lock()
        cloud = self

        class Handler(BaseHTTPRequestHandler):
            def log_message(self, *args: object) -> None:
                pass

            def do_POST(self) -> None:
                body = self.rfile.read(int(self.headers.get("content-length", "0")))
                status, headers, data = cloud._answer(body)
                self.send_response(status)
                for name, value in {**headers, "content-length": str(len(data))}.items():
                    self.send_header(name, value)
                self.end_headers()
                self.wfile.write(data)

        self._server = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self._server.daemon_threads = True
        self.url = f"http://127.0.0.1:{self._server.server_address[1]}"
        threading.Thread(target=self._server.serve_forever, daemon=True).start()

    def _answer(self, body: bytes) -> tuple[int, dict[str, str], bytes]:
        with self._lock:
            self.posts += 1
            if not self.honest:
                return self.reply
            batch = PredictionBatch.model_validate_json(body)
            new = [p.id for p in batch.predictions if p.id not in self.stored]
            self.stored += new
            reply = IngestReply(
                accepted=len(new), duplicates=len(batch.predictions) - len(new), instructions=[]
            )
            return 200, {"content-type": "application/json"}, reply.model_dump_json().encode()

    def stop(self) -> None:
        self._server.shutdown()
        self._server.server_close()


@pytest.fixture
def cloud():
    c = OddCloud()
    yield c
    c.stop()


def _uplink(cloud: OddCloud, tmp_path) -> Uplink:
    config = UplinkConfig(
        cloud_url=cloud.url, token="t", backoff_base_s=0.02, backoff_max_s=0.1, timeout_s=2.0
    )
    return Uplink(config, Spool(tmp_path / "spool"), EdgeMetrics())


def _errors(up: Uplink, kind: str) -> float:
    return up.metrics.registry.get_sample_value("hrc_edge_uplink_errors_total", {"kind": kind})


JSON = {"content-type": "application/json"}

ODD_REPLIES = {
    "html_200": ((200, {"content-type": "text/html"}, HTML), "bad_reply"),
    "not_json": ((200, JSON, b'{"accepted": 5, "dupl'), "bad_reply"),
    "wrong_types": ((200, JSON, b'{"accepted": "x"}'), "bad_reply"),
    "empty_object": ((200, JSON, b"{}"), "bad_reply"),
    "counts_short_of_the_batch": (
        (200, JSON, b'{"accepted": 1, "duplicates": 0, "instructions": []}'),
        "bad_reply",
    ),
    "bad_gzip": ((200, {**JSON, "content-encoding": "gzip"}, b"not gzip at all"), "decode"),
    "unauthorized": ((401, JSON, b'{"detail": "unknown bearer token"}'), "auth"),
}


@pytest.mark.parametrize("case", list(ODD_REPLIES))
def test_a_reply_that_is_not_an_ingest_reply_removes_nothing_and_the_thread_lives(
    case, cloud, tmp_path
):
    cloud.reply, kind = ODD_REPLIES[case]
    up = _uplink(cloud, tmp_path)
    ids = [prediction(i).id for i in range(5)]
    for i in range(5):
        up.put(prediction(i))
    up.start()
    try:
        wait_until(lambda: cloud.posts >= 3, what="three answered attempts")
        wait_until(lambda: (_errors(up, kind) or 0) >= 3, what=f"three counted as {kind}")
        assert up.alive
        assert up.spool.depth == 5
        assert up.last_error is not None
        cloud.honest = True  # the real cloud is back: everything arrives, nothing was lost
        wait_until(lambda: up.spool.depth == 0, what="the spool drained")
        assert sorted(cloud.stored) == sorted(ids)
        assert up.alive
    finally:
        up.stop()


def test_an_unexpected_error_in_the_uplink_thread_is_counted_and_deliveries_resume(cloud, tmp_path):
    cloud.honest = True
    up = _uplink(cloud, tmp_path)
    peek = up.spool.peek
    failures = []

    def failing_once(limit: int):
        if not failures:
            failures.append(1)
            raise RuntimeError("a bug in the spool's read")
        return peek(limit)

    up.spool.peek = failing_once
    up.spool.peek_after = lambda floor, limit: []  # every batch read through ``peek``
    for i in range(3):
        up.put(prediction(i))
    up.start()
    try:
        wait_until(lambda: len(cloud.stored) == 3, what="the three delivered after the error")
        assert failures == [1]
        assert up.alive
        assert _errors(up, "internal") == 1
    finally:
        up.stop()
