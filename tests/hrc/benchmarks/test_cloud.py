"""``hrc bench cloud`` runs end to end (tiny durations) and reports every row; no timings
are asserted here (numbers come from the benchmark itself)."""

from __future__ import annotations

import json

import pytest

from hrc.benchmarks import cloud
from hrc.benchmarks.common import machine


@pytest.mark.slow
def test_bench_measures_both_targets_in_both_modes_and_prints_json(capsys):
    argv = ["--duration", "0.3", "--warmup", "0.1", "--clients", "2", "--batch", "10", "--json",
            "--stale-after", "0.3", "--stale-trials", "2"]  # fmt: skip
    assert cloud.main(argv) == 0
    report = json.loads(capsys.readouterr().out)
    rows = {(r["target"], r["mode"]): r for r in report["results"]}
    assert set(report["machine"]) == set(machine())  # cpu, cores, isa, load, python
    assert set(rows) == {(t, m) for t in ("ceiling", "cloud") for m in ("single", "batch")}
    for row in rows.values():
        assert row["clients"] == 2 and row["errors"] == 0
        assert row["predictions"] > 0 and row["p99_ms"] >= row["p50_ms"] > 0
    assert rows[("cloud", "batch")]["predictions"] % 10 == 0
    assert any("predictions/s batched" in g for g in report["goals"])
    assert report["staleness"]["trials"] == 2  # both long-polls woke with the stale stop


def test_bench_refuses_bad_arguments():
    with pytest.raises(SystemExit):
        cloud.main(["--clients", "0"])
