"""All routes, wired in one place: ``/v1/...`` for the API, probes and metrics at the root.

Each router is included into the app directly (one level): this FastAPI matches through
included routers on every request, so nesting costs time on the hot path.
"""

from __future__ import annotations

from fastapi import FastAPI

from cloud.api import cdm, health, instructions, latch, planner, predictions, whoami
from shared.messages import API_PREFIX

__all__ = ["include_routes"]


def include_routes(app: FastAPI) -> None:
    for module in (predictions, instructions, latch, cdm, planner, whoami):
        app.include_router(module.router, prefix=API_PREFIX)
    app.include_router(health.router)
