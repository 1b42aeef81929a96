"""The dashboard's JSON and event-stream routes under ``/dashboard/api`` (cookie sessions).

Not part of the public ``/v1`` API (left out of the OpenAPI schema): the page is their only
client. The admin editors call the ``/v1`` handlers themselves (``cloud.api.cdm.put_rules``,
``cloud.api.planner.put_examples``) with the same body models, so a table or an example
list is validated exactly as the API validates it and the page shows the API's own error.
"""

from __future__ import annotations

import json
from typing import Annotated, Any

from fastapi import APIRouter, HTTPException, Query, Request, Response
from fastapi.concurrency import run_in_threadpool
from fastapi.responses import JSONResponse, StreamingResponse
from pydantic import BaseModel, ConfigDict, Field

from cloud.api import cdm as cdm_api
from cloud.api import planner as planner_api
from cloud.api.deps import CellId
from cloud.api.schemas import CdmRulesIn, PlannerExamplesIn
from cloud.auth import Role
from cloud.clock import server_now
from cloud.dashboard import queries
from cloud.dashboard.auth import (
    COOKIE,
    COOKIE_PATH,
    AdminReadDep,
    AdminWriteDep,
    SessionDep,
    WriteSessionDep,
    check_origin,
    dashboard_of,
    deny,
    ensure_cell,
    may_read_admin,
    services_of,
)
from cloud.dashboard.sessions import Session
from cloud.dashboard.views import (
    edges_of,
    examples_diff,
    rules_diff,
    since,
    versions_with_diffs,
)
from shared.messages import Id
from shared.vocab import (
    COMMUNICATION_ACTIONS,
    PRODUCTION_ACTIONS,
    ContactType,
    RobotPlan,
    SafetyLevel,
    SafetyState,
)

__all__ = ["router"]

router = APIRouter(prefix="/dashboard/api", include_in_schema=False)

#: Instructions one timeline answer holds at most (about 10 minutes of one cell at 5/s).
TIMELINE_LIMIT = 3000
#: Recent predictions of a cell read to list the edges that feed it.
EDGE_SAMPLE = 200
#: Versions and changes the admin page lists.
ADMIN_LIMIT = 50
#: Headers of every dashboard answer: no caching of live data, no framing, no referrer.
HEADERS = {
    "Cache-Control": "no-store",
    "X-Content-Type-Options": "nosniff",
    "Referrer-Policy": "no-referrer",
    "X-Frame-Options": "DENY",
}


def _json(data: Any, status: int = 200) -> JSONResponse:
    return JSONResponse(data, status_code=status, headers=HEADERS)


class SignIn(BaseModel):
    model_config = ConfigDict(extra="forbid")
    token: str = Field(min_length=1, max_length=4096)


def _me(request: Request, session: Session) -> dict[str, Any]:
    p = session.principal
    return {
        "name": p.name,
        "role": p.role.value,
        "cells": sorted(p.cells) if p.cells is not None else None,
        "csrf": session.csrf,
        "may_edit": p.role is Role.ADMIN,
        "may_read_admin": may_read_admin(p),
        "stale_after": services_of(request).settings.stale_after,
    }


@router.post("/session")
async def sign_in(body: SignIn, request: Request) -> Response:
    """Exchange a token for a session cookie (any role but edge)."""
    check_origin(request)
    dash = dashboard_of(request)
    client = request.client.host if request.client else "unknown"
    if not dash.limiter.allowed(client):
        dash.signins.labels("limited").inc()
        raise HTTPException(429, "too many failed sign-ins from this address; wait a minute")
    principal = services_of(request).tokens.authenticate(body.token)
    if principal is None or principal.role is Role.EDGE:
        dash.limiter.failed(client)
        dash.signins.labels("refused").inc()
        if principal is None:
            raise deny(request, 401, "unknown token")
        raise deny(request, 403, "an edge token cannot sign in to the dashboard")
    session_id, session = dash.sessions.create(principal)
    dash.signins.labels("ok").inc()
    response = _json(_me(request, session))
    response.set_cookie(
        COOKIE,
        session_id,
        max_age=int(dash.settings.dashboard_session_max),
        path=COOKIE_PATH,
        httponly=True,
        samesite="strict",
        secure=request.url.scheme == "https" or dash.settings.dashboard_secure_cookie,
    )
    return response


@router.delete("/session")
async def sign_out(request: Request, _: WriteSessionDep) -> Response:
    dashboard_of(request).sessions.end(request.cookies.get(COOKIE))
    response = _json({"signed_out": True})
    response.delete_cookie(COOKIE, path=COOKIE_PATH, httponly=True, samesite="strict")
    return response


@router.get("/me")
async def me(request: Request, session: SessionDep) -> Response:
    return _json(_me(request, session))


