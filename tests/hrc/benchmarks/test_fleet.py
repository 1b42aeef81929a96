"""``hrc bench fleet`` against the real servers: a small fleet for a few seconds."""

from __future__ import annotations

import json

import pytest

from hrc.benchmarks.common import machine
from hrc.benchmarks.fleet import main


@pytest.mark.timeout(180)
def test_fleet_ingests_and_robots_receive_instructions_resting_on_the_predictions(
    capsys: pytest.CaptureFixture[str],
) -> None:
    argv = ["--edges", "3", "--robots", "6", "--rate", "2", "--duration", "3",
            "--warmup", "1", "--json"]  # fmt: skip
    assert main(argv) == 0
    report = json.loads(capsys.readouterr().out)
    assert set(report["machine"]) == set(machine())  # cpu, cores, isa, load, python
    rows = {r["target"]: r for r in report["results"]}
    assert set(rows) == {"ceiling", "cloud"}
    cloud = rows["cloud"]
    assert cloud["offered_per_s"] == 12  # 3 edges x 2 cameras x 2 ticks/s
    assert cloud["ingested_per_s"] > 0 and cloud["post_errors"] == 0
    assert cloud["instructions_per_s"] > 0 and cloud["robot_errors"] == 0
    assert 0 < cloud["robot_p50_ms"] <= cloud["robot_p99_ms"]
    assert rows["ceiling"]["ingested_per_s"] > 0 and rows["ceiling"]["robot_p99_ms"] is None
