"""The incident recorder fed scripted messages on a test clock: the ring buffer's bounds, the
file around a danger or stop, overlapping triggers, persistent stops, drops, the replay."""

from __future__ import annotations

import json
import threading
import time

import jsonschema
import pytest

from edge.incidents.recorder import Entry, IncidentRecorder, RingBuffer
from edge.incidents.store import list_incidents
from edge.sources.mcap_replay import RecordingReplay
from edge.twin.recording import RecordingReader
from tests.edge.incidents.helpers import T0, Clock, guard, instruction, recorder, run


def entry(t: float, size: int = 100, cell: str = "cell-1") -> Entry:
    return Entry(t, cell, "guard", b"x" * size)


# --- the ring buffer ------------------------------------------------------------------------
def test_the_ring_keeps_the_last_seconds_only():
    ring = RingBuffer(max_bytes=10_000, max_seconds=2.0)
    for i in range(50):  # 5 s at 10 Hz
        ring.append(entry(T0 + i * 0.1))
    kept = ring.since("cell-1", 0.0)
    assert kept[-1].t - kept[0].t <= 2.0 + 1e-9
    assert kept[0].t >= T0 + 4.9 - 2.0 - 1e-9
    assert ring.expired == 50 - len(kept) and ring.dropped == 0
    assert ring.nbytes == 100 * len(kept)


def test_the_ring_keeps_at_most_its_bytes_and_counts_what_it_drops_early():
    ring = RingBuffer(max_bytes=1_000, max_seconds=60.0)
    for i in range(25):
        ring.append(entry(T0 + i * 0.1))
        assert ring.nbytes <= 1_000
    kept = ring.since("cell-1", 0.0)
    assert len(kept) == 10 and kept[0].t == pytest.approx(T0 + 1.5)  # the newest, oldest out
    assert ring.dropped == 15 and ring.expired == 0  # all inside the seconds bound: drops
    assert ring.append(entry(T0 + 3.0, size=1_001)) == 1  # larger than the bound alone
    assert ring.dropped == 16 and len(ring) == 10


def test_the_ring_refuses_bounds_that_keep_nothing():
    with pytest.raises(ValueError, match="bounds"):
        RingBuffer(max_bytes=0, max_seconds=1.0)


# --- incidents -------------------------------------------------------------------------------
def files(rec: IncidentRecorder):
    infos, problems = list_incidents(rec.config.directory)
    assert problems == []
    return infos


def test_a_scripted_danger_writes_the_seconds_before_and_after_once_after_has_passed(tmp_path):
    clock = Clock()
    rec = recorder(tmp_path, clock)
    run(rec, clock, 10.0)
    run(rec, clock, 1.0, "danger")
    last_danger = clock.t
    run(rec, clock, 1.5)  # < after_s past the last danger: still open
    assert files(rec) == [] and rec.snapshot()["open"] == ["cell-1"]
    run(rec, clock, 1.0)
    (info,) = files(rec)
    assert info.cell == "cell-1" and info.trigger == "guard" and info.reason == "separation"
    assert info.trigger_at == pytest.approx(T0 + 10.1)
    assert info.start == pytest.approx(info.trigger_at - 3.0, abs=0.11)
    assert info.end == pytest.approx(last_danger + 2.0, abs=0.11) and not info.truncated
    with RecordingReader(info.path) as reader:
        records = list(reader.records())
        schemas = dict(reader.schemas)
    guards = [json.loads(r.data) for r in records if r.topic == "hrc/cell-1/guard"]
    levels = [g["level"] for g in guards]
    first = levels.index("danger")
    assert 29 <= first <= 30  # 3 s before at 10 Hz
    assert levels[first : first + 10] == ["danger"] * 10
    assert set(levels[first + 10 :]) == {"safe"} and 20 <= len(levels[first + 10 :]) <= 21
    assert all(info.start - 1e-6 <= r.t <= info.end + 1e-6 for r in records)
    # every reply carries the same instruction (seq 1): kept once, when first seen (T0 + 0.5,
    # long before this window), so the file has none
    assert {r.topic for r in records} == {"hrc/cell-1/guard", "hrc/cell-1/edge/edge-1/prediction"}
    assert schemas == {
        "hrc/cell-1/guard": ("hrc.Guard", "jsonschema"),
        "hrc/cell-1/edge/edge-1/prediction": ("hrc.Prediction", "jsonschema"),
    }
    assert (
        rec.metrics.registry.get_sample_value(
            "hrc_edge_incidents_written_total", {"trigger": "guard"}
        )
        == 1
    )


