"""The live view's capture: the latest tick per camera, a bounded ring of contact decisions."""

from __future__ import annotations

from datetime import UTC, datetime

from edge.pipeline.live import ContactDecision, LiveCapture, TickView
from shared.messages import Prediction


def view(camera: str, tick: int) -> TickView:
    prediction = Prediction(
        id=f"e:1:c:{camera}:{tick}", cell_id="c", camera_id=camera, edge_id="e",
        captured_at=datetime.now(UTC),
    )  # fmt: skip
    return TickView(
        cell="c", camera=camera, tick=tick, at=0.0, history=0, picked_seqs=(),
        picked_indices=(), skeleton_history=0, skeleton_indices=(), crops=None, safety=None,
        body_ids=(), action_probs=None, safety_probs=None, prediction=prediction,
    )  # fmt: skip


def decision(received: float, label: str = "no_contact") -> ContactDecision:
    return ContactDecision(
        sample_time=received, received=received, label=label, confidence=0.9, probs=None,
        threshold=False,
    )  # fmt: skip


def test_only_the_newest_tick_of_each_camera_is_kept():
    capture = LiveCapture()
    for tick in range(3):
        capture.record_tick(view("a", tick))
    capture.record_tick(view("b", 7))
    assert {key: v.tick for key, v in capture.ticks().items()} == {("c", "a"): 2, ("c", "b"): 7}
    assert capture.tick("c", "a").tick == 2
    assert capture.tick("c", "nope") is None


def test_contact_decisions_keep_the_newest_within_their_bound():
    capture = LiveCapture(decisions=3)
    for k in range(5):
        capture.record_contact("c", "r", decision(float(k)))
    assert [d.received for d in capture.contact("c", "r")] == [2.0, 3.0, 4.0]


def test_decisions_older_than_the_asked_seconds_are_left_out():
    import time

    capture = LiveCapture()
    now = time.monotonic()
    capture.record_contact("c", "r", decision(now - 10))
    capture.record_contact("c", "r", decision(now - 1, "incidental_link5"))
    assert [d.label for d in capture.contact("c", "r", seconds=5)] == ["incidental_link5"]


def test_robots_beyond_the_bound_are_not_recorded_and_counted():
    capture = LiveCapture(max_robots=2)
    for robot in ("r1", "r2", "r3", "r3"):
        capture.record_contact("c", robot, decision(1.0))
    assert capture.contact("c", "r3") == []
    assert capture.robots_refused == 2
    assert len(capture.contact("c", "r2")) == 1
