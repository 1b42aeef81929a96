"""Request dependencies: the app's services, and the one place auth is decided.

401 (with ``WWW-Authenticate: Bearer``) when the token is missing or unknown; 403 when the
token's role may not call the route, or a robot token names a cell it does not own in the
path. (An edge token's predictions for other cells or edge ids are refused one by one with
422 by ``cloud.api.admission``, so that one bad prediction never blocks a batch.)
"""

from __future__ import annotations

from collections.abc import Awaitable, Callable, Coroutine
from dataclasses import dataclass
from typing import Annotated, Any

from fastapi import Depends, HTTPException, Path, Request, Response
from fastapi.routing import APIRoute
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer

from cloud.api.hub import Hub
from cloud.auth import Principal, Role, TokenTable
from cloud.clock import EdgeClocks
from cloud.engine.loop import Engine
from cloud.engine.supervisor import Supervisor
from cloud.metrics import Metrics
from cloud.replicas.forward import Forwarder
from cloud.settings import Settings
from cloud.store import Store

__all__ = [
    "AdminDep",
    "AnyRoleDep",
    "AuthFirstRoute",
    "CellId",
    "CellReaderDep",
    "EdgeDep",
    "Services",
    "ServicesDep",
    "TokenSlots",
    "metrics_reader",
]

CellId = Annotated[
    str, Path(min_length=1, max_length=64, pattern=r"^[A-Za-z0-9_.-]+$", description="Cell id.")
]


class TokenSlots:
    """The long-polls and streams each principal (token) holds at once, at most ``limit``
    (``max_waiters_per_token``): beyond it 429, so that one token never takes all of the
    hub's slots. The event loop's thread only (the routes that wait are async)."""

    def __init__(self, limit: int) -> None:
        self.limit = limit
        self._held: dict[Principal, int] = {}

    def admit(self, principal: Principal, services: Services) -> None:
        held = self._held.get(principal, 0)
        if held >= self.limit:
            services.metrics.rejected.labels("429").inc()
            raise HTTPException(
                status_code=429,
                detail=f"token {principal.name} holds {held} long-polls and streams already "
                f"(limit {self.limit} per token); retry later",
                headers={"Retry-After": "1"},
            )
        self._held[principal] = held + 1

    def release(self, principal: Principal) -> None:
        held = self._held.get(principal, 0) - 1
        if held > 0:
            self._held[principal] = held
        else:
            self._held.pop(principal, None)


@dataclass
class Services:
    """What the routes use; built by the lifespan, stored on ``app.state.services``."""

    settings: Settings
    tokens: TokenTable
    metrics: Metrics
    store: Store
    engine: Engine
    hub: Hub
    clocks: EdgeClocks
    #: replicas (PostgreSQL): sends predictions of other replicas' cells on to them
    forwarder: Forwarder | None = None
    #: the long-lived threads' watcher (``/healthz``); None where nothing watches them
    supervisor: Supervisor | None = None
    #: long-polls and streams per token (None: no limit but the hub's)
    token_slots: TokenSlots | None = None


async def get_services(request: Request) -> Services:
    return request.app.state.services


ServicesDep = Annotated[Services, Depends(get_services)]

_bearer = HTTPBearer(auto_error=False, description="Authorization: Bearer <token>")


def _deny(services: Services, status: int, detail: str) -> HTTPException:
    services.metrics.rejected.labels(str(status)).inc()
    headers = {"WWW-Authenticate": "Bearer"} if status == 401 else None
    return HTTPException(status_code=status, detail=detail, headers=headers)


_PRINCIPAL = "hrc.principal"  # request scope key: the principal AuthFirstRoute found


def _authorizer(*roles: Role, cell_scoped: bool = False) -> Callable[..., Awaitable[Principal]]:
    allowed = ", ".join(r.value for r in roles)

    async def check(request: Request) -> Principal:
        services: Services = request.app.state.services
        credentials = await _bearer(request)
        if credentials is None:
            raise _deny(services, 401, "missing bearer token (Authorization: Bearer <token>)")
        principal = services.tokens.authenticate(credentials.credentials)
        if principal is None:
            raise _deny(services, 401, "unknown bearer token")
        if principal.role not in roles:
            raise _deny(services, 403, f"role {principal.role} may not do this (needs {allowed})")
        if cell_scoped:
            cell_id = request.path_params.get("cell_id", "")
            if not principal.may_access_cell(cell_id):
                raise _deny(services, 403, f"token {principal.name} may not access cell {cell_id}")
        return principal

    async def authorize(
        request: Request,
        _credentials: Annotated[HTTPAuthorizationCredentials | None, Depends(_bearer)],
    ) -> Principal:
        found = request.scope.get(_PRINCIPAL)
        return found if found is not None else await check(request)

    authorize.check = check  # type: ignore[attr-defined]  # AuthFirstRoute calls it first
    return authorize


class AuthFirstRoute(APIRoute):
    """A route that decides auth before FastAPI reads and parses the body (FastAPI parses the
    JSON body before it solves any dependency): a caller without a valid token or role costs
    no parsing and learns nothing about the body. Every router of ``cloud.api`` uses it."""

    def get_route_handler(self) -> Callable[[Request], Coroutine[Any, Any, Response]]:
        handler = super().get_route_handler()
        checks = [c for d in self.dependant.dependencies if (c := getattr(d.call, "check", None))]
        if not checks:
            return handler

        async def auth_first(request: Request) -> Response:
            request.scope[_PRINCIPAL] = await checks[0](request)
            return await handler(request)

        return auth_first


AdminDep = Annotated[Principal, Depends(_authorizer(Role.ADMIN))]
EdgeDep = Annotated[Principal, Depends(_authorizer(Role.ADMIN, Role.EDGE))]
CellReaderDep = Annotated[Principal, Depends(_authorizer(Role.ADMIN, Role.ROBOT, cell_scoped=True))]
#: every role but metrics (a scraper's token reads /metrics only)
_READERS = tuple(r for r in Role if r is not Role.METRICS)
AnyRoleDep = Annotated[Principal, Depends(_authorizer(*_READERS))]
#: Any such role, for a cell in the path the token may access (the route decides the role).
AnyCellRoleDep = Annotated[Principal, Depends(_authorizer(*_READERS, cell_scoped=True))]
#: ``/metrics`` unless ``metrics_open``: the route calls its ``check`` (401/403) itself
metrics_reader = _authorizer(Role.ADMIN, Role.METRICS)
