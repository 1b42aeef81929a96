"""The cloud's dashboard (``/dashboard``, docs/dashboard.md): cells overview, one cell's
view, and the admin editors, live over one server-sent-event stream per open page.

``Dashboard`` (``service``) holds the sessions and the feed; ``include_dashboard`` adds the
routes to an app after the API's, so the ingestion path matches its routes first.
"""

from __future__ import annotations

from fastapi import FastAPI

from cloud.dashboard import api, pages
from cloud.dashboard.service import Dashboard

__all__ = ["Dashboard", "include_dashboard"]


def include_dashboard(app: FastAPI) -> None:
    app.include_router(pages.router)
    app.include_router(api.router)
    pages.mount_static(app)