def test_every_recorded_message_matches_its_channels_json_schema(tmp_path):
    """What Foxglove reads: JSON messages, each channel with a JSON Schema they satisfy."""
    clock = Clock()
    rec = recorder(tmp_path, clock, before_s=2.0, after_s=1.0)
    run(rec, clock, 1.0)
    rec.instructions([instruction(clock.t, 7, stop=True)])  # a stop from the cloud
    run(rec, clock, 0.5, "danger")
    run(rec, clock, 2.0)
    (info,) = files(rec)
    assert info.trigger == "instruction" and info.reason == "danger stop"
    with RecordingReader(info.path) as reader:
        channels = reader._reader.get_summary()
        by_topic = {c.topic: channels.schemas[c.schema_id] for c in channels.channels.values()}
        assert {c.message_encoding for c in channels.channels.values()} == {"json"}
        counts = dict.fromkeys(by_topic, 0)
        for schema in by_topic.values():  # self-contained: no references to resolve
            assert "$ref" not in schema.data.decode() and "$defs" not in schema.data.decode()
        for record in reader.records():
            schema = json.loads(by_topic[record.topic].data)
            jsonschema.validate(json.loads(record.data), schema)
            counts[record.topic] += 1
    assert all(counts.values()) and len(counts) == 3


def test_overlapping_triggers_extend_one_incident_and_a_later_one_is_its_own(tmp_path):
    clock = Clock()
    rec = recorder(tmp_path, clock)
    run(rec, clock, 4.0)
    run(rec, clock, 0.5, "danger")
    run(rec, clock, 1.0)  # < after_s: the next danger is the same incident
    run(rec, clock, 0.5, "danger")
    run(rec, clock, 3.0)
    (first,) = files(rec)
    assert first.end == pytest.approx(T0 + 6.0 + 2.0, abs=0.11)
    run(rec, clock, 0.5, "danger")
    run(rec, clock, 3.0)
    infos = files(rec)
    assert len(infos) == 2 and infos[1].trigger_at == pytest.approx(T0 + 9.1)


def test_a_stop_that_persists_ends_its_file_at_max_and_opens_no_new_one(tmp_path):
    clock = Clock()
    rec = recorder(tmp_path, clock, max_s=4.0)
    run(rec, clock, 1.0)
    run(rec, clock, 10.0, "danger")
    (info,) = files(rec)
    assert info.truncated and info.end <= info.trigger_at + 4.0 + 0.11
    run(rec, clock, 3.0)
    run(rec, clock, 0.5, "danger")  # left the stop, then entered it again: a new one
    run(rec, clock, 3.0)
    assert len(files(rec)) == 2


def test_incidents_of_two_cells_are_two_files_with_their_own_messages(tmp_path):
    clock = Clock()
    rec = recorder(tmp_path, clock, after_s=1.0)
    for _ in range(20):
        clock.t += 0.1
        rec.guard("cell-1", guard(clock.t, "safe"))
        rec.guard("cell-2", guard(clock.t, "danger", 0.0, cell="cell-2"))
        rec.step()
    clock.t += 1.5
    rec.step()
    (info,) = files(rec)
    assert info.cell == "cell-2"
    with RecordingReader(info.path) as reader:
        assert {r.topic for r in reader.records()} == {"hrc/cell-2/guard"}


