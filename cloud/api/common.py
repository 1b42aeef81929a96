"""What the routes share: OpenAPI descriptions of the error responses, and waiting for the
engine with a deadline."""

from __future__ import annotations

import asyncio
from concurrent.futures import Future
from typing import Any

from cloud.api.deps import Services
from cloud.api.schemas import ErrorBody
from cloud.errors import OverloadedError

__all__ = ["engine_answer", "errors"]


async def engine_answer(services: Services, future: Future) -> Any:
    """The engine's answer, or ``OverloadedError`` (503, retry) when it does not come within
    ``ingest_timeout``: no request waits on a stuck database. A job the engine had not
    begun is cancelled; one it had may still complete (a retry is then a duplicate)."""
    timeout = services.settings.ingest_timeout
    try:
        return await asyncio.wait_for(asyncio.wrap_future(future), timeout)
    except TimeoutError:
        services.metrics.ingest_timeouts.inc()
        raise OverloadedError(
            f"not committed within {timeout} s (the database is slow or locked); retry"
        ) from None


_TEXT = {
    401: "Missing or unknown bearer token.",
    403: "The token's role or cells do not allow this.",
    409: "The request contradicts the cell's state (e.g. nothing to acknowledge).",
    413: "Body larger than the limit, or more than 1000 predictions.",
    429: "The token holds its most long-polls and streams at once; retry after Retry-After.",
    503: "The engine is overloaded, did not commit in time, does not own the cell, or the "
    "database failed; retry later.",
}


def errors(*codes: int, json_ref: bool = False) -> dict[int | str, dict[str, Any]]:
    """Error responses (JSON ``{"detail": ...}``). ``json_ref`` for routes whose own media
    type is not JSON (SSE): there FastAPI would file a ``model`` under that media type."""
    if json_ref:
        schema = {"$ref": "#/components/schemas/ErrorBody"}  # defined by the other routes
        return {
            c: {"description": _TEXT[c], "content": {"application/json": {"schema": schema}}}
            for c in codes
        }
    return {c: {"model": ErrorBody, "description": _TEXT[c]} for c in codes}
