"""The hub's listeners (the dashboard's feed) see every instruction that became current and
can never break publishing for the robots."""

from __future__ import annotations

import asyncio

from cloud.hub import Hub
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
