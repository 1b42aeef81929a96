"""Ingest: old frames never mix with new; histories bounded in bytes; silent slots expire;
and as the live view reads it (the newest frame per camera, an earlier one by seq)."""

from __future__ import annotations

import time

from edge.metrics import EdgeMetrics
from edge.pipeline.ingest import Ingest
from shared.keys import camera_calibration_key, camera_frame_key
from shared.wire import encode_calibration, encode_frame
from tests.edge.support.frames import calibration, frame

KEY = camera_frame_key("cell-1", "cam-1")


def ingest(**kw) -> Ingest:
    return Ingest(
        metrics=EdgeMetrics(),
        contact=None,
        cells=["*"],
        rgb_history=kw.pop("rgb_history", 60),
        skeleton_history=300,
        stride=kw.pop("stride", 15),
        **kw,
    )


def _metric(i: Ingest, name: str, **labels: str) -> float:
    return i.metrics.registry.get_sample_value(name, labels) or 0.0


def _history(i: Ingest) -> list[int]:
    return [f.seq for f in i.cameras[("cell-1", "cam-1")].frames]


def test_frames_timed_far_from_the_edge_clock_are_dropped_and_counted():
    i = ingest(max_skew_s=5.0)
    now = time.time()
    i.on_frame(KEY, encode_frame(frame(0, now + 3600)))  # an hour ahead
    i.on_frame(KEY, encode_frame(frame(1, now - 86400)))  # a day behind
    i.on_frame(KEY, encode_frame(frame(2, now)))
    assert _metric(i, "hrc_edge_frames_dropped_total", reason="clock") == 2
    assert _history(i) == [2]


def test_a_gap_in_frame_times_resets_the_history_so_a_tick_never_spans_it():
    i = ingest(gap_s=1.0)
    t0 = time.time() - 3
    for seq in range(10):
        i.on_frame(KEY, encode_frame(frame(seq, t0 + seq / 30)))
    i.on_frame(KEY, encode_frame(frame(10, t0 + 2.0)))  # 1.7 s after frame 9
    assert _history(i) == [10]
    assert _metric(i, "hrc_edge_history_resets_total", camera="cam-1") == 1
    assert len(i.cameras[("cell-1", "cam-1")].skeletons) == 1


def test_a_step_back_in_frame_times_resets_the_history():
    i = ingest()
    t0 = time.time()
    for seq in range(5):
        i.on_frame(KEY, encode_frame(frame(seq, t0 + seq / 30)))
    i.on_frame(KEY, encode_frame(frame(5, t0 - 1.0)))
    assert _history(i) == [5]


def test_a_reset_clears_a_pending_tick_so_no_tick_mixes_old_frames():
    i = ingest(stride=5, gap_s=1.0)
    t0 = time.time() - 3
    for seq in range(5):
        i.on_frame(KEY, encode_frame(frame(seq, t0 + seq / 30)))
    i.on_frame(KEY, encode_frame(frame(5, t0 + 2.5)))
    assert i.take_due() == []


def test_histories_are_bounded_in_bytes_as_well_as_frames():
    one = len(frame(0, 0.0).rgb.data)
    i = ingest(history_max_bytes=3 * one + 10)
    t0 = time.time()
    for seq in range(8):
        i.on_frame(KEY, encode_frame(frame(seq, t0 + seq / 30)))
    assert _history(i) == [5, 6, 7]
    assert i.cameras[("cell-1", "cam-1")].bytes == 3 * one
    assert _metric(i, "hrc_edge_history_evicted_total", camera="cam-1", stream="rgb") == 5


def test_a_silent_camera_loses_its_slot_and_a_new_one_can_take_it():
    i = ingest(max_cameras=1, expire_after_s=0.05)
    i.on_frame(KEY, encode_frame(frame(0, time.time())))
    other = camera_frame_key("cell-1", "cam-2")
    i.on_frame(other, encode_frame(frame(0, time.time())))
    assert _metric(i, "hrc_edge_frames_dropped_total", reason="too_many_cameras") == 1
    assert set(i.frame_ages()) == {("cell-1", "cam-1")}
    time.sleep(0.1)
    assert i.expire() == [("cell-1", "cam-1")]
    i.on_frame(other, encode_frame(frame(1, time.time())))
    assert set(i.cameras) == {("cell-1", "cam-2")}


def test_latest_gives_every_cameras_newest_frame_with_its_calibration():
    i, t0 = ingest(), time.time()
    i.on_calibration(camera_calibration_key("c", "a"), encode_calibration(calibration()))
    for seq in range(3):
        i.on_frame(camera_frame_key("c", "a"), encode_frame(frame(seq, t0 + seq / 30)))
    i.on_frame(camera_frame_key("c", "b"), encode_frame(frame(9, t0)))
    latest = {(x.cell, x.camera): x for x in i.latest()}
    assert latest[("c", "a")].frame.seq == 2
    assert latest[("c", "a")].calibration.id == "cal-1"  # the camera's newest calibration
    assert latest[("c", "b")].frame.seq == 9


def test_a_frame_asked_for_by_seq_comes_while_the_history_holds_it_else_the_newest():
    i, t0 = ingest(rgb_history=4), time.time()
    for seq in range(10):
        i.on_frame(camera_frame_key("c", "a"), encode_frame(frame(seq, t0 + seq / 30)))
    assert i.frame_of("c", "a", 7).frame.seq == 7
    assert i.frame_of("c", "a", 2).frame.seq == 9  # evicted: the newest instead
    assert i.frame_of("c", "a").frame.seq == 9
    assert i.frame_of("c", "nope") is None


def test_a_slowed_camera_ticks_at_its_own_stride_and_the_others_at_the_ingests():
    i = ingest(stride=4)
    other = camera_frame_key("cell-1", "cam-2")
    t0 = time.time()

    def feed(first: int, n: int) -> list[str]:
        for seq in range(first, first + n):
            i.on_frame(KEY, encode_frame(frame(seq, t0 + seq / 30)))
            i.on_frame(other, encode_frame(frame(seq, t0 + seq / 30)))
        return sorted(r.camera for r in i.take_due())

    assert feed(0, 4) == ["cam-1", "cam-2"]
    i.set_stride("cell-1", "cam-2", 8)
    assert feed(4, 4) == ["cam-1"]
    assert feed(8, 4) == ["cam-1", "cam-2"]
    assert i.frame_counts() == {("cell-1", "cam-1"): 12, ("cell-1", "cam-2"): 12}
    i.set_stride("cell-1", "cam-2", 4)  # back to the ingest's stride
    assert feed(12, 4) == ["cam-1", "cam-2"]
    assert _metric(i, "hrc_edge_ticks_skipped_total", camera="cam-2") == 0
