"""What a ``POST /v1/predictions`` batch must pass before the engine sees it, and its capture
times on the server's clock.

Each refusal names one prediction (``["body", "predictions", i, field]``) and the batch is
answered 422 as a whole, with nothing stored: the edge's uplink splits a refused batch until
the bad predictions are alone, parks those and delivers the rest. Never a 403 for a batch,
which an edge would retry forever. Refused: a cell the token may not post for, another
``edge_id`` than the token's, a time without UTC form, and a capture time (mapped with the
edge's clock offset, ``cloud.clock``) later than the batch's arrival by more than
``future_tolerance``. A batch's ``sent_at`` sample enters its edges' clock offsets only once
the whole batch is admitted: a refused one moves no edge's clock. Accepted but counted
(``hrc_cloud_predictions_unattributed``): a prediction without ``models`` (an older edge;
docs/wire.md).
"""

from __future__ import annotations

from datetime import UTC
from typing import Any

from fastapi.exceptions import RequestValidationError

from cloud.auth import Principal
from cloud.clock import EdgeClocks
from cloud.metrics import Metrics
from shared.messages import PredictionBatch

__all__ = ["admit"]


def _refusal(i: int, field: str, msg: str, kind: str) -> dict[str, Any]:
    return {"loc": ("body", "predictions", i, field), "msg": msg, "type": kind}


def admit(
    batch: PredictionBatch,
    *,
    principal: Principal,
    clocks: EdgeClocks,
    received: float,
    future_tolerance: float,
    metrics: Metrics,
) -> list[float]:
    """The capture time of every prediction on the server's clock (never after
    ``received``); raises ``RequestValidationError`` (422) naming each refused one."""
    sent_at = None
    if batch.sent_at is not None:
        try:
            sent_at = batch.sent_at.timestamp()
        except OverflowError:
            msg = "sent_at has no UTC equivalent in years 1..9999"
            raise RequestValidationError(
                [{"loc": ("body", "sent_at"), "msg": msg, "type": "datetime_range"}]
            ) from None
    else:
        metrics.without_sent_at.inc()
    edges = list(dict.fromkeys(p.edge_id for p in batch.predictions))
    # Previewed only: a refused batch (another edge's token, a cell not allowed) must not
    # move the clock of the edge it names; the samples are kept once the batch is admitted.
    offsets = {e: clocks.offset(e, sent_at, received, record=False) for e in edges}
    bad: list[tuple[str, dict[str, Any]]] = []
    captured = []
    for i, p in enumerate(batch.predictions):
        at = received
        try:
            # RFC 3339 allows 0001-01-01T00:00:00+01:00, which has no UTC form in Python.
            at = p.captured_at.astimezone(UTC).timestamp() + offsets[p.edge_id]
        except OverflowError:
            msg = "captured_at has no UTC equivalent in years 1..9999"
            bad.append(("time", _refusal(i, "captured_at", msg, "datetime_range")))
        if at > received + future_tolerance:
            msg = (
                f"captured_at is {at - received:.3f} s in the future on the server's clock "
                f"(edge clock offset {offsets[p.edge_id]:+.3f} s; tolerance "
                f"{future_tolerance} s)"
            )
            bad.append(("future", _refusal(i, "captured_at", msg, "captured_in_future")))
        if not principal.may_access_cell(p.cell_id):
            msg = f"token {principal.name} may not post for cell {p.cell_id}"
            bad.append(("cell", _refusal(i, "cell_id", msg, "cell_not_allowed")))
        if principal.edge_id is not None and p.edge_id != principal.edge_id:
            msg = f"token {principal.name} posts as edge {principal.edge_id}, not {p.edge_id}"
            bad.append(("edge", _refusal(i, "edge_id", msg, "edge_mismatch")))
        # never after its arrival; a time mapped before 1970 is old all the same
        captured.append(max(0.0, min(at, received)))
    if bad:
        for reason, _ in bad:
            metrics.refused.labels(reason).inc()
        raise RequestValidationError([r for _, r in bad])
    for edge in edges:
        recorded = clocks.offset(edge, sent_at, received)
        if sent_at is not None:
            metrics.edge_offset.labels(edge).set(recorded)
    for p in batch.predictions:
        if p.models is None:
            # accepted (a spooled prediction of an older edge must not be lost) but counted:
            # no provenance is never silently fine
            metrics.unattributed.labels(p.edge_id).inc()
    return captured
