"""Probes (no token: they are for the orchestrator) and metrics (a token of role admin or
metrics unless ``metrics_open``: they name edges, cells and clock offsets)."""

from __future__ import annotations

import logging

from fastapi import APIRouter, Request, Response
from fastapi.concurrency import run_in_threadpool
from fastapi.responses import JSONResponse
from prometheus_client import CONTENT_TYPE_LATEST

from cloud.api.common import errors
from cloud.api.deps import ServicesDep, metrics_reader
from cloud.api.schemas import Health
from cloud.errors import StoreError

router = APIRouter(tags=["health"])
log = logging.getLogger(__name__)


@router.get(
    "/healthz",
    summary="The process is alive and working (for a liveness probe)",
    responses={503: {"model": Health, "description": "A critical thread died or hangs."}},
)
async def healthz(services: ServicesDep) -> Health:
    """503 when a critical thread (the engine, the lease keeper) has ended, or the engine
    has not come round its loop within ``engine_stall_after``: restarting the process is
    what helps. A database that does not answer is ``/readyz``'s business, not this."""
    problem = services.supervisor.liveness() if services.supervisor is not None else None
    if problem is not None:
        return JSONResponse(  # type: ignore[return-value]  # a 503 bypasses the model
            {"status": "failing", "detail": problem}, status_code=503
        )
    return Health(status="ok")


@router.get(
    "/readyz",
    summary="The engine runs, the database answers and takes writes, leases hold",
    responses={503: {"model": Health, "description": "Not ready."}},
)
async def readyz(services: ServicesDep) -> Health:
    """503 when the engine stopped, its writes fail or stall (longer than ``stale_after``),
    the cell lease connection is lost, or the database does not answer. The detail names
    which, never the database's own message (this route needs no token; the log has it)."""
    supervisor = services.supervisor
    problem = supervisor.liveness() if supervisor is not None else None
    problem = problem or services.engine.problem()
    if problem is None:
        try:
            await run_in_threadpool(services.store.ping)
        except StoreError as exc:
            log.error("readyz: %s", exc)
            problem = "database unavailable"
    if problem is not None:
        return JSONResponse(  # type: ignore[return-value]  # a 503 bypasses the model
            {"status": "not ready", "detail": problem}, status_code=503
        )
    return Health(status="ready")


@router.get(
    "/metrics",
    summary="Prometheus metrics",
    response_class=Response,
    responses={
        200: {"content": {CONTENT_TYPE_LATEST: {}}},
        **errors(401, 403),
    },
)
async def metrics(request: Request, services: ServicesDep) -> Response:
    """Prometheus text. Needs ``Authorization: Bearer`` with an admin or metrics token (401
    without, 403 for other roles) unless ``metrics_open`` is set."""
    if not services.settings.metrics_open:
        await metrics_reader.check(request)  # type: ignore[attr-defined]  # set by _authorizer
    services.metrics.waiters.set(services.hub.waiters)
    return Response(services.metrics.render(), media_type=CONTENT_TYPE_LATEST)
