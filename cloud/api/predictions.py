"""``POST /v1/predictions`` (edges) and ``GET /v1/cells/{cell_id}/predictions`` (audit)."""

from __future__ import annotations

import time
from typing import Annotated

from fastapi import APIRouter, Query
from fastapi.concurrency import run_in_threadpool

from cloud.admission import admit
from cloud.api.common import engine_answer, errors
from cloud.deps import AdminDep, AuthFirstRoute, CellId, EdgeDep, ServicesDep
from cloud.schemas import AuditEntry, AuditPage
from shared.messages import IngestReply, PredictionBatch

router = APIRouter(tags=["predictions"], route_class=AuthFirstRoute)


@router.post(
    "/predictions",
    responses=errors(401, 403, 413, 503),
    summary="Ingest a batch of edge predictions (idempotent by prediction id)",
)
async def post_predictions(
    batch: PredictionBatch, principal: EdgeDep, services: ServicesDep
) -> IngestReply:
    """1..1000 predictions (``shared.messages.MAX_BATCH``). A repeated id (in the batch, or
    from any earlier batch) is counted in ``duplicates`` and changes nothing. A prediction
    captured more than ``stale_after`` before it arrived (on the server's clock, with the
    edge's clock offset from ``sent_at``) is stored but never applied (``old``). The reply
    comes after the batch is durably committed and holds the current instruction of every
    cell the batch names; 503 when that does not happen within ``ingest_timeout``."""
    received = time.time()
    s = services.settings
    captured = admit(batch, principal, services.clocks, received, s.future_tolerance,
                     services.metrics)  # fmt: skip
    future = services.engine.ingest(batch.predictions, captured, received)
    result = await engine_answer(services, future)
    return IngestReply(
        accepted=result.accepted,
        duplicates=result.duplicates,
        late=result.late,
        old=result.old,
        instructions=result.instructions,
    )


@router.get(
    "/cells/{cell_id}/predictions",
    responses=errors(401, 403, 503),
    summary="The stored predictions of a cell, newest first (audit trail, admin)",
)
async def get_predictions(
    cell_id: CellId,
    _: AdminDep,
    services: ServicesDep,
    limit: Annotated[int, Query(ge=1, le=1000)] = 100,
) -> AuditPage:
    records = await run_in_threadpool(services.store.predictions_of, cell_id, limit)
    return AuditPage(
        cell_id=cell_id,
        predictions=[
            AuditEntry(
                prediction=r.prediction,
                received_at=r.received_at,
                applied=r.applied,
                status=r.status,
                captured_server_at=r.captured_server_at,
            )
            for r in records
        ],
    )
