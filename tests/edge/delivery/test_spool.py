"""The disk spool: order, persistence across reopen, bounds with drop-oldest, parking, lock."""

from __future__ import annotations

import pytest

from edge.delivery.spool import Spool
from edge.errors import ConfigError


def _items(n: int, start: int = 0, size: int = 10) -> list[tuple[str, bytes]]:
    return [(f"p{i}", b"x" * size) for i in range(start, start + n)]


def test_items_come_back_oldest_first_and_leave_when_removed(tmp_path):
    spool = Spool(tmp_path)
    spool.append(_items(5))
    got = spool.peek(3)
    assert [i.id for i in got] == ["p0", "p1", "p2"]
    spool.remove([i.seq for i in got])
    assert [i.id for i in spool.peek(10)] == ["p3", "p4"]
    assert spool.depth == 2
    spool.close()


def test_waiting_items_survive_a_reopen_and_the_boot_counter_increases(tmp_path):
    first = Spool(tmp_path)
    first.append(_items(4))
    boot = first.boot
    first.close()
    second = Spool(tmp_path)
    assert second.boot == boot + 1
    assert second.depth == 4
    assert [i.id for i in second.peek(10)] == ["p0", "p1", "p2", "p3"]
    second.close()


def test_a_full_spool_drops_the_oldest_and_counts_them(tmp_path):
    spool = Spool(tmp_path, max_items=5)
    assert spool.append(_items(3)) == 0
    assert spool.append(_items(5, start=3)) == 3
    assert spool.dropped == 3
    assert [i.id for i in spool.peek(10)] == ["p3", "p4", "p5", "p6", "p7"]
    spool.close()


def test_the_byte_bound_also_drops_the_oldest(tmp_path):
    spool = Spool(tmp_path, max_bytes=1024)
    spool.append(_items(10, size=300))
    assert spool.nbytes <= 1024
    assert [i.id for i in spool.peek(10)] == ["p7", "p8", "p9"]
    assert spool.dropped == 7
    spool.close()


def test_an_id_already_waiting_is_not_stored_twice(tmp_path):
    spool = Spool(tmp_path)
    spool.append(_items(2))
    spool.append(_items(3))
    assert [i.id for i in spool.peek(10)] == ["p0", "p1", "p2"]
    spool.close()


def test_parked_items_leave_the_queue_and_are_kept_with_their_reason(tmp_path):
    spool = Spool(tmp_path, parked_max_items=2)
    spool.append(_items(4))
    for item in spool.peek(3):
        spool.park(item, 422, f"bad {item.id}")
    assert [i.id for i in spool.peek(10)] == ["p3"]
    assert spool.parked() == [("p2", 422, "bad p2"), ("p1", 422, "bad p1")]
    assert spool.parked_dropped == 1
    spool.close()


def test_a_second_process_cannot_open_the_same_spool(tmp_path):
    spool = Spool(tmp_path)
    with pytest.raises(ConfigError, match="locked by another edge"):
        Spool(tmp_path)
    spool.close()
    Spool(tmp_path).close()


def test_a_corrupt_spool_at_start_is_moved_aside_and_a_new_one_opened(tmp_path):
    spool = Spool(tmp_path)
    spool.append(_items(3))
    spool.close()
    path = tmp_path / "spool.sqlite3"
    for suffix in ("-wal", "-shm"):
        (tmp_path / f"spool.sqlite3{suffix}").unlink(missing_ok=True)
    path.write_bytes(b"this is not a database, a power cut wrote this page" * 100)
    reopened = Spool(tmp_path)
    assert reopened.recovered is not None and "moved aside" in reopened.recovered
    assert reopened.depth == 0
    aside = list(tmp_path.glob("spool.sqlite3.corrupt-*"))
    assert len(aside) == 1 and aside[0].read_bytes().startswith(b"this is not a database")
    reopened.append(_items(2))
    assert [i.id for i in reopened.peek(5)] == [pid for pid, _ in _items(2)]
    reopened.close()


def test_a_healthy_spool_is_not_reported_as_recovered(tmp_path):
    Spool(tmp_path).close()
    spool = Spool(tmp_path)
    assert spool.recovered is None
    assert not list(tmp_path.glob("*.corrupt-*"))
    spool.close()
