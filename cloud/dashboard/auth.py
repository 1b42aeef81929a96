"""Sign-in, sign-out and who may see what on ``/dashboard`` (the one place it is decided).

A browser signs in by posting a token (any role but ``edge``: an edge token is a machine's
credential); the answer sets the session cookie ``hrc_session``: HttpOnly (page scripts
cannot read it), SameSite=Strict (no other site's page makes the browser send it),
``Path=/dashboard`` (never sent to ``/v1``, where bearer tokens rule), Secure on HTTPS or
when ``dashboard_secure_cookie`` is set. A browser's EventSource cannot send a bearer
header, hence the cookie.

Mutating requests (sign-out, the admin editors) must carry the session's CSRF token in the
``X-CSRF-Token`` header (the page reads it from ``/dashboard/api/me``) and, when the browser
sends an ``Origin``, come from this server's own origin. Roles: ``admin`` sees every cell
and edits; ``viewer`` sees its cells (every cell when its token lists none) and the admin
pages read-only; ``robot`` sees its cells only, read-only, and no admin page.
"""

from __future__ import annotations

from typing import Annotated

from fastapi import Depends, HTTPException, Request

from cloud.api.deps import Services
from cloud.auth import Principal, Role
from cloud.dashboard.service import Dashboard
from cloud.dashboard.sessions import Session

__all__ = [
    "COOKIE",
    "COOKIE_PATH",
    "CSRF_HEADER",
    "AdminReadDep",
    "AdminWriteDep",
    "SessionDep",
    "WriteSessionDep",
    "check_origin",
    "dashboard_of",
    "deny",
    "ensure_cell",
    "may_read_admin",
    "services_of",
    "session_of",
]

COOKIE = "hrc_session"
COOKIE_PATH = "/dashboard"
CSRF_HEADER = "X-CSRF-Token"


def dashboard_of(request: Request) -> Dashboard:
    return request.app.state.dashboard


def services_of(request: Request) -> Services:
    return request.app.state.services


def deny(request: Request, status: int, detail: str) -> HTTPException:
    services_of(request).metrics.rejected.labels(str(status)).inc()
    return HTTPException(status_code=status, detail=detail)


def session_of(request: Request) -> Session | None:
    """The request's live session, or None (no cookie, unknown, ended or expired)."""
    return dashboard_of(request).sessions.get(request.cookies.get(COOKIE))


async def require_session(request: Request) -> Session:
    session = session_of(request)
    if session is None:
        raise deny(request, 401, "not signed in (sign in at /dashboard/login)")
    return session


SessionDep = Annotated[Session, Depends(require_session)]


def check_origin(request: Request) -> None:
    """403 when the browser says the request comes from another origin."""
    origin = request.headers.get("origin")
    own = f"{request.url.scheme}://{request.url.netloc}"
    if origin is not None and origin != own:
        raise deny(request, 403, f"cross-origin request refused (origin {origin!r})")


async def require_write_session(request: Request, session: SessionDep) -> Session:
    check_origin(request)
    if not session.csrf_matches(request.headers.get(CSRF_HEADER)):
        raise deny(request, 403, f"missing or wrong {CSRF_HEADER} header")
    return session


WriteSessionDep = Annotated[Session, Depends(require_write_session)]


def may_read_admin(principal: Principal) -> bool:
    return principal.role in (Role.ADMIN, Role.VIEWER)


async def require_admin_read(request: Request, session: SessionDep) -> Session:
    if not may_read_admin(session.principal):
        raise deny(request, 403, f"role {session.principal.role} may not open the admin pages")
    return session


async def require_admin_write(request: Request, session: WriteSessionDep) -> Session:
    if session.principal.role is not Role.ADMIN:
        raise deny(request, 403, f"role {session.principal.role} may not change the rules")
    return session


AdminReadDep = Annotated[Session, Depends(require_admin_read)]
AdminWriteDep = Annotated[Session, Depends(require_admin_write)]


def ensure_cell(request: Request, session: Session, cell_id: str) -> None:
    """403 unless the session may see ``cell_id``."""
    if not session.principal.may_access_cell(cell_id):
        raise deny(request, 403, f"{session.principal.name} may not open cell {cell_id}")
