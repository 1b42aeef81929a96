"""``hrc bench reaction --guard``: its arithmetic, and the real processes at a tiny size."""

from __future__ import annotations

import json

import pytest

from hrc.benchmarks.reaction import main
from hrc.benchmarks.reaction_guard import frame_latencies, kill_stops, moving


def test_a_frame_is_covered_by_the_first_message_resting_on_it_or_a_later_capture() -> None:
    frames = {"cam0": [10.0, 10.1, 10.2, 10.3], "cam1": [10.05]}
    arrivals = [(10.02, 10.0), (10.13, 10.1), (10.09, 10.05), (10.35, 10.3)]  # 10.2 coalesced
    got = frame_latencies(frames, arrivals, 10.0, 10.3)
    assert sorted(round(x, 3) for x in got["latencies"]) == [0.02, 0.03, 0.04, 0.05, 0.15]
    assert got["drops"] == 1 and got["not_at_robot"] == 0
    # outside the window: not counted; after the last message: not at the robot
    late = frame_latencies({"cam0": [9.0, 10.4]}, arrivals, 9.5, 11.0)
    assert late == {"latencies": [], "drops": 1, "not_at_robot": 1}


def test_each_kill_gets_the_clients_first_stop_after_it() -> None:
    events = [
        {"kind": "go", "t": 0.9},
        {"kind": "guard", "t": 1.0},
        {"kind": "guard", "t": 1.95},
        {"kind": "stop", "t": 2.2},
        {"kind": "go", "t": 5.0},
        {"kind": "guard", "t": 5.0},
        {"kind": "stop", "t": 7.0},
    ]
    assert moving(events[:6]) and not moving(events)
    first, never, already = kill_stops([2.0, 6.0, 8.0], events, within=0.5)
    assert first["stop_s"] == pytest.approx(0.2) and not first["already_stopped"]
    assert first["from_last_message_s"] == pytest.approx(0.25)
    assert never["stop_s"] is None and never["from_last_message_s"] is None
    assert not never["already_stopped"]
    assert already["already_stopped"] and already["stop_s"] is None


@pytest.mark.timeout(300)
def test_the_three_rows_from_real_processes(exported_models, capsys) -> None:
    argv = [
        "--guard",
        "--models",
        str(exported_models["tiny"]),
        "--cameras",
        "1",
        "--size",
        "160x90",
        "--duration",
        "2",
        "--warmup",
        "2",
        "--kills",
        "1",
        "--json",
    ]
    assert main(argv) == 0
    report = json.loads(capsys.readouterr().out)  # strict JSON: no NaN
    assert report["machine"]["load"] == report["loadavg_before"]
    assert len(report["loadavg_after"]) == 3
    assert report["cameras"] == 1 and report["size"] == "160x90"
    rows = {r["row"]: r for r in report["rows"]}
    assert list(rows) == ["cloud_running", "cloud_killed", "edge_killed"]
    for name in ("cloud_running", "cloud_killed"):
        r = rows[name]
        assert r["n"] > 0 and r["messages"] > 0, r
        assert 0 <= r["p50_ms"] <= r["p99_ms"] <= r["max_ms"]
        assert r["drops"] >= 0 and r["not_at_robot"] >= 0
        # the monitor measured: a robot calibration and telemetry reached it
        assert "no_robot_calibration" not in r["reasons"], r["reasons"]
    killed = rows["edge_killed"]
    # the kill ended in the client's stop (not one it already held)
    assert killed["n"] == 1 and killed["drops"] == 0 and killed["already_stopped"] == 0
    assert killed["max_ms"] > 0 and killed["valid_for_s"] > 0
    assert killed["goal_ms"] == pytest.approx(1000 * killed["valid_for_s"] + 50)
    assert isinstance(killed["within_goal"], bool)
