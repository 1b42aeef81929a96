"""``hrc bench replicas`` end to end on a real PostgreSQL (tiny durations): every part of the
report is there; no timings are asserted (the numbers come from the benchmark itself)."""

from __future__ import annotations

import json

import pytest

from hrc.benchmarks.common import machine
from hrc.benchmarks.replicas import main
from tests.cloud.conftest import empty_postgres

pytestmark = pytest.mark.postgres


@pytest.mark.timeout(180)
def test_bench_replicas_reports_latency_ingestion_takeover_and_the_machine(
    capsys: pytest.CaptureFixture[str],
) -> None:
    argv = ["--database-url", empty_postgres(), "--cells", "2", "--edges", "1", "--seconds",
            "1", "--latency-samples", "3", "--stale-after", "1", "--json"]  # fmt: skip
    assert main(argv) == 0
    report = json.loads(capsys.readouterr().out)
    assert set(report["machine"]) == set(machine())  # cpu, cores, isa, load, python
    for way in ("to_owner_reply", "to_long_poll_on_other"):
        assert set(report["latency"][way]) == {"n", "p50_ms", "p95_ms", "max_ms"}
    owner = report["latency"]["to_owner_reply"]
    assert owner["n"] == 3 and 0 < owner["p50_ms"] <= owner["p95_ms"] <= owner["max_ms"]
    assert report["ingest"]["accepted"] > 0 and report["ingest"]["accepted_but_not_stored"] == 0
    assert report["takeover"]["not_taken_over"] == 0
