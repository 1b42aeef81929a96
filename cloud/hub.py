"""The published instructions, on the event loop's side: reads, long-polls and SSE streams.

The engine thread hands every change to ``publish`` through ``loop.call_soon_threadsafe``,
before it resolves the futures of the requests that caused it, so a client that got its POST
reply reads the instruction that reply named (or a newer one).
"""

from __future__ import annotations

import asyncio
import logging
import time
from collections.abc import Callable

from cloud.decision import no_data_instruction
from shared.messages import Instruction

__all__ = ["Hub"]

log = logging.getLogger(__name__)


class Hub:
    """The current instruction of every cell and the waiters for a newer one.

    Only touched from the event loop. Events exist only while someone waits on a cell, so
    reads of arbitrary cell ids leave nothing behind.
    """

    def __init__(self, stale_after: float, clock: Callable[[], float] = time.time) -> None:
        self._stale_after = stale_after
        self._clock = clock
        self._current: dict[str, Instruction] = {}
        self._events: dict[str, asyncio.Event] = {}
        self._waiting: dict[str, int] = {}
        self._listeners: list[Callable[[list[Instruction]], None]] = []
        self.waiters = 0
        self.closing = False

    def close(self) -> None:
        """Shutting down: wake every waiter; long-polls answer now, streams end."""
        self.closing = True
        for event in self._events.values():
            event.set()
        self._events.clear()

    def add_listener(self, listener: Callable[[list[Instruction]], None]) -> None:
        """Call ``listener`` (on the event loop, must not block) with every published batch
        of instructions that became current (the dashboard's feed)."""
        self._listeners.append(listener)

    def snapshot(self) -> list[Instruction]:
        """The current instruction of every cell that has one."""
        return list(self._current.values())

    def publish(self, instructions: list[Instruction]) -> None:
        current = []
        for inst in instructions:
            old = self._current.get(inst.cell_id)
            if old is None or inst.seq > old.seq:
                self._current[inst.cell_id] = inst
                current.append(inst)
            event = self._events.pop(inst.cell_id, None)
            if event is not None:
                event.set()
        if current:
            for listener in self._listeners:
                try:
                    listener(current)
                except Exception:  # a viewer's failure must never reach the robots' path
                    log.exception("hub: a listener failed; the instructions were published")

    def get(self, cell_id: str) -> Instruction:
        """The cell's instruction; a cell that never reported gets a stop with seq 0."""
        inst = self._current.get(cell_id)
        if inst is None:
            return no_data_instruction(cell_id, self._clock(), self._stale_after)
        return inst

    async def newer_than(self, cell_id: str, after: int, timeout: float) -> Instruction:
        """The first instruction with seq > ``after``, or the current one after ``timeout``."""
        loop = asyncio.get_running_loop()
        deadline = loop.time() + timeout
        while True:
            inst = self.get(cell_id)
            remaining = deadline - loop.time()
            if inst.seq > after or remaining <= 0 or self.closing:
                return inst
            await self.changed(cell_id, remaining)

    async def changed(self, cell_id: str, timeout: float) -> bool:
        """Wait until the cell's instruction is published again (True) or ``timeout`` (False)."""
        if self.closing:
            return False
        event = self._events.get(cell_id)
        if event is None:
            event = self._events[cell_id] = asyncio.Event()
        self._waiting[cell_id] = self._waiting.get(cell_id, 0) + 1
        self.waiters += 1
        try:
            await asyncio.wait_for(event.wait(), timeout)
            return True
        except TimeoutError:
            return False
        finally:
            self.waiters -= 1
            left = self._waiting[cell_id] - 1
            if left:
                self._waiting[cell_id] = left
            else:
                del self._waiting[cell_id]
                if self._events.get(cell_id) is event and not event.is_set():
                    del self._events[cell_id]
