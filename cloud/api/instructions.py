"""A cell's instruction: plain read, long-poll, and server-sent events."""

from __future__ import annotations

import asyncio
from collections.abc import AsyncIterable
from typing import Annotated

from fastapi import APIRouter, Header, Query
from fastapi.sse import EventSourceResponse, ServerSentEvent

from cloud.api.common import errors
from cloud.deps import AuthFirstRoute, CellId, CellReaderDep, ServicesDep
from shared.messages import Instruction

router = APIRouter(tags=["instructions"], route_class=AuthFirstRoute)

_SEQ_MAX = 2**63 - 1
After = Annotated[
    int | None,
    Query(ge=0, le=_SEQ_MAX, description="Answer once the cell's seq exceeds this."),
]


@router.get(
    "/cells/{cell_id}/instruction",
    responses=errors(401, 403),
    summary="The cell's current instruction; with after and wait, a long-poll",
)
async def get_instruction(
    cell_id: CellId,
    _: CellReaderDep,
    services: ServicesDep,
    after: After = None,
    wait: Annotated[float, Query(ge=0, le=30, description="Seconds to wait for seq > after.")] = 0,
) -> Instruction:
    """Without ``after`` (or with ``wait=0``) the current instruction at once. With both, it
    answers as soon as the cell's seq exceeds ``after``, else with the current one when
    ``wait`` runs out. A cell that never reported reads as a stop with reason ``no_data``
    and seq 0. A robot must stop when ``valid_until`` passes without a newer instruction."""
    if after is None or wait <= 0:
        return services.hub.get(cell_id)
    return await services.hub.newer_than(cell_id, after, min(wait, services.settings.long_poll_max))


@router.get(
    "/cells/{cell_id}/instructions/stream",
    response_class=EventSourceResponse,
    responses=errors(401, 403, json_ref=True),
    summary="The cell's instructions as server-sent events (event: instruction, id: seq)",
)
async def stream_instructions(
    cell_id: CellId,
    _: CellReaderDep,
    services: ServicesDep,
    after: After = None,
    last_event_id: Annotated[str | None, Header(max_length=32)] = None,
) -> AsyncIterable[ServerSentEvent]:
    """The current instruction first (unless its seq is not above ``after`` or the
    ``Last-Event-ID`` header), then every newer one; intermediate ones a slow reader missed
    are skipped (the newest is what counts). The stream ends after the configured
    ``stream_max_seconds``; reconnect with ``Last-Event-ID``."""
    hub = services.hub
    last = after if after is not None else _seq_or_none(last_event_id)
    last = -1 if last is None else last
    loop = asyncio.get_running_loop()
    end = loop.time() + services.settings.stream_max_seconds
    while True:
        inst = hub.get(cell_id)
        if inst.seq > last or (inst.seq < last and inst.seq > 0):
            # (a seq below the client's means the server's history was reset: resend)
            last = inst.seq
            yield ServerSentEvent(data=inst, event="instruction", id=str(inst.seq))
        remaining = end - loop.time()
        if remaining <= 0 or hub.closing:
            return
        await hub.changed(cell_id, remaining)


def _seq_or_none(value: str | None) -> int | None:
    if value is None or not value.strip().isdigit():
        return None
    return min(int(value.strip()), _SEQ_MAX)
