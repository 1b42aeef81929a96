"""``hrc bench dashboard`` runs end to end (tiny durations) and reports both conditions; no
timings are asserted (the numbers come from the benchmark itself)."""

from __future__ import annotations

import json

import pytest

from hrc.benchmarks import dashboard
from hrc.benchmarks.common import machine


@pytest.mark.slow
def test_bench_alternates_phases_without_and_with_dashboards_and_prints_json(capsys):
    argv = ["--cells", "4", "--rate", "4", "--dashboards", "2", "--focus", "1",
            "--duration", "1.2", "--warmup", "0.2", "--pairs", "1", "--json"]  # fmt: skip
    assert dashboard.main(argv) == 0
    report = json.loads(capsys.readouterr().out)
    assert set(report["machine"]) == set(machine())  # cpu, cores, isa, load, python
    assert [p["dashboards"] for p in report["phases"]] == [0, 2, 2, 0]  # ABBA
    for p in report["phases"]:
        assert p["requests"] > 0 and p["errors"] == 0 and p["p99_ms"] >= p["p50_ms"] > 0
        assert (p["events"] > 0) == (p["dashboards"] > 0)  # the dashboards were live
    assert report["with"]["requests"] > 0 and report["without"]["requests"] > 0
    assert "x without" in report["goal"] and len(report["p99_ratio_per_group"]) == 1


def test_bench_refuses_bad_arguments():
    with pytest.raises(SystemExit):
        dashboard.main(["--focus", "9", "--dashboards", "2"])
