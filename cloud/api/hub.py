"""The published instructions, on the event loop's side: reads, long-polls and SSE streams.

The engine thread hands every change to ``publish`` through ``loop.call_soon_threadsafe``,
before it resolves the futures of the requests that caused it, so a client that got its POST
reply reads the instruction that reply named (or a newer one). A ``not_owner`` stop marks a
cell another engine owns: it is then read as a fresh ``not_owner`` stop (seq 0) until this
engine publishes the cell again, or another replica's instruction for it arrives
(``publish_foreign``, from ``cloud.replicas.relay``): that one is shown until its ``valid_until``
(at most ``stale_after`` from its arrival: another process's clock is not ours), and after
it, with nothing newer heard, a ``not_owner`` stop again. Per cell the highest
seq wins, whoever issued it, so a robot sees seq only grow on any replica. At most
``max_waiters`` long-polls and streams wait at once. Times are on the server's monotonic
clock (``cloud.clock.server_now``), which a step of the wall clock does not move.
"""

from __future__ import annotations

import asyncio
import logging
from collections.abc import Callable

from cloud.clock import server_now
from cloud.decide.decision import no_data_instruction, not_owner_instruction
from cloud.errors import OverloadedError
from shared.messages import Instruction
from shared.vocab import Reason

__all__ = ["Hub"]

log = logging.getLogger(__name__)


class Hub:
    """The current instruction of every cell and the waiters for a newer one.

    Only touched from the event loop. Events exist only while someone waits on a cell, so
    reads of arbitrary cell ids leave nothing behind.
    """

    def __init__(
        self,
        stale_after: float,
        clock: Callable[[], float] = server_now,
        max_waiters: int = 1000,
    ) -> None:
        self._stale_after = stale_after
        self._clock = clock
        self._current: dict[str, Instruction] = {}
        self._not_owned: set[str] = set()
        self._foreign: set[str] = set()  # cells whose current instruction another replica issued
        self._expiry: dict[str, asyncio.TimerHandle] = {}  # wakes waiters at a foreign deadline
        self._until: dict[str, float] = {}  # a foreign instruction's deadline, on our clock
        self._events: dict[str, asyncio.Event] = {}
        self._waiting: dict[str, int] = {}
        self._listeners: list[Callable[[list[Instruction]], None]] = []
        self.max_waiters = max_waiters
        self.waiters = 0  # callers inside ``changed``
        self.slots = 0  # long-polls and streams admitted (``admit``)
        self.closing = False

    def close(self) -> None:
        """Shutting down: wake every waiter; long-polls answer now, streams end."""
        self.closing = True
        for event in self._events.values():
            event.set()
        self._events.clear()
        for handle in self._expiry.values():
            handle.cancel()
        self._expiry.clear()

    def add_listener(self, listener: Callable[[list[Instruction]], None]) -> None:
        """Call ``listener`` (on the event loop, must not block) with every published batch
        of instructions that became current (the dashboard's feed)."""
        self._listeners.append(listener)

    def snapshot(self) -> list[Instruction]:
        """The current instruction of every cell that has one."""
        return list(self._current.values())

    def publish(self, instructions: list[Instruction]) -> None:
        """This engine's instructions (a ``not_owner`` stop: it does not own the cell)."""
        current = []
        for inst in instructions:
            cell = inst.cell_id
            old = self._current.get(cell)
            if inst.basis.reason is Reason.NOT_OWNER:
                self._not_owned.add(cell)
                if cell not in self._foreign:
                    self._current.pop(cell, None)
                current.append(inst)
            elif old is None or inst.seq > old.seq:
                self._not_owned.discard(cell)
                self._take(inst, foreign=False)
                current.append(inst)
            self._wake(cell)
        self._tell(current)

    def publish_foreign(self, instructions: list[Instruction]) -> None:
        """Other replicas' instructions: each becomes current if its seq is the cell's highest
        (a late or repeated one changes nothing)."""
        current = []
        for inst in instructions:
            old = self._current.get(inst.cell_id)
            if old is None or inst.seq > old.seq:
                self._take(inst, foreign=True)
                current.append(inst)
                self._wake(inst.cell_id)
        self._tell(current)

    def _take(self, inst: Instruction, foreign: bool) -> None:
        cell = inst.cell_id
        self._current[cell] = inst
        handle = self._expiry.pop(cell, None)
        if handle is not None:
            handle.cancel()
        if not foreign:
            self._foreign.discard(cell)
            return
        self._foreign.add(cell)
        now = self._clock()
        until = self._until[cell] = min(inst.valid_until.timestamp(), now + self._stale_after)
        # Streams and long-polls re-read the cell when its deadline passes unrenewed.
        delay = max(0.0, until - now)
        self._expiry[cell] = asyncio.get_running_loop().call_later(delay, self._expired, cell)

    def _expired(self, cell: str) -> None:
        self._expiry.pop(cell, None)
        self._wake(cell)

    def _wake(self, cell: str) -> None:
        event = self._events.pop(cell, None)
        if event is not None:
            event.set()

    def _tell(self, current: list[Instruction]) -> None:
        if current:
            for listener in self._listeners:
                try:
                    listener(current)
                except Exception:  # a viewer's failure must never reach the robots' path
                    log.exception("hub: a listener failed; the instructions were published")

    def get(self, cell_id: str) -> Instruction:
        """The cell's instruction; a cell that never reported gets a stop with seq 0, one
        another engine owns its owner's instruction until that expires (then, or when none
        was heard, a ``not_owner`` stop with seq 0)."""
        inst = self._current.get(cell_id)
        if cell_id in self._foreign:
            inst = self._current[cell_id]  # a foreign cell always has one (_take adds both)
            if self._until[cell_id] > self._clock():
                return inst
            return not_owner_instruction(cell_id, self._clock(), self._stale_after)
        if cell_id in self._not_owned:
            return not_owner_instruction(cell_id, self._clock(), self._stale_after)
        if inst is None:
            return no_data_instruction(cell_id, self._clock(), self._stale_after)
        return inst

    def valid_for(self, inst: Instruction) -> float:
        """Seconds from now that ``inst`` (from ``get`` or ``newer_than``) stays valid: to its
        ``valid_until`` (for another replica's, the earlier deadline set when it arrived),
        never more than ``stale_after``, never negative (the ``Hrc-Valid-For`` header)."""
        until = inst.valid_until.timestamp()
        if inst.cell_id in self._foreign and self._current.get(inst.cell_id) is inst:
            until = min(until, self._until[inst.cell_id])
        return max(0.0, min(self._stale_after, until - self._clock()))

    def admit(self) -> None:
        """Take a slot for a long-poll or stream (``release`` gives it back); raises
        ``OverloadedError`` (503) when all ``max_waiters`` are taken."""
        if self.slots >= self.max_waiters:
            raise OverloadedError(
                f"too many long-polls and streams ({self.slots}, limit {self.max_waiters}); "
                "retry later"
            )
        self.slots += 1

    def release(self) -> None:
        self.slots -= 1

    async def newer_than(self, cell_id: str, after: int, timeout: float) -> Instruction:
        """The first instruction with seq > ``after``, or the current one after ``timeout``;
        also the ``not_owner`` stop the cell falls back to when the other replica's
        instruction it showed expires unrenewed (its owner is gone: the robot must hear it)."""
        loop = asyncio.get_running_loop()
        deadline = loop.time() + timeout
        shown = self.get(cell_id).seq
        while True:
            inst = self.get(cell_id)
            remaining = deadline - loop.time()
            if inst.seq > after or remaining <= 0 or self.closing or (shown and not inst.seq):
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
