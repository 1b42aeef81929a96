"""All routes, wired in one place: ``/v1/...`` for the API, probes and metrics at the root."""

from __future__ import annotations

from fastapi import APIRouter

from cloud.api import cdm, health, instructions, planner, predictions
from shared.messages import API_PREFIX

__all__ = ["root_router"]

v1 = APIRouter(prefix=API_PREFIX)
v1.include_router(predictions.router)
v1.include_router(instructions.router)
v1.include_router(cdm.router)
v1.include_router(planner.router)

root_router = APIRouter()
root_router.include_router(v1)
root_router.include_router(health.router)
