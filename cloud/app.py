"""The FastAPI application factory and its lifespan.

``create_app(settings)`` builds an app and refuses (``ConfigError``) when no token would be
accepted; nothing is built at import time. For uvicorn's own CLI:
``uvicorn --factory cloud.app:create_app`` (settings from ``HRC_*``). ``hrc cloud`` is the
usual way (``cloud.serve``).
"""

from __future__ import annotations

import asyncio
import logging
import sys
from collections.abc import AsyncIterator, Callable
from contextlib import asynccontextmanager

from fastapi import FastAPI, Request, Response
from fastapi.exception_handlers import http_exception_handler
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from fastapi.routing import APIRoute
from starlette.exceptions import HTTPException as StarletteHTTPException

from cloud.api import include_routes
from cloud.api.deps import Services, TokenSlots
from cloud.api.hub import Hub
from cloud.auth import Role, TokenEntry, TokenTable, read_tokens_file
from cloud.cells import CellsConfig
from cloud.clock import EdgeClocks
from cloud.dashboard import Dashboard, include_dashboard
from cloud.engine.lease import FileLock, open_lease
from cloud.engine.loop import Engine
from cloud.engine.retention import Pruner
from cloud.engine.supervisor import Supervisor, Watched
from cloud.errors import (
    ClientStalledError,
    ConfigError,
    ConflictError,
    NotOwnerError,
    OverloadedError,
    StoreError,
)
from cloud.metrics import Metrics
from cloud.replicas.forward import Forwarder, register_replica
from cloud.replicas.relay import Relay
from cloud.settings import Settings, get_settings
from cloud.store import SessionLimits, Store
from shared.messages import API_VERSION, MAX_BATCH

__all__ = ["WriteDeadline", "create_app", "load_tokens"]

log = logging.getLogger(__name__)
_DEV_WARNING = (
    "hrc cloud: dev mode (--dev or HRC_CLOUD_DEV=true): the dev token is an admin token "
    "(also accepted for edge posts; with --dev it is printed as HRC_DEV_TOKEN=...); "
    "not for production"
)


def load_tokens(settings: Settings) -> TokenTable:
    """The tokens file's entries, plus the dev admin token in dev mode; at least one."""
    entries: list[TokenEntry] = []
    if settings.tokens_file is not None:
        entries.extend(read_tokens_file(settings.tokens_file))
    if settings.dev:
        if settings.dev_token is None:
            raise ConfigError(
                "dev mode needs a dev token (HRC_CLOUD_DEV_TOKEN, or hrc cloud --dev)"
            )
        entries.append(
            TokenEntry(token=settings.dev_token.get_secret_value(), role=Role.ADMIN, name="dev")
        )
    if not entries:
        raise ConfigError(
            "no tokens: set HRC_CLOUD_TOKENS_FILE to a tokens file, or run `hrc cloud --dev` "
            "for a development admin token"
        )
    return TokenTable(entries)


