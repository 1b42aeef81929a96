"""The end-to-end and reaction benchmarks' arithmetic on hand-made records."""

from __future__ import annotations

import pytest

from hrc.benchmarks.e2e_latency import (
    Receipt,
    Seen,
    Stop,
    at_robot,
    frame_reactions,
    reaction_times,
    silences,
    stop_reactions,
)


def _seen(pid: str, camera: str, captured: float) -> Seen:
    return Seen(pid, camera, captured, captured + 0.01)


def test_a_prediction_reaches_the_robot_with_the_first_instruction_resting_on_it() -> None:
    seen = [_seen("a1", "a", 10.0), _seen("a2", "a", 10.5)]
    receipts = [Receipt(10.2, {"a": "a1"}), Receipt(10.8, {"a": "a2"})]
    assert at_robot(seen, receipts) == {"a1": 10.2, "a2": 10.8}


def test_a_superseded_prediction_counts_when_the_robot_holds_a_newer_one_of_its_camera() -> None:
    seen = [_seen("a1", "a", 10.0), _seen("a2", "a", 10.1), _seen("b1", "b", 10.05)]
    # the cloud answered the robot only after a2 arrived: a1 is covered by a2
    receipts = [Receipt(9.0, {}), Receipt(10.4, {"a": "a2", "b": "b1"})]
    assert at_robot(seen, receipts) == {"a1": 10.4, "a2": 10.4, "b1": 10.4}


def test_a_prediction_no_instruction_covered_has_no_robot_time() -> None:
    seen = [_seen("a1", "a", 10.0), _seen("a2", "a", 11.0)]
    assert at_robot(seen, [Receipt(10.2, {"a": "a1"})]) == {"a1": 10.2}


def test_the_reaction_runs_from_the_frame_after_the_previous_tick_to_the_robot() -> None:
    seen = [_seen("a1", "a", 10.0), _seen("a2", "a", 10.5), _seen("b1", "b", 10.2)]
    robot = {"a1": 10.3, "a2": 10.9, "b1": 10.4}
    # a danger in the frame after a1's newest (10.0 + 1/30) is first seen by a2
    assert reaction_times(seen, robot, 1 / 30) == [pytest.approx(10.9 - 10.0 - 1 / 30)]


def test_every_frame_reacts_with_the_first_prediction_at_or_after_it() -> None:
    seen = [_seen("a1", "a", 10.0), _seen("a2", "a", 10.4)]
    robot = {"a1": 10.2, "a2": 10.6}
    frames = {"a": [9.9, 10.0, 10.1, 10.2, 10.3, 10.4, 10.5]}
    got, uncovered = frame_reactions(frames, seen, robot, 9.95, 10.5)
    # 9.9 is before the window; 10.0 rides on a1; 10.1-10.4 on a2; 10.5 has no prediction yet
    assert got == pytest.approx([0.2, 0.5, 0.4, 0.3, 0.2])
    assert uncovered == 1 and all(r >= 0 for r in got)


def test_frames_of_a_camera_without_predictions_are_uncovered() -> None:
    got, uncovered = frame_reactions({"b": [1.0, 1.1]}, [_seen("a1", "a", 1.0)], {"a1": 1.2}, 0, 2)
    assert (got, uncovered) == ([], 2)


def test_a_silence_is_a_pause_longer_than_the_gap_and_its_stop_is_the_first_after_it() -> None:
    times = [1.0, 1.1, 1.2, 5.2, 5.3, 9.0]
    gaps = silences(times, gap=1.0)
    assert gaps == [(1.2, 5.2), (5.3, 9.0)]
    stops = [Stop(0.5, "stale", True), Stop(3.1, "stale", True), Stop(3.2, "stale", False)]
    got = stop_reactions(gaps, stops)
    assert got[0] == (pytest.approx(1.9), stops[1])
    assert got[1] is None  # no stop before captures resumed


def test_a_tick_frame_stored_in_microseconds_still_rides_on_its_own_tick() -> None:
    t = 10.0333333333  # the frame's float capture time; the cloud stores 10.033333
    seen = [_seen("a1", "a", 10.033333), _seen("a2", "a", 10.166667)]
    got, _ = frame_reactions({"a": [t]}, seen, {"a1": 10.2, "a2": 10.3}, 10.0, 10.1)
    assert got == [pytest.approx(10.2 - t)]
