"""``POST /v1/predictions`` (edges) and ``GET /v1/cells/{cell_id}/predictions`` (audit)."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Query, Request, Response
from fastapi.concurrency import run_in_threadpool

from cloud.api.admission import admit
from cloud.api.common import engine_answer, errors
from cloud.api.deps import AdminDep, AuthFirstRoute, CellId, EdgeDep, ServicesDep
from cloud.api.schemas import AuditEntry, AuditPage
from cloud.clock import server_now
from cloud.errors import ForwardRefused, NotOwnerError
from cloud.replicas.forward import FORWARDED_BY
from shared.messages import SHA256_PREFIX, IngestReply, PredictionBatch

router = APIRouter(tags=["predictions"], route_class=AuthFirstRoute)


@router.post(
    "/predictions",
    responses=errors(401, 403, 413, 503),
    summary="Ingest a batch of edge predictions (idempotent by prediction id)",
)
async def post_predictions(
    batch: PredictionBatch, principal: EdgeDep, services: ServicesDep, request: Request
) -> IngestReply:
    """1..1000 predictions (``shared.messages.MAX_BATCH``). A repeated id (in the batch, or
    from any earlier batch) is counted in ``duplicates`` and changes nothing. A prediction
    captured more than ``stale_after`` before it arrived (on the server's clock, with the
    edge's clock offset from ``sent_at``) is stored but never applied (``old``). The reply
    comes after the batch is durably committed and holds the current instruction of every
    cell the batch names; 503 when that does not happen within ``ingest_timeout``. With
    replicas (PostgreSQL), the predictions of cells another replica owns are sent on to it
    and its reply merged in (``cloud.replicas.forward``)."""
    received = server_now()  # monotonic: a step of the wall clock ages nothing
    s = services.settings
    captured = admit(
        batch,
        principal=principal,
        clocks=services.clocks,
        received=received,
        future_tolerance=s.future_tolerance,
        metrics=services.metrics,
    )
    at = {p.id: c for p, c in zip(batch.predictions, captured, strict=True)}

    async def local(part: PredictionBatch) -> IngestReply:
        future = services.engine.ingest(
            part.predictions, [at[p.id] for p in part.predictions], received
        )
        result = await engine_answer(services, future)
        return IngestReply(
            accepted=result.accepted,
            duplicates=result.duplicates,
            late=result.late,
            old=result.old,
            instructions=result.instructions,
        )

    try:
        return await local(batch)
    except NotOwnerError as refused:
        if services.forwarder is None or FORWARDED_BY in request.headers:
            raise
        try:
            return await services.forwarder.forward(
                batch, refused, request.headers["authorization"], local
            )
        except ForwardRefused as no:
            return Response(  # type: ignore[return-value]  # the replica's refusal, as is
                no.body, no.status, media_type=no.content_type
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
    model: Annotated[
        str | None,
        Query(
            pattern=f"^[0-9a-f]{{{SHA256_PREFIX}}}$",
            description="Only predictions one of whose models has this sha256 prefix "
            "(ModelRef.sha256): the reverse trace of an incident.",
        ),
    ] = None,
    before: Annotated[
        int | None,
        Query(
            ge=1, le=2**63 - 1, description="A page's ``next_before``: the rows stored before it."
        ),
    ] = None,
) -> AuditPage:
    records = await run_in_threadpool(
        lambda: services.store.predictions_of(cell_id, limit, model_sha256=model, before=before)
    )
    full = len(records) == limit
    return AuditPage(
        cell_id=cell_id,
        next_before=records[-1].num if full and records else None,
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