@router.get("/stream")
async def stream(
    request: Request,
    session: SessionDep,
    cell: Annotated[Id | None, Query(description="The cell a cell view shows.")] = None,
) -> Response:
    """Server-sent events for every cell the session may see (``cloud.dashboard.feed``)."""
    dash = dashboard_of(request)
    if cell is not None:
        ensure_cell(request, session, cell)
    feed, resolver = dash.feed, dash.resolver
    if feed.streams >= dash.settings.dashboard_max_streams:
        dash.refused_streams.inc()
        raise HTTPException(503, "too many dashboard streams open; retry later")
    sub = feed.subscribe(session.principal, cell)
    seconds = services_of(request).settings.stream_max_seconds
    headers = {**HEADERS, "X-Accel-Buffering": "no"}  # a proxy must not buffer the stream
    return StreamingResponse(
        feed.events(sub, resolver.rows, seconds), media_type="text/event-stream", headers=headers
    )


@router.get("/cells/{cell_id}")
async def cell_detail(cell_id: CellId, request: Request, session: SessionDep) -> Response:
    """The cell's tile, its current instruction with the predictions it rests on, and the
    edges seen in its recent predictions."""
    ensure_cell(request, session, cell_id)
    dash, services = dashboard_of(request), services_of(request)
    current = await dash.resolver.rows([services.hub.get(cell_id)])
    records = await run_in_threadpool(services.store.predictions_of, cell_id, EDGE_SAMPLE)
    return _json(
        {
            "now": server_now(),
            "stale_after": services.settings.stale_after,
            "summary": json.loads(dash.feed.summary(cell_id)),
            "current": current,
            "edges": edges_of(records),
        }
    )


@router.get("/cells/{cell_id}/timeline")
async def timeline(
    cell_id: CellId,
    request: Request,
    session: SessionDep,
    minutes: Annotated[float, Query(gt=0, le=60)] = 5.0,
) -> Response:
    """The cell's instructions of the last ``minutes`` (at most ``TIMELINE_LIMIT``), oldest
    first, with the predictions they rest on."""
    ensure_cell(request, session, cell_id)
    dash, services = dashboard_of(request), services_of(request)
    history = await run_in_threadpool(
        queries.history_of, services.store, cell_id, since(minutes), TIMELINE_LIMIT
    )
    data = await dash.resolver.rows(history)
    data.update(now=server_now(), minutes=minutes, truncated=len(history) >= TIMELINE_LIMIT)
    return _json(data)


# ---- admin ---------------------------------------------------------------------------------


def _vocabulary() -> dict[str, list[str]]:
    return {
        "contacts": [c.value for c in ContactType],
        "states": [s.value for s in SafetyState],
        "levels": [lvl.value for lvl in SafetyLevel],
        "production": sorted(a.value for a in PRODUCTION_ACTIONS),
        "communication": sorted(a.value for a in COMMUNICATION_ACTIONS),
        "plans": [p.value for p in RobotPlan],
    }


async def _admin_page(request: Request, current: dict, history, kind: str, diff) -> Response:
    """``current``, the stored versions of ``kind`` (newest first) with who stored each and
    its ``diff`` to the version before, and the vocabularies the editors offer."""
    store = services_of(request).store
    versions = await run_in_threadpool(history, store, ADMIN_LIMIT)
    changes = await run_in_threadpool(queries.changes, store, ADMIN_LIMIT * 4)
    return _json(
        {
            "current": current,
            "versions": versions_with_diffs(versions, changes, kind, diff),
            "vocabulary": _vocabulary(),
        }
    )


@router.get("/admin/rules")
async def admin_rules(request: Request, _: AdminReadDep) -> Response:
    rules = services_of(request).engine.rules
    current = {"version": rules.version, "rules": rules.to_wire()}
    return await _admin_page(request, current, queries.rules_history, "cdm_rules", rules_diff)


@router.put("/admin/rules")
async def admin_put_rules(body: CdmRulesIn, request: Request, session: AdminWriteDep):
    return await cdm_api.put_rules(body, session.principal, services_of(request))


@router.get("/admin/planner")
async def admin_planner(request: Request, session: AdminReadDep) -> Response:
    """The tree, its examples, and the versions with the examples each added and removed."""
    tree = await planner_api.get_tree(session.principal, services_of(request))
    return await _admin_page(
        request,
        tree.model_dump(mode="json"),
        queries.planner_history,
        "planner_examples",
        examples_diff,
    )


@router.put("/admin/planner/examples")
async def admin_put_examples(body: PlannerExamplesIn, request: Request, session: AdminWriteDep):
    return await planner_api.put_examples(body, session.principal, services_of(request))


@router.get("/admin/audit")
async def admin_audit(request: Request, _: AdminReadDep) -> Response:
    """Who changed what when (the rules and the planner's examples), newest first."""
    rows = await run_in_threadpool(queries.changes, services_of(request).store, ADMIN_LIMIT * 4)
    return _json(
        {
            "changes": [
                {"at": c.at.isoformat(), "actor": c.actor, "kind": c.kind, "version": c.version}
                for c in rows
            ]
        }
    )
