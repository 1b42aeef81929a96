"""OpenAPI descriptions of the error responses the routes share."""

from __future__ import annotations

from typing import Any

from cloud.schemas import ErrorBody

__all__ = ["errors"]

_TEXT = {
    401: "Missing or unknown bearer token.",
    403: "The token's role or cells do not allow this.",
    413: "Body larger than the limit, or more than 1000 predictions.",
    503: "The decision engine is overloaded or the database failed; retry later.",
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
