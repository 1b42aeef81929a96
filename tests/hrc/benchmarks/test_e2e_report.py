"""The e2e benchmark's per-video budget, from hand-made CPU figures and edge timers."""

from __future__ import annotations

import pytest

from hrc.benchmarks.e2e_report import budget, table, verdict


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


def _row(rate: str, *, before: float, after: float = 0.0, own: float = 0.0, **figures) -> dict:
    row = {"cameras": 4, "rate": rate, "vps": 15.0, "model_only_vps": 20.0, "ratio": 0.75,
           "latency_ms": {"p50": 150.0, "p99": 250.0}, "cpu": {"edge": 150.0, "cloud": 10.0,
           "sources": 20.0}, "rss_mb": 300.0, "drops": {},
           "load": {"before": before, "after": after, "own": own, "cores": 2}}  # fmt: skip
    row.update(figures)
    return row


def test_a_loaded_box_gets_no_verdict_and_the_row_says_why() -> None:
    row = _row("30", before=3.5)  # 2 cores: more than one over
    assert verdict(row, {"offered_vps": 15.0}) == (
        None,
        "loaded box: load 3.50 on 2 cores, no verdict",
    )
    row["verdict"], row["verdict_reason"] = verdict(row, {"offered_vps": 15.0})
    line = table([row], [{"reaction_ms": {"p99": 300.0, "max": 400.0}}]).splitlines()[-1]
    assert "3.5->0.0" in line and line.endswith("loaded box: load 3.50 on 2 cores, no verdict")


def test_the_runs_own_processes_do_not_count_as_load() -> None:
    # after 4.6 with 2.4 cores of its own: 2.2 of others' work, within 2 cores + 1
    status, _ = verdict(_row("30", before=1.0, after=4.6, own=2.4), {"offered_vps": 15.0})
    assert status == "pass"
    status, said = verdict(_row("30", before=1.0, after=5.6, own=2.4), {"offered_vps": 15.0})
    assert status is None and "load 3.20 on 2 cores" in said


def test_on_a_quiet_box_each_rate_is_judged_against_its_goal() -> None:
    assert verdict(_row("30", before=0.5), {"offered_vps": 15.0})[0] == "pass"
    behind, said = verdict(_row("30", before=0.5, vps=12.0), {"offered_vps": 15.0})
    assert behind == "fail" and "vps 12.00 >= 0.95 x 15.00 offered" in said
    slow = verdict(
        _row("30", before=0.5, latency_ms={"p50": 200.0, "p99": 400.0}), {"offered_vps": 15.0}
    )
    assert slow[0] == "fail"
    assert verdict(_row("max", before=0.5), {})[0] == "fail"  # ratio 0.75 < 0.9
    assert verdict(_row("max", before=0.5, ratio=0.93), {}) == ("pass", "ratio 0.93 >= 0.9")
