"""``hrc bench preprocess`` runs on the real clip and prints its numbers (no timing asserted)."""

from __future__ import annotations

import json

import pytest

from hrc.benchmarks.preprocess import main


def test_bench_prints_tick_numbers_as_json(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["--repeat", "1", "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["frame"] == "1920x1080"
    assert set(result["tick"]) == {"median_ms", "p90_ms"}
    assert result["tick"]["median_ms"] > 0
