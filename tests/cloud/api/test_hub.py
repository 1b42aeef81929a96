"""The hub's listeners (the dashboard's feed) see every instruction that became current and
can never break publishing for the robots; other replicas' instructions are shown until they
expire, and never over a newer one."""

from __future__ import annotations

import asyncio
import time
from datetime import UTC, datetime, timedelta

from cloud.api.hub import Hub
from cloud.clock import ServerClock
from cloud.decide.decision import not_owner_instruction
from shared.messages import Instruction
from shared.vocab import Reason
from tests.cloud.test_store import _instruction


def test_listeners_get_what_became_current_and_a_failing_one_changes_nothing():
    async def scenario() -> None:
        hub = Hub(stale_after=2.0)
        seen: list[list[int]] = []

        def broken(_):
            raise RuntimeError("a dashboard bug")

        hub.add_listener(broken)
        hub.add_listener(lambda batch: seen.append([i.seq for i in batch]))
        waiter = asyncio.create_task(hub.newer_than("cell-1", 0, timeout=5))
        await asyncio.sleep(0)
        hub.publish([_instruction("cell-1", 2)])
        hub.publish([_instruction("cell-1", 1)])  # older: not current, not passed on
        assert (await waiter).seq == 2  # the long-poll was answered despite the bug
        assert seen == [[2]]
        assert [i.seq for i in hub.snapshot()] == [2]

    asyncio.run(scenario())


def _foreign(cell: str, seq: int, valid_for: float) -> Instruction:
    now = datetime.now(UTC)
    return _instruction(cell, seq).model_copy(
        update={"issued_at": now, "valid_until": now + timedelta(seconds=valid_for)}
    )


def test_another_replicas_instruction_is_shown_until_it_expires_then_a_not_owner_stop():
    async def scenario() -> None:
        hub = Hub(stale_after=2.0)
        hub.publish([not_owner_instruction("cell-1", time.time(), 2.0)])  # owned elsewhere
        heard = _foreign("cell-1", 5, valid_for=0.3)
        hub.publish_foreign([heard])
        assert hub.get("cell-1") == heard
        hub.publish_foreign([_foreign("cell-1", 4, valid_for=10)])  # late: changes nothing
        assert hub.get("cell-1") == heard
        # a robot waiting for news hears the stop when the owner's instruction runs out
        # (its owner is gone), long before its own wait ends
        after = await asyncio.wait_for(hub.newer_than("cell-1", 5, timeout=30), 10)
        assert after.seq == 0 and after.basis.reason is Reason.NOT_OWNER
        hub.close()

    asyncio.run(scenario())


def test_this_replicas_own_instruction_replaces_another_ones_when_it_takes_the_cell_over():
    async def scenario() -> None:
        hub = Hub(stale_after=2.0)
        hub.publish_foreign([_foreign("cell-1", 5, valid_for=10)])
        taken = _foreign("cell-1", (1 << 32) + 1, valid_for=0.05)  # the next owner epoch
        hub.publish([taken])
        await asyncio.sleep(0.1)
        assert hub.get("cell-1") == taken  # its own: shown as it is, no foreign expiry
        hub.close()

    asyncio.run(scenario())


def test_another_replicas_instruction_lasts_at_most_stale_after_on_this_clock():
    async def scenario() -> None:
        shift = [0.0]
        hub = Hub(stale_after=0.3, clock=ServerClock(wall=lambda: time.time() + shift[0]))
        hub.publish([not_owner_instruction("cell-1", hub._clock(), 0.3)])
        # another process's clock 30 s ahead (or stepped): its deadline is not ours
        heard = _foreign("cell-1", 5, valid_for=30)
        hub.publish_foreign([heard])
        shift[0] = -10.0  # and this process's wall clock steps back
        assert 0 < hub.valid_for(hub.get("cell-1")) <= 0.3
        after = await asyncio.wait_for(hub.newer_than("cell-1", 5, timeout=30), 5)
        assert after.seq == 0 and after.basis.reason is Reason.NOT_OWNER
        hub.close()

    asyncio.run(scenario())


def test_the_validity_sent_never_exceeds_stale_after_or_the_instructions_own_deadline():
    async def scenario() -> None:
        hub = Hub(stale_after=2.0)
        long = _foreign("cell-1", 7, valid_for=60)  # a span longer than stale_after
        hub.publish([long])
        assert 1.9 < hub.valid_for(hub.get("cell-1")) <= 2.0
        short = _foreign("cell-1", 8, valid_for=0.5)
        hub.publish([short])
        assert 0 < hub.valid_for(hub.get("cell-1")) <= 0.5
        gone = _foreign("cell-1", 9, valid_for=-1)
        hub.publish([gone])
        assert hub.valid_for(hub.get("cell-1")) == 0.0
        hub.close()

    asyncio.run(scenario())