def create_app(
    settings: Settings | None = None,
    *,
    on_ready: Callable[[], None] | None = None,
    file_lock: FileLock | None = None,
    on_failure: Callable[[str], None] | None = None,
) -> FastAPI:
    """A new app. ``on_ready`` runs once the lifespan has opened the database and started
    the engine (``hrc cloud`` prints its URL line then). ``file_lock``: the SQLite file's
    lock when the caller took it already (``hrc cloud`` does, to refuse in one line); the
    lifespan takes it otherwise, and a second engine on the file fails to start.
    ``on_failure(why)`` runs (the supervisor's thread) once a critical thread has ended:
    ``hrc cloud`` shuts down and exits non-zero; without it only ``/healthz`` and
    ``/readyz`` say so (503), for the liveness probe."""
    settings = settings or get_settings()
    tokens = load_tokens(settings)
    if settings.dev:
        # However it was turned on (--dev or HRC_CLOUD_DEV), say so where operators look.
        print(_DEV_WARNING, file=sys.stderr, flush=True)
    cells = CellsConfig.from_file(settings.cells_file)
    metrics = Metrics()
    dashboard = Dashboard(settings, metrics, cells.named)

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        store = Store(
            settings.database_url,
            history_seconds=settings.history_seconds,
            history_max_rows=settings.history_max_rows,
            session=SessionLimits.from_settings(settings),
        )
        hub = Hub(settings.stale_after, max_waiters=settings.max_waiters)
        loop = asyncio.get_running_loop()

        relay: Relay | None = None

        def publish(instructions):
            loop.call_soon_threadsafe(hub.publish, instructions)
            if relay is not None:
                relay.send(instructions)

        engine, lease, forwarder = None, None, None
        pruner = Pruner.from_settings(store, metrics, settings)
        supervisor = Supervisor(stall_after=settings.engine_stall_after, on_failure=on_failure)
        try:
            lease = open_lease(store, settings.stale_after, lock=file_lock)
            store.create_schema()
            engine = Engine(store, settings, cells, metrics, publish, lease=lease)
            if store.dialect == "postgresql":  # replicas: one database, any number of them
                relay, forwarder = _replicas(store, settings, metrics, lease.owner, engine, hub)
            hub.publish(engine.start())
            if relay is not None:
                relay.start()
            pruner.start()  # after the engine's first writes; its own connections
            clocks = EdgeClocks()
            _watch(supervisor, engine, lease)
            supervisor.start()
            app.state.services = Services(
                settings,
                tokens,
                metrics,
                store,
                engine,
                hub,
                clocks,
                forwarder,
                supervisor,
                TokenSlots(settings.max_waiters_per_token),
            )
            dashboard.start(app.state.services)
            if on_ready is not None:
                on_ready()
            yield
        finally:
            supervisor.stop()  # (first: the threads end on purpose now)
            hub.close()
            pruner.close()
            if relay is not None:
                relay.close()
            if forwarder is not None:
                await forwarder.aclose()
            if engine is not None:
                engine.stop()
            elif lease is not None:
                lease.close()
            store.close()

    app = FastAPI(
        title="hrc cloud decision service",
        version=API_VERSION,
        description="Edge predictions in, robot instructions out (P2 CDM + P1 ID3 planner).",
        lifespan=lifespan,
        max_body_size=settings.max_body_bytes,
        # The schema and the docs UI tell a stranger every route: off in production.
        docs_url="/docs" if settings.docs_enabled else None,
        redoc_url="/redoc" if settings.docs_enabled else None,
        openapi_url="/openapi.json" if settings.docs_enabled else None,
    )
    include_routes(app)
    include_dashboard(app)  # after the API, whose routes are matched first
    app.state.dashboard = dashboard
    _install_handlers(app, metrics)
    app.add_middleware(WriteDeadline, timeout=settings.write_timeout, metrics=metrics)
    return app


def _watch(supervisor: Supervisor, engine: Engine, lease) -> None:
    """The threads whose death ends the process: the engine (with its heartbeat) and the
    lease keeper (without it cells would never be checked nor taken over)."""
    supervisor.watch(Watched("engine", lambda: engine.alive, lambda: engine.heartbeat))
    supervisor.watch(Watched("lease keeper", lambda: lease.keeper_alive))


def _replicas(store, settings, metrics, owner, engine, hub) -> tuple[Relay, Forwarder]:
    """The relay (instructions between replicas) and the forwarder (predictions to their
    cells' owners) of a replica on PostgreSQL; it registers where it takes requests."""
    loop = asyncio.get_running_loop()

    def heard(instructions) -> None:  # (the relay's listener thread)
        loop.call_soon_threadsafe(hub.publish_foreign, instructions)
        engine.want({i.cell_id for i in instructions})

    relay = Relay(store, owner, metrics, heard, engine.reload_versions, settings.stale_after)
    engine.on_versions_stored = relay.versions_changed
    engine.problems.append(lambda: relay.problem)
    if settings.advertise_url is not None:
        register_replica(store, owner, settings.advertise_url)
    forwarder = Forwarder(
        store,
        owner,
        metrics,
        settings.ingest_timeout,
        settings.replica_ca_file,
        settings.replica_tls_name,
    )
    return relay, forwarder


