"""The edge's local HTTP port: ``GET /healthz``, ``/readyz``, ``/metrics`` (and ``/live``).

A stdlib ``ThreadingHTTPServer`` in a daemon thread: a few read-only endpoints do not need
an ASGI stack, and it keeps ``hrc edge`` light. Bind it to loopback (the default) unless a
metrics scraper elsewhere must reach it. Further read-only routes (the live view,
``edge.service.live``) plug in as a ``routes`` function that answers the requests it owns
and returns None for the others.

- ``/healthz``: 200 while the process is alive and working: no critical thread dead or
  stalled (``edge.service.supervisor``); else 503 naming it (a liveness probe restarts it).
- ``/readyz``: 200 when the models are loaded, the zenoh session is open (and connected to a
  router or peer when endpoints are configured), the worker, contact and uplink threads run,
  the spool writes and the uplink is not hopelessly behind (spool depth under
  ``ready_max_spool``); else 503. The JSON body says which check failed, and per camera
  the age of its newest frame.
- ``/metrics``: Prometheus text exposition of ``edge.metrics.EdgeMetrics``.
"""

from __future__ import annotations

import json
import logging
import threading
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from typing import Any
from urllib.parse import parse_qs, urlsplit

from prometheus_client import CONTENT_TYPE_LATEST

from edge.errors import ConfigError
from edge.metrics import EdgeMetrics

__all__ = ["HealthServer", "Reply", "Request", "json_reply"]

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Request:
    """A GET as a route sees it."""

    path: str
    query: Mapping[str, str]  # the first value of each parameter
    client: str  # the peer's address
    host: str | None  # the Host header


@dataclass(frozen=True)
class Reply:
    status: int
    content_type: str
    body: bytes
    headers: Mapping[str, str] = field(default_factory=dict)


def json_reply(status: int, body: Any, headers: Mapping[str, str] | None = None) -> Reply:
    return Reply(status, "application/json", json.dumps(body).encode(), headers or {})


class HealthServer:
    """Serves the three endpoints; ``checks()`` returns ``{name: (ok, detail)}``."""

    def __init__(
        self,
        host: str,
        port: int,
        metrics: EdgeMetrics,
        checks: Callable[[], dict[str, tuple[bool, Any]]],
        routes: Callable[[Request], Reply | None] | None = None,
        liveness: Callable[[], tuple[bool, Any]] | None = None,
    ) -> None:
        self.metrics = metrics
        self.checks = checks
        self.routes = routes
        self.liveness = liveness
        server = self

        class Handler(BaseHTTPRequestHandler):
            def log_message(self, fmt: str, *args: Any) -> None:
                log.debug("http: " + fmt, *args)

            def do_GET(self) -> None:
                url = urlsplit(self.path)
                path = url.path
                if path == "/healthz":
                    status, body = server.health()
                    self._send(status, "application/json", json.dumps(body).encode())
                elif path == "/readyz":
                    status, body = server.readiness()
                    self._send(status, "application/json", json.dumps(body).encode())
                elif path == "/metrics":
                    self._send(200, CONTENT_TYPE_LATEST, server.metrics.render())
                else:
                    reply = server.route(
                        Request(
                            path=path,
                            query={k: v[0] for k, v in parse_qs(url.query).items()},
                            client=self.client_address[0],
                            host=self.headers.get("Host"),
                        )
                    )
                    self._send(reply.status, reply.content_type, reply.body, reply.headers)

            def _send(
                self,
                status: int,
                content_type: str,
                body: bytes,
                headers: Mapping[str, str] | None = None,
            ) -> None:
                self.send_response(status)
                self.send_header("Content-Type", content_type)
                self.send_header("Content-Length", str(len(body)))
                for name, value in (headers or {}).items():
                    self.send_header(name, value)
                self.end_headers()
                try:
                    self.wfile.write(body)
                except (BrokenPipeError, ConnectionResetError):  # the viewer left meanwhile
                    log.debug("http: client went away before the reply was sent")

        try:
            self._httpd = ThreadingHTTPServer((host, port), Handler)
        except OSError as exc:
            raise ConfigError(f"cannot listen on http://{host}:{port}: {exc}") from exc
        self._httpd.daemon_threads = True
        self.host = host
        self.port = int(self._httpd.server_address[1])
        self._thread = threading.Thread(
            target=self._httpd.serve_forever, name="health-http", daemon=True
        )

    @property
    def url(self) -> str:
        return f"http://{self.host}:{self.port}"

    def route(self, request: Request) -> Reply:
        """The plugged-in routes' reply, or 404; a failing route answers 500 and is logged,
        the server keeps serving."""
        if self.routes is not None:
            try:
                reply = self.routes(request)
            except Exception:
                log.exception("http: %s failed", request.path)
                return json_reply(500, {"detail": "internal error"})
            if reply is not None:
                return reply
        return json_reply(404, {"detail": "not found"})

    def health(self) -> tuple[int, dict[str, Any]]:
        if self.liveness is None:
            return 200, {"status": "ok"}
        try:
            ok, detail = self.liveness()
        except Exception as exc:  # a check must never take the endpoint down
            log.exception("liveness check failed")
            return 503, {"status": "failing", "error": f"{type(exc).__name__}: {exc}"}
        return (200 if ok else 503), {"status": "ok" if ok else "failing", **detail}

    def readiness(self) -> tuple[int, dict[str, Any]]:
        try:
            results = self.checks()
        except Exception as exc:  # a check must never take the endpoint down
            log.exception("readiness check failed")
            return 503, {"ready": False, "error": f"{type(exc).__name__}: {exc}"}
        ready = all(ok for ok, _ in results.values())
        body = {
            "ready": ready,
            "checks": {
                name: {"ok": ok, "detail": detail} for name, (ok, detail) in results.items()
            },
        }
        return (200 if ready else 503), body

    def start(self) -> None:
        self._thread.start()

    def stop(self) -> None:
        # shutdown() waits for serve_forever to end: on a server never started it waits forever.
        if self._thread.is_alive():
            self._httpd.shutdown()
        self._httpd.server_close()
