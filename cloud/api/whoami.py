"""``GET /v1/whoami``: the caller's token as the cloud sees it (any role).

A process checks its token with it when it starts (``hrc edge`` exits on 401/403 or a token
of the wrong role) instead of learning it from every upload refused later. The reply names
the token's entry, never the token."""

from __future__ import annotations

from fastapi import APIRouter

from cloud.api.common import errors
from cloud.api.deps import AnyRoleDep, AuthFirstRoute
from cloud.api.schemas import WhoAmI

router = APIRouter(tags=["auth"], route_class=AuthFirstRoute)


@router.get(
    "/whoami",
    responses=errors(401),
    summary="The caller's token: role, name, the cells it may access, its edge binding",
)
async def whoami(principal: AnyRoleDep) -> WhoAmI:
    cells = None if principal.cells is None else sorted(principal.cells)
    return WhoAmI(
        role=principal.role.value,
        name=principal.name,
        cells=cells,
        edge_id=principal.edge_id,
    )
