"""One server-sent-event stream per open dashboard, carrying every cell its viewer may see.

The feed listens to the hub (``Hub.add_listener``): each instruction that becomes current is
turned into a tile summary once (JSON, shared by every stream) and offered to each open
stream whose principal may see the cell. A stream keeps only the newest summary per cell
(a slow browser skips intermediate ones: the newest is what counts, and the memory is
bounded by the cells it may see). A stream that shows one cell (``?cell=``) also queues
every instruction of that cell for the timeline, at most ``focus_limit`` (older ones are
dropped first, counted, and the page is told how many).

Events: ``snapshot`` first (every visible cell, a ``no_data`` stop for cells that never
reported), then ``cells`` (changed tiles), ``focus`` (the shown cell's instructions with the
predictions they rest on), and ``tick`` when nothing changed for a second. Every event
carries the server's ``now`` (epoch seconds) so that the page judges ages on the server's
clock, and marks its own data stale when the stream stops.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
from collections import deque
from collections.abc import AsyncIterator, Awaitable, Callable, Iterable
from typing import Any

from cloud.api.hub import Hub
from cloud.auth import Principal
from cloud.clock import server_now
from shared.messages import Instruction
from shared.vocab import Reason

__all__ = ["Feed", "Subscriber", "summary_of"]

#: Seconds between two events of one stream at most (changes within it are merged).
MIN_INTERVAL = 0.1
#: Seconds of silence after which a stream sends a ``tick``.
TICK = 1.0
#: Milliseconds the browser waits before reconnecting a stream that ended or broke.
RETRY_MS = 1000
_NO_PERCEPTION = (Reason.STALE, Reason.NO_DATA)


def _event(name: str, data: str) -> str:
    # ``data`` is one line of JSON (json.dumps never writes a raw newline).
    return f"event: {name}\ndata: {data}\n\n"


def summary_of(inst: Instruction, perceived_at: float | None) -> dict[str, Any]:
    """A tile's data: the instruction without the prediction ids (the cell view gets them),
    plus ``perceived_at``, the receive time of the cell's freshest perception (None when
    unknown, e.g. stale since a restart). Unknown fields of newer instructions pass through,
    so the page can show them."""
    data = inst.model_dump(mode="json")
    basis = data.get("basis", {})
    basis.pop("prediction_ids", None)
    for camera in basis.get("cameras", {}).values():
        camera.pop("prediction_id", None)
    data["perceived_at"] = perceived_at
    return data


class Subscriber:
    """One open stream: what its principal may see, and what changed since its last event."""

    def __init__(self, principal: Principal, focus: str | None, focus_limit: int) -> None:
        self.principal = principal
        self.focus = focus
        self.dirty: dict[str, str] = {}
        self.rows: deque[Instruction] = deque()
        self._focus_limit = focus_limit
        self.dropped = 0
        self.wake = asyncio.Event()

    def offer(self, inst: Instruction, summary: str) -> bool:
        """Take the change if this stream may see the cell; False when a focus row had to
        be dropped to make room."""
        if not self.principal.may_access_cell(inst.cell_id):
            return True
        self.dirty[inst.cell_id] = summary
        kept = True
        if inst.cell_id == self.focus:
            if len(self.rows) >= self._focus_limit:
                self.rows.popleft()
                self.dropped += 1
                kept = False
            self.rows.append(inst)
        self.wake.set()
        return kept


class Feed:
    """The hub's instructions fanned out to the open dashboard streams (event loop only)."""

    def __init__(
        self,
        hub: Hub,
        stale_after: float,
        configured: Iterable[str] = (),
        *,
        focus_limit: int = 500,
        clock: Callable[[], float] = server_now,
        on_drop: Callable[[], None] = lambda: None,
    ) -> None:
        self._hub = hub
        self._stale_after = stale_after
        self._configured = frozenset(configured)
        self._focus_limit = focus_limit
        self._clock = clock
        self._summaries: dict[str, str] = {}
        self._perceived: dict[str, float] = {}
        self._subscribers: set[Subscriber] = set()
        self._on_drop = on_drop  # a focus row dropped because a stream fell behind
        for inst in hub.snapshot():
            self._summarise(inst)
        hub.add_listener(self._on_publish)

    @property
    def streams(self) -> int:
        return len(self._subscribers)

    def _summarise(self, inst: Instruction) -> str:
        if inst.basis.reason not in _NO_PERCEPTION:
            # valid_until is the freshest perception's receive time + stale_after
            self._perceived[inst.cell_id] = inst.valid_until.timestamp() - self._stale_after
        text = json.dumps(summary_of(inst, self._perceived.get(inst.cell_id)))
        self._summaries[inst.cell_id] = text
        return text

    def _on_publish(self, instructions: list[Instruction]) -> None:
        for inst in instructions:
            text = self._summarise(inst)
            for sub in self._subscribers:
                if not sub.offer(inst, text):
                    self._on_drop()

    def visible(self, principal: Principal) -> list[str]:
        """The cells ``principal`` may see: every cell that reported or is configured, and
        the cells its token names (so a robot sees its cell before it ever reported)."""
        cells = set(self._summaries) | self._configured | set(principal.cells or ())
        return sorted(c for c in cells if principal.may_access_cell(c))

    def summary(self, cell_id: str) -> str:
        """The cell's tile JSON (a ``no_data`` stop for a cell that never reported)."""
        text = self._summaries.get(cell_id)
        if text is None:
            text = json.dumps(summary_of(self._hub.get(cell_id), None))
        return text

    def snapshot(self, principal: Principal) -> str:
        cells = ",".join(self.summary(c) for c in self.visible(principal))
        return f'{{"now":{self._clock()!r},"stale_after":{self._stale_after!r},"cells":[{cells}]}}'

    def subscribe(self, principal: Principal, focus: str | None = None) -> Subscriber:
        sub = Subscriber(principal, focus, self._focus_limit)
        self._subscribers.add(sub)
        return sub

    def unsubscribe(self, sub: Subscriber) -> None:
        self._subscribers.discard(sub)

    async def events(
        self,
        sub: Subscriber,
        resolve: Callable[[list[Instruction]], Awaitable[dict[str, Any]]],
        seconds: float,
    ) -> AsyncIterator[str]:
        """The stream's events, encoded, for ``seconds`` (then it ends; the browser
        reconnects and gets a new snapshot). ``resolve`` turns focus rows into their JSON
        with the predictions they rest on. Unsubscribes when the client goes away."""
        loop = asyncio.get_running_loop()
        end = loop.time() + seconds
        try:
            yield f"retry: {RETRY_MS}\n" + _event("snapshot", self.snapshot(sub.principal))
            while not self._hub.closing:
                remaining = end - loop.time()
                if remaining <= 0:
                    return
                with contextlib.suppress(TimeoutError):
                    await asyncio.wait_for(sub.wake.wait(), min(TICK, remaining))
                sub.wake.clear()
                now = repr(self._clock())
                sent = bool(sub.dirty or sub.rows)
                if sub.dirty:
                    cells, sub.dirty = sub.dirty, {}
                    data = f'{{"now":{now},"cells":[{",".join(cells.values())}]}}'
                    yield _event("cells", data)
                if sub.rows:
                    rows, dropped = list(sub.rows), sub.dropped
                    sub.rows.clear()
                    sub.dropped = 0
                    focus = await resolve(rows)
                    focus.update(now=self._clock(), dropped=dropped)
                    yield _event("focus", json.dumps(focus))
                if not sent:
                    yield _event("tick", f'{{"now":{now}}}')
                await asyncio.sleep(MIN_INTERVAL)
        finally:
            self.unsubscribe(sub)
