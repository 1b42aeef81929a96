"""The dashboard's HTML pages and its static files (hand-written JS, CSS; no CDN, nothing
fetched from elsewhere: the page works offline).

Pages are static shells; their scripts load the data from ``/dashboard/api``. A page that
needs a session redirects to the sign-in page without one, and answers 403 (a page saying
why) when the session may not see it, so a robot token cannot open another cell or the
admin pages even by URL.
"""

from __future__ import annotations

import html
from importlib import resources

from fastapi import APIRouter, FastAPI, Request
from fastapi.responses import HTMLResponse, RedirectResponse, Response
from fastapi.staticfiles import StaticFiles

from cloud.api.deps import CellId
from cloud.dashboard.api import HEADERS
from cloud.dashboard.auth import may_read_admin, session_of

__all__ = ["STATIC", "mount_static", "router"]

STATIC = resources.files("cloud.dashboard") / "static"
router = APIRouter(include_in_schema=False)

#: Scripts and styles only from this server, no inline code, no framing.
CSP = (
    "default-src 'none'; script-src 'self'; style-src 'self'; img-src 'self' data:; "
    "connect-src 'self'; base-uri 'none'; form-action 'self'; frame-ancestors 'none'"
)
_PAGE_HEADERS = {**HEADERS, "Content-Security-Policy": CSP}


def _page(name: str, status: int = 200) -> HTMLResponse:
    return HTMLResponse((STATIC / name).read_text(encoding="utf-8"), status, _PAGE_HEADERS)


def _forbidden(text: str) -> HTMLResponse:
    body = (STATIC / "forbidden.html").read_text(encoding="utf-8")
    return HTMLResponse(body.replace("{{reason}}", html.escape(text)), 403, _PAGE_HEADERS)


def _to_sign_in() -> Response:
    return RedirectResponse("/dashboard/login", 303, headers=HEADERS)


@router.get("/dashboard")
async def root() -> Response:
    return RedirectResponse("/dashboard/", 307, headers=HEADERS)


@router.get("/dashboard/login")
async def login() -> Response:
    return _page("login.html")


@router.get("/dashboard/")
async def overview(request: Request) -> Response:
    if session_of(request) is None:
        return _to_sign_in()
    return _page("overview.html")


@router.get("/dashboard/cells/{cell_id}")
async def cell(cell_id: CellId, request: Request) -> Response:
    session = session_of(request)
    if session is None:
        return _to_sign_in()
    if not session.principal.may_access_cell(cell_id):
        return _forbidden(f"{session.principal.name} may not open cell {cell_id}.")
    return _page("cell.html")


@router.get("/dashboard/admin")
async def admin(request: Request) -> Response:
    session = session_of(request)
    if session is None:
        return _to_sign_in()
    if not may_read_admin(session.principal):
        return _forbidden(
            f"{session.principal.name} (role {session.principal.role}) may not open the "
            "admin pages."
        )
    return _page("admin.html")


def mount_static(app: FastAPI) -> None:
    app.mount("/dashboard/static", StaticFiles(directory=str(STATIC)), name="dashboard-static")
