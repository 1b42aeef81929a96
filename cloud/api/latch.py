"""``POST /v1/cells/{cell_id}/acknowledge``: release a cell's latched danger stop (cells
configured with ``latch_danger``; off by default). Audited: who, when, which stop
(``GET /v1/cells/{cell_id}/acknowledgements``, admin)."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, HTTPException, Query
from fastapi.concurrency import run_in_threadpool

from cloud.api.common import engine_answer, errors
from cloud.api.deps import AdminDep, AnyCellRoleDep, AuthFirstRoute, CellId, ServicesDep
from cloud.api.schemas import AcknowledgementOut, AcknowledgementPage
from cloud.auth import Role
from cloud.engine import records
from shared.messages import Instruction

router = APIRouter(tags=["instructions"], route_class=AuthFirstRoute)


@router.post(
    "/cells/{cell_id}/acknowledge",
    responses=errors(401, 403, 409, 503),
    summary="Release the cell's latched danger stop (admin, or a role allowed to)",
)
async def acknowledge(
    cell_id: CellId, principal: AnyCellRoleDep, services: ServicesDep
) -> Instruction:
    """Allowed for admin and the roles in ``HRC_CLOUD_ACKNOWLEDGE_ROLES`` (for their own
    cells). 409 when the cell is not latched, its perception is stale or still says danger,
    or its latch is not stored yet (the latch stays). Stored (who, when, the seq that
    latched) before the latch is released; the answer is the cell's new instruction."""
    allowed = {Role.ADMIN, *(Role(r) for r in services.settings.acknowledge_roles)}
    if principal.role not in allowed:
        services.metrics.rejected.labels("403").inc()
        raise HTTPException(
            403,
            f"role {principal.role} may not acknowledge (allowed: {', '.join(sorted(allowed))})",
        )
    return await engine_answer(services, services.engine.acknowledge(cell_id, principal.name))


@router.get(
    "/cells/{cell_id}/acknowledgements",
    responses=errors(401, 403, 503),
    summary="Who released the cell's latched stops, and when (audit, admin), oldest first",
)
async def get_acknowledgements(
    cell_id: CellId,
    _: AdminDep,
    services: ServicesDep,
    limit: Annotated[int, Query(ge=1, le=1000)] = 100,
) -> AcknowledgementPage:
    acks = await run_in_threadpool(records.acknowledgements_of, services.store, cell_id, limit)
    return AcknowledgementPage(
        cell_id=cell_id,
        acknowledgements=[
            AcknowledgementOut(by=a.by, at=a.at, latched_seq=a.latched_seq) for a in acks
        ],
    )
