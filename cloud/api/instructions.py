"""A cell's instruction: plain read, long-poll, and server-sent events.

Every plain or long-poll answer carries ``Hrc-Valid-For: <seconds>``: how long the
instruction stays valid from the moment it was sent (``valid_until`` minus the server's now,
both on its monotonic clock; never negative, never more than ``stale_after``:
``Hub.valid_for``), so a robot can keep the deadline on its own monotonic clock whatever its
wall clock, or the server's, says (``shared.robot_client``). Long-polls and streams take one of
``max_waiters`` slots (503 when none is free), at most ``max_waiters_per_token`` of them
per token (429 beyond, with ``Retry-After``).
"""

from __future__ import annotations

import asyncio
from collections.abc import AsyncIterable, AsyncIterator, Iterator
from contextlib import contextmanager
from typing import Annotated

from fastapi import APIRouter, Depends, Header, Query, Response
from fastapi.sse import EventSourceResponse, ServerSentEvent

from cloud.api.common import errors
from cloud.api.deps import AuthFirstRoute, CellId, CellReaderDep, Services, ServicesDep
from cloud.api.hub import Hub
from cloud.auth import Principal
from shared.messages import VALID_FOR_HEADER, Instruction

router = APIRouter(tags=["instructions"], route_class=AuthFirstRoute)

_SEQ_MAX = 2**63 - 1
After = Annotated[
    int | None,
    Query(ge=0, le=_SEQ_MAX, description="Answer once the cell's seq exceeds this."),
]


def _valid_for(inst: Instruction, hub: Hub, response: Response) -> Instruction:
    response.headers[VALID_FOR_HEADER] = f"{hub.valid_for(inst):.3f}"
    return inst


@contextmanager
def _waiting(services: Services, principal: Principal) -> Iterator[None]:
    """One of the token's slots (429 beyond ``max_waiters_per_token``) and one of the hub's
    (503 when none is free), held for the block."""
    slots = services.token_slots
    if slots is not None:
        slots.admit(principal, services)
    try:
        services.hub.admit()
        try:
            yield
        finally:
            services.hub.release()
    finally:
        if slots is not None:
            slots.release(principal)


async def _slot(services: ServicesDep, principal: CellReaderDep) -> AsyncIterator[None]:
    """The slots of ``_waiting`` for the request's whole life."""
    with _waiting(services, principal):
        yield


@router.get(
    "/cells/{cell_id}/instruction",
    responses=errors(401, 403, 429, 503),
    summary="The cell's current instruction; with after and wait, a long-poll",
)
async def get_instruction(
    cell_id: CellId,
    principal: CellReaderDep,
    services: ServicesDep,
    response: Response,
    after: After = None,
    wait: Annotated[float, Query(ge=0, le=30, description="Seconds to wait for seq > after.")] = 0,
) -> Instruction:
    """Without ``after`` (or with ``wait=0``) the current instruction at once. With both, it
    answers as soon as the cell's seq exceeds ``after``, else with the current one when
    ``wait`` runs out. A cell that never reported reads as a stop with reason ``no_data``
    and seq 0; one another engine owns as a stop with reason ``not_owner`` and seq 0. A
    robot must stop when ``valid_until`` passes without a newer instruction; the
    ``Hrc-Valid-For`` header says how many seconds that is from now."""
    if after is None or wait <= 0:
        return _valid_for(services.hub.get(cell_id), services.hub, response)
    with _waiting(services, principal):
        wait = min(wait, services.settings.long_poll_max)
        inst = await services.hub.newer_than(cell_id, after, wait)
        return _valid_for(inst, services.hub, response)


@router.get(
    "/cells/{cell_id}/instructions/stream",
    response_class=EventSourceResponse,
    responses=errors(401, 403, 429, 503, json_ref=True),
    summary="The cell's instructions as server-sent events (event: instruction, id: seq)",
)
async def stream_instructions(
    cell_id: CellId,
    _: CellReaderDep,
    services: ServicesDep,
    _waiting: Annotated[None, Depends(_slot)],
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
        if inst.seq != last:
            # (a seq below the client's: the server's history was reset, or this engine no
            # longer owns the cell and answers with a not_owner stop (seq 0): send it)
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
