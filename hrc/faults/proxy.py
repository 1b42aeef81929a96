"""A TCP proxy that can delay every answer (the fault suite's "cloud answering in 5 s"):
requests pass at once, each chunk coming back waits ``delay_s`` first. Threads, one pair
per connection; ``close()`` ends them."""

from __future__ import annotations

import contextlib
import socket
import threading

__all__ = ["DelayProxy"]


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
