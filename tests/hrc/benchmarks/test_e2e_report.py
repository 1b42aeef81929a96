"""The e2e benchmark's per-video budget, from hand-made CPU figures and edge timers."""

from __future__ import annotations

import pytest

from hrc.benchmarks.e2e_report import budget


def test_the_budget_divides_cpu_and_edge_timers_by_the_videos_judged() -> None:
    cpu = {"edge": 50.0, "cloud": 10.0}  # percent of one core over 10 s
    timers = {"timer:preprocess": 2.0, "timer:inference:fusion": 3.0,
              "timer:inference:safety": 1.0, "timer:tick": 6.5}  # fmt: skip
    per = budget(cpu, timers, videos=100, seconds=10.0)
    assert per["cpu_edge"] == pytest.approx(50.0)  # 5 CPU s / 100 videos
    assert per["cpu_cloud"] == pytest.approx(10.0)
    assert per["edge_preprocess"] == pytest.approx(20.0)
    assert per["edge_fusion"] == pytest.approx(30.0)
    assert per["edge_tick_other"] == pytest.approx(5.0)  # 65 - 20 - 30 - 10
    assert per["edge_uplink_post"] is None  # the edge did not report it


def test_no_videos_no_budget() -> None:
    assert budget({"edge": 50.0}, {}, videos=0, seconds=10.0) == {}
