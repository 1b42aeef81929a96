"""Ingest as the live view reads it: the newest frame per camera, an earlier one by seq."""

from __future__ import annotations

from edge.metrics import EdgeMetrics
from edge.pipeline.ingest import Ingest
from shared.keys import camera_calibration_key, camera_frame_key
from shared.wire import encode_calibration, encode_frame
from tests.edge.support.frames import calibration, frame


def ingest(history: int = 4) -> Ingest:
    return Ingest(
        metrics=EdgeMetrics(), contact=None, cells=["*"], rgb_history=history,
        skeleton_history=history, stride=15,
    )  # fmt: skip


def test_latest_gives_every_cameras_newest_frame_with_its_calibration():
    i = ingest()
    i.on_calibration(camera_calibration_key("c", "a"), encode_calibration(calibration()))
    for seq in range(3):
        i.on_frame(camera_frame_key("c", "a"), encode_frame(frame(seq, 1000.0 + seq)))
    i.on_frame(camera_frame_key("c", "b"), encode_frame(frame(9, 1000.0)))
    latest = {(x.cell, x.camera): x for x in i.latest()}
    assert latest[("c", "a")].frame.seq == 2
    assert latest[("c", "a")].calibration.id == "cal-1"  # the camera's newest calibration
    assert latest[("c", "b")].frame.seq == 9


def test_a_frame_asked_for_by_seq_comes_while_the_history_holds_it_else_the_newest():
    i = ingest(history=4)
    for seq in range(10):
        i.on_frame(camera_frame_key("c", "a"), encode_frame(frame(seq, 1000.0 + seq)))
    assert i.frame_of("c", "a", 7).frame.seq == 7
    assert i.frame_of("c", "a", 2).frame.seq == 9  # evicted: the newest instead
    assert i.frame_of("c", "a").frame.seq == 9
    assert i.frame_of("c", "nope") is None
