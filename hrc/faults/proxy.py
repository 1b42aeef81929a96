"""Proxies in front of the cloud for the fault suite.

``DelayProxy``: a TCP proxy that can delay every answer ("cloud answering in 5 s"): requests
pass at once, each chunk coming back waits ``delay_s`` first. Threads, one pair per
connection; ``close()`` ends them.

``HtmlProxy``: an HTTP proxy that passes requests on to the cloud, or, while ``html`` is set,
answers every one itself with ``200`` and an HTML page (a captive portal, a misrouted load
balancer: a success that is not the cloud's answer).
"""

from __future__ import annotations

import contextlib
import http.client
import socket
import threading
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

__all__ = ["DelayProxy", "HtmlProxy"]

HTML_PAGE = b"<!doctype html><html><body><h1>Welcome</h1>Please sign in.</body></html>"


class DelayProxy:
    def __init__(self, upstream: tuple[str, int]) -> None:
        self.upstream = upstream
        self.delay_s = 0.0
        self._server = socket.create_server(("127.0.0.1", 0))
        self.port = int(self._server.getsockname()[1])
        self._closed = threading.Event()
        self._sockets: list[socket.socket] = []
        threading.Thread(target=self._accept, name="proxy", daemon=True).start()

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.port}"

    def _accept(self) -> None:
        while not self._closed.is_set():
            try:
                client, _ = self._server.accept()
                upstream = socket.create_connection(self.upstream, timeout=10)
            except OSError:
                continue
            self._sockets += [client, upstream]
            threading.Thread(target=self._pump, args=(client, upstream, False), daemon=True).start()
            threading.Thread(target=self._pump, args=(upstream, client, True), daemon=True).start()

    def _pump(self, src: socket.socket, dst: socket.socket, delayed: bool) -> None:
        src.settimeout(None)
        try:
            while not self._closed.is_set():
                data = src.recv(65536)
                if not data:
                    break
                if delayed and self.delay_s > 0 and self._closed.wait(self.delay_s):
                    break
                dst.sendall(data)
        except OSError:
            pass
        finally:
            with contextlib.suppress(OSError):
                dst.shutdown(socket.SHUT_WR)

    def stop(self) -> None:
        self._closed.set()
        for s in [self._server, *self._sockets]:
            with contextlib.suppress(OSError):
                s.close()


class HtmlProxy:
    def __init__(self, upstream: tuple[str, int]) -> None:
        self.upstream = upstream
        self.html = False
        self.answered_html = 0
        proxy = self

        class Handler(BaseHTTPRequestHandler):
            protocol_version = "HTTP/1.1"

            def log_message(self, *args: object) -> None:
                pass

            def do_GET(self) -> None:
                self._relay()

            def do_POST(self) -> None:
                self._relay()

            def _relay(self) -> None:
                body = self.rfile.read(int(self.headers.get("content-length", "0")))
                if proxy.html:
                    proxy.answered_html += 1
                    status, headers, data = 200, [("Content-Type", "text/html")], HTML_PAGE
                else:
                    status, headers, data = proxy._forward(self.command, self.path, self, body)
                self.send_response(status)
                for name, value in headers:
                    if name.lower() not in ("content-length", "transfer-encoding", "connection"):
                        self.send_header(name, value)
                self.send_header("Content-Length", str(len(data)))
                self.end_headers()
                self.wfile.write(data)

        self._server = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self._server.daemon_threads = True
        self.port = int(self._server.server_address[1])
        threading.Thread(target=self._server.serve_forever, name="html-proxy", daemon=True).start()

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.port}"

    def _forward(
        self, method: str, path: str, request: BaseHTTPRequestHandler, body: bytes
    ) -> tuple[int, list[tuple[str, str]], bytes]:
        skip = ("host", "content-length", "connection")
        headers = {k: v for k, v in request.headers.items() if k.lower() not in skip}
        conn = http.client.HTTPConnection(*self.upstream, timeout=30)
        try:
            conn.request(method, path, body=body or None, headers=headers)
            resp = conn.getresponse()
            return resp.status, resp.getheaders(), resp.read()
        except OSError as exc:
            return 502, [("Content-Type", "text/plain")], f"upstream: {exc}".encode()
        finally:
            conn.close()

    def stop(self) -> None:
        self._server.shutdown()
        self._server.server_close()
