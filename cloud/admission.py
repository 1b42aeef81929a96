"""What a ``POST /v1/predictions`` batch must pass before the engine sees it.

Each refusal names one prediction (``["body", "predictions", i, field]``) and the batch is
answered 422 as a whole, with nothing stored: the edge's uplink splits a refused batch until
the bad predictions are alone, parks those and delivers the rest. Never a 403 for a batch,
which an edge would retry forever.
"""

from __future__ import annotations

from datetime import UTC
from typing import Any

from cloud.auth import Principal
from shared.messages import PredictionBatch

__all__ = ["refusals"]


def _refusal(i: int, field: str, msg: str, kind: str) -> dict[str, Any]:
    return {"loc": ("body", "predictions", i, field), "msg": msg, "type": kind}


def refusals(batch: PredictionBatch, principal: Principal) -> list[dict[str, Any]]:
    """The predictions ``principal`` may not post, or that have no UTC time (empty: fine)."""
    bad = []
    for i, p in enumerate(batch.predictions):
        try:
            # RFC 3339 allows 0001-01-01T00:00:00+01:00, which has no UTC form in Python.
            p.captured_at.astimezone(UTC)
        except OverflowError:
            msg = "captured_at has no UTC equivalent in years 1..9999"
            bad.append(_refusal(i, "captured_at", msg, "datetime_range"))
        if not principal.may_access_cell(p.cell_id):
            msg = f"token {principal.name} may not post for cell {p.cell_id}"
            bad.append(_refusal(i, "cell_id", msg, "cell_not_allowed"))
        if principal.edge_id is not None and p.edge_id != principal.edge_id:
            msg = f"token {principal.name} posts as edge {principal.edge_id}, not {p.edge_id}"
            bad.append(_refusal(i, "edge_id", msg, "edge_mismatch"))
    return bad
