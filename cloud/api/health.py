"""Probes and metrics (no token: they are for the orchestrator and Prometheus)."""

from __future__ import annotations

from fastapi import APIRouter, Response
from fastapi.concurrency import run_in_threadpool
from fastapi.responses import JSONResponse
from prometheus_client import CONTENT_TYPE_LATEST

from cloud.deps import ServicesDep
from cloud.errors import StoreError
from cloud.schemas import Health

router = APIRouter(tags=["health"])


@router.get("/healthz", summary="The process is up")
async def healthz() -> Health:
    return Health(status="ok")


@router.get(
    "/readyz",
    summary="The database answers and the decision engine runs",
    responses={503: {"model": Health, "description": "Not ready."}},
)
async def readyz(services: ServicesDep) -> Health:
    if not services.engine.alive:
        return JSONResponse({"status": "not ready", "detail": "engine stopped"}, status_code=503)
    try:
        await run_in_threadpool(services.store.ping)
    except StoreError as exc:
        return JSONResponse({"status": "not ready", "detail": str(exc)}, status_code=503)
    return Health(status="ready")


@router.get(
    "/metrics",
    summary="Prometheus metrics",
    response_class=Response,
    responses={200: {"content": {CONTENT_TYPE_LATEST: {}}}},
)
async def metrics(services: ServicesDep) -> Response:
    services.metrics.waiters.set(services.hub.waiters)
    return Response(services.metrics.render(), media_type=CONTENT_TYPE_LATEST)
