"""A small real HTTP server speaking the cloud's ``POST /v1/predictions`` contract.

Used by the uplink's unit tests to switch the "cloud" between up, 5xx, refusing connections
and rejecting chosen prediction ids, which the real service cannot be told to do. The
integration tests (``tests/integration``) run against the real ``hrc cloud`` process.
"""

from __future__ import annotations

import json
import threading
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

from pydantic import ValidationError

from shared.messages import PredictionBatch


class CloudStub:
    """Stores accepted predictions in arrival order; dedups by id like the real cloud."""

    def __init__(self, token: str = "edge-token") -> None:
        self.token = token
        self.received: list[dict] = []  # every accepted prediction, arrival order
        self.batches: list[int] = []  # sizes of accepted POSTs
        self.sent_at: list = []  # each accepted POST's sent_at (None when it had none)
        self.statuses: list[int] = []
        self.status_override: int | None = None  # e.g. 503: answer this to every POST
        self.reject_ids: set[str] = set()  # a batch containing one of these gets 422
        self.judge_old = False  # True: the reply says every new prediction was old
        #: what every ingest reply carries as the cells' current instructions (JSON objects)
        self.instructions: list[dict] = []
        self.role = "edge"  # what GET /v1/whoami says of the right token
        self._ids: set[str] = set()
        self._lock = threading.Lock()
        self._server: ThreadingHTTPServer | None = None
        self.port = 0
        self.start()

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.port}"

    def ids(self) -> list[str]:
        with self._lock:
            return [p["id"] for p in self.received]

    def start(self) -> None:
        """Listen (again) on the same port; the first start takes a free one."""
        stub = self

        class Handler(BaseHTTPRequestHandler):
            def log_message(self, *args: object) -> None:
                pass

            def do_POST(self) -> None:
                length = int(self.headers.get("content-length", "0"))
                body = self.rfile.read(length)
                status, reply = stub._handle(self.path, self.headers.get("authorization"), body)
                data = json.dumps(reply).encode()
                self.send_response(status)
                self.send_header("content-type", "application/json")
                self.send_header("content-length", str(len(data)))
                self.end_headers()
                self.wfile.write(data)

            def do_GET(self) -> None:
                status, reply = stub._whoami(self.path, self.headers.get("authorization"))
                data = json.dumps(reply).encode()
                self.send_response(status)
                self.send_header("content-type", "application/json")
                self.send_header("content-length", str(len(data)))
                self.end_headers()
                self.wfile.write(data)

        ThreadingHTTPServer.allow_reuse_address = True
        self._server = ThreadingHTTPServer(("127.0.0.1", self.port), Handler)
        self._server.daemon_threads = True
        self.port = self._server.server_address[1]
        threading.Thread(target=self._server.serve_forever, daemon=True).start()

    def stop(self) -> None:
        """Stop listening: connections are refused until ``start()``."""
        if self._server is not None:
            self._server.shutdown()
            self._server.server_close()
            self._server = None

    def _whoami(self, path: str, auth: str | None) -> tuple[int, dict]:
        if path != "/v1/whoami":
            return 404, {"detail": "not found"}
        if auth != f"Bearer {self.token}":
            return 401, {"detail": "unknown bearer token"}
        return 200, {"role": self.role, "name": "stub-edge", "cells": None, "edge_id": None}

    def _handle(self, path: str, auth: str | None, body: bytes) -> tuple[int, dict]:
        with self._lock:
            if self.status_override is not None:
                self.statuses.append(self.status_override)
                return self.status_override, {"detail": "stub override"}
            if path != "/v1/predictions":
                return self._status(404, {"detail": "not found"})
            if auth != f"Bearer {self.token}":
                return self._status(401, {"detail": "bad token"})
            try:
                batch = PredictionBatch.model_validate_json(body)
            except ValidationError as exc:
                return self._status(422, {"detail": str(exc)})
            self.sent_at.append(batch.sent_at)
            bad = [p.id for p in batch.predictions if p.id in self.reject_ids]
            if bad:
                return self._status(422, {"detail": f"refused ids {bad}"})
            accepted = duplicates = 0
            for p in batch.predictions:
                if p.id in self._ids:
                    duplicates += 1
                    continue
                self._ids.add(p.id)
                self.received.append(json.loads(p.model_dump_json()))
                accepted += 1
            self.batches.append(len(batch.predictions))
            old = accepted if self.judge_old else 0
            return self._status(
                200,
                {
                    "accepted": accepted,
                    "duplicates": duplicates,
                    "old": old,
                    "instructions": self.instructions,
                },
            )

    def _status(self, status: int, reply: dict) -> tuple[int, dict]:
        self.statuses.append(status)
        return status, reply
