"""Running the service: ``hrc cloud`` (and the tests' and benchmark's servers).

Lines on stdout, one each, for programs that start ``hrc cloud`` as a subprocess:

- ``HRC_DEV_TOKEN=<token>`` with ``--dev``, before anything else (the token is printed
  only there; it is ``HRC_CLOUD_DEV_TOKEN`` when that is set, else freshly generated);
- ``HRC_CLOUD_URL=http(s)://<host>:<port>`` once the database is open and the engine runs
  (with ``--port 0`` this is how to learn the port).
"""

from __future__ import annotations

import secrets
import socket
import sys
from pathlib import Path
from typing import Any, TextIO

import uvicorn
from pydantic import SecretStr

from cloud.app import create_app
from cloud.engine.lease import FileLock
from cloud.errors import ConfigError
from cloud.settings import Settings

__all__ = ["Server", "bind", "run", "url_of"]


class Server(uvicorn.Server):
    """uvicorn's server, ending long-polls and SSE streams first when it shuts down (else a
    graceful shutdown would wait for them)."""

    async def shutdown(self, sockets=None) -> None:
        services = getattr(getattr(self.config.loaded_app, "state", None), "services", None)
        app_state = getattr(self.config.app, "state", None)
        services = getattr(app_state, "services", None) if services is None else services
        if services is not None:
            services.hub.close()
        await super().shutdown(sockets=sockets)


def bind(host: str, port: int) -> socket.socket:
    """A listening TCP socket (port 0: the OS picks a free one)."""
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    sock = socket.socket(family, socket.SOCK_STREAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    try:
        sock.bind((host, port))
    except OSError as exc:
        sock.close()
        raise ConfigError(f"cannot listen on {host}:{port}: {exc.strerror}") from exc
    sock.listen(2048)
    sock.set_inheritable(True)
    return sock


def url_of(sock: socket.socket, *, tls: bool = False) -> str:
    host, port = sock.getsockname()[:2]
    scheme = "https" if tls else "http"
    return f"{scheme}://[{host}]:{port}" if ":" in host else f"{scheme}://{host}:{port}"


def server_config(app, settings: Settings) -> uvicorn.Config:
    """uvicorn's config; HTTPS (uvicorn's own TLS) when a certificate and key are set."""
    tls: dict[str, Any] = {}
    if settings.tls_certfile is not None:
        for path in (settings.tls_certfile, settings.tls_keyfile):
            if not Path(path).is_file():  # type: ignore[arg-type]  # Settings: both or neither
                raise ConfigError(f"TLS file {path}: not found (HRC_CLOUD_TLS_CERTFILE/KEYFILE)")
        tls = {"ssl_certfile": str(settings.tls_certfile), "ssl_keyfile": str(settings.tls_keyfile)}
    return uvicorn.Config(
        app,
        log_level="info",
        access_log=settings.access_log,
        timeout_graceful_shutdown=5,
        lifespan="on",
        **tls,
    )


def run(settings: Settings, *, dev: bool = False, out: TextIO | None = None) -> int:
    """Serve until interrupted. Raises ``ConfigError`` (one line) when it cannot start."""
    out = out or sys.stdout
    token = None
    if dev:
        token = (
            settings.dev_token.get_secret_value()
            if settings.dev_token
            else secrets.token_urlsafe(32)
        )
        settings = settings.model_copy(update={"dev": True, "dev_token": SecretStr(token)})
    # One engine per SQLite file: refuse here, in one line, before anything starts.
    lock = FileLock.for_url(settings.database_url)
    if lock is not None:
        lock.acquire()
    try:
        sock = bind(settings.host, settings.port)
    except ConfigError:
        if lock is not None:
            lock.release()
        raise
    url = url_of(sock, tls=settings.tls_certfile is not None)

    if settings.advertise_url is None:  # where the other replicas forward to (PostgreSQL)
        settings = settings.model_copy(update={"advertise_url": url})

    def ready() -> None:
        print(f"HRC_CLOUD_URL={url}", file=out, flush=True)

    failures: list[str] = []
    server: Server | None = None

    def failed(why: str) -> None:  # (the supervisor's thread) a critical thread ended
        failures.append(why)
        if server is not None:
            server.should_exit = True  # a graceful shutdown, then a non-zero exit

    try:
        app = create_app(settings, on_ready=ready, file_lock=lock, on_failure=failed)
        if token is not None:
            print(f"HRC_DEV_TOKEN={token}", file=out, flush=True)
        config = server_config(app, settings)
        try:
            config.load()  # reads the TLS files now, so a bad key is one line, not a traceback
        except (OSError, ValueError) as exc:
            raise ConfigError(f"cannot serve HTTPS with the given certificate/key: {exc}") from exc
        server = Server(config)
        if failures:  # (it ended while the app was built)
            server.should_exit = True
        server.run(sockets=[sock])
    finally:
        sock.close()
        if lock is not None:
            lock.release()
    if failures:
        print(f"hrc cloud: {failures[0]}; exiting", file=sys.stderr, flush=True)
        return 1
    return 0 if server.started else 1