class WriteDeadline:
    """Every write of a response must finish within ``timeout`` seconds, else the response
    is dropped (counted in ``hrc_cloud_write_timeouts_total``): a long-poll or SSE client
    that stops reading would otherwise hold its slot, a task and buffered bytes forever."""

    def __init__(self, app, timeout: float, metrics: Metrics) -> None:
        self.app = app
        self.timeout = timeout
        self.metrics = metrics

    async def __call__(self, scope, receive, send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return

        async def send_within(message) -> None:
            try:
                await asyncio.wait_for(send(message), self.timeout)
            except TimeoutError:
                raise ClientStalledError() from None

        try:
            await self.app(scope, receive, send_within)
        except Exception as exc:
            if not _stalled(exc):
                raise
            self.metrics.write_timeouts.inc()
            log.warning(
                "dropped a response to %s: not read within %s s", scope.get("path"), self.timeout
            )


def _stalled(exc: BaseException) -> bool:
    if isinstance(exc, ClientStalledError):
        return True
    if isinstance(exc, BaseExceptionGroup):
        return any(_stalled(e) for e in exc.exceptions)
    return _stalled(exc.__cause__) if exc.__cause__ is not None else False


def _install_handlers(app: FastAPI, metrics: Metrics) -> None:
    @app.exception_handler(RequestValidationError)
    async def invalid(request: Request, exc: RequestValidationError) -> JSONResponse:
        errors = list(exc.errors())
        if any(
            e.get("type") == "too_long" and tuple(e.get("loc", ()))[:2] == ("body", "predictions")
            for e in errors
        ):
            metrics.rejected.labels("413").inc()
            return JSONResponse(
                {"detail": f"too many predictions in one batch (at most {MAX_BATCH})"},
                status_code=413,
            )
        metrics.rejected.labels("422").inc()
        # No "input" echo: a 1 MB body should not come back in the error.
        detail = [
            {"loc": list(e.get("loc", ())), "msg": str(e.get("msg", "")), "type": e.get("type")}
            for e in errors
        ]
        return JSONResponse({"detail": detail}, status_code=422)

    @app.exception_handler(StarletteHTTPException)
    async def http_error(request: Request, exc: StarletteHTTPException) -> Response:
        if exc.status_code == 400 and exc.__cause__ is not None:
            # FastAPI's "error parsing the body" (e.g. bytes that are not UTF-8): an invalid
            # body like any other, so 422 as well.
            metrics.rejected.labels("422").inc()
            detail = [{"loc": ["body"], "msg": "body is not UTF-8 JSON", "type": "json_invalid"}]
            return JSONResponse({"detail": detail}, status_code=422)
        if exc.status_code == 413:  # the body size limit (Starlette's middleware)
            metrics.rejected.labels("413").inc()
        if exc.status_code == 405:
            # Starlette names only the first route's methods when one path has several
            # routes (GET and PUT /v1/cdm/rules): name them all.
            path = request.url.path
            allowed = sorted(
                {
                    m
                    for r in app.routes
                    if isinstance(r, APIRoute) and r.path_regex.match(path)
                    for m in r.methods or ()  # an APIRoute's methods are always a set
                }
            )
            headers = {**(exc.headers or {}), "Allow": ", ".join(allowed)}
            return JSONResponse({"detail": exc.detail}, status_code=405, headers=headers)
        return await http_exception_handler(request, exc)

    @app.exception_handler(OverloadedError)
    async def overloaded(request: Request, exc: OverloadedError) -> JSONResponse:
        metrics.rejected.labels("503").inc()
        return JSONResponse({"detail": str(exc)}, status_code=503, headers={"Retry-After": "1"})

    @app.exception_handler(NotOwnerError)
    async def not_owner(request: Request, exc: NotOwnerError) -> JSONResponse:
        metrics.rejected.labels("503").inc()
        return JSONResponse({"detail": str(exc)}, status_code=503, headers={"Retry-After": "1"})

    @app.exception_handler(ConflictError)
    async def conflict(request: Request, exc: ConflictError) -> JSONResponse:
        return JSONResponse({"detail": str(exc)}, status_code=409)

    @app.exception_handler(StoreError)
    async def store_failed(request: Request, exc: StoreError) -> JSONResponse:
        # (the engine or the store already logged the cause)
        return JSONResponse(
            {"detail": "database unavailable; retry later"},
            status_code=503,
            headers={"Retry-After": "1"},
        )