def test_the_producers_never_block_a_full_queue_drops_and_counts(tmp_path):
    clock = Clock()
    rec = recorder(tmp_path, clock, queue=10)
    started = time.perf_counter()
    for i in range(15):  # no recorder thread takes them
        rec.guard("cell-1", guard(T0 + i))
    assert time.perf_counter() - started < 0.5
    assert rec.stats.queue_dropped == 5
    assert (
        rec.metrics.registry.get_sample_value(
            "hrc_edge_incidents_dropped_total", {"reason": "queue"}
        )
        == 5
    )
    rec.step()
    assert len(rec.ring) == 10


def test_undecodable_messages_are_counted_and_dropped(tmp_path):
    clock = Clock()
    rec = recorder(tmp_path, clock)
    rec.guard("cell-1", b"{not json")
    rec.instructions(
        [{"cell_id": "cell-1"}, "nonsense", {"cell_id": "a b", "seq": 1, "command": {}}]
    )
    rec.step()
    assert rec.stats.bad == 4 and len(rec.ring) == 0


def test_stopping_writes_an_open_incident_truncated(tmp_path):
    clock = Clock()
    rec = recorder(tmp_path, clock)
    rec.start()
    try:
        for i in range(5):
            rec.guard("cell-1", guard(T0 + i * 0.1, "danger", 0.0))
        deadline = time.monotonic() + 5
        while rec.snapshot()["open"] != ["cell-1"] and time.monotonic() < deadline:
            time.sleep(0.01)
    finally:
        rec.stop()
    assert not rec.alive()
    (info,) = files(rec)
    assert info.truncated and info.trigger == "guard"


def test_a_directory_it_cannot_write_is_counted_and_recording_goes_on(tmp_path):
    clock = Clock()
    rec = recorder(tmp_path, clock, after_s=0.5)
    rec.config.directory.parent.mkdir(exist_ok=True)
    rec.config.directory.write_text("a file where the directory should be")
    run(rec, clock, 0.5, "danger")
    run(rec, clock, 1.0)
    assert rec.stats.write_errors == 1 and rec.stats.written == 0
    assert list(tmp_path.glob("**/*.part")) == []


def test_the_file_opens_as_a_replay_that_publishes_none_of_the_recorded_outputs(tmp_path):
    clock = Clock()
    rec = recorder(tmp_path, clock, after_s=0.5)
    run(rec, clock, 1.0)
    run(rec, clock, 0.3, "danger")
    run(rec, clock, 1.0)
    (info,) = files(rec)
    replay = RecordingReplay(info.path)
    try:
        assert replay.keys() == []  # guard and instructions are never re-published
        assert set(replay.records) == {
            "hrc/cell-1/guard",
            "hrc/cell-1/edge/edge-1/prediction",
            "hrc/cell-1/instruction",
        }
        assert list(replay.schedule()) == []
        assert replay.period > 0
    finally:
        replay.close()


def test_offers_from_many_threads_while_the_thread_records(tmp_path):
    rec = recorder(tmp_path, time.time, after_s=0.2)
    rec.start()
    try:

        def produce(cell: str) -> None:
            for i in range(200):
                now = time.time()
                rec.guard(
                    cell,
                    guard(
                        now, "danger" if i == 100 else "safe", 0.0 if i == 100 else 1.0, cell=cell
                    ),
                )
                time.sleep(0.001)

        threads = [threading.Thread(target=produce, args=(f"cell-{k}",)) for k in range(3)]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        deadline = time.monotonic() + 5
        while rec.stats.written < 3 and time.monotonic() < deadline:
            time.sleep(0.02)
    finally:
        rec.stop()
    assert sorted(i.cell for i in files(rec)) == ["cell-0", "cell-1", "cell-2"]
    assert rec.stats.queue_dropped == 0 and rec.stats.bad == 0
