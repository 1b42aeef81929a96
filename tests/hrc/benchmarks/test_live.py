"""``hrc bench live`` runs its three conditions and prints their numbers (no timing asserted)."""

from __future__ import annotations

import json

import pytest

from hrc.benchmarks.live import main
from tests.edge.support.onnx_models import write_model_dir


def test_bench_live_runs_off_on_and_viewer_phases_and_prints_them_as_json(
    tmp_path, capsys: pytest.CaptureFixture[str]
) -> None:
    models = write_model_dir(tmp_path / "models")
    argv = ["--models", str(models), "--cameras", "2", "--size", "640x360", "--ticks", "3",
            "--rounds", "1", "--refresh", "0.05", "--json"]  # fmt: skip
    assert main(argv) == 0
    result = json.loads(capsys.readouterr().out)
    assert [p["condition"] for p in result["phases"]] == [
        "off", "on", "viewer", "viewer", "on", "off",
    ]  # fmt: skip
    conditions = result["conditions"]
    assert set(conditions) == {"off", "on", "viewer"}
    assert conditions["off"]["median_ratio"] == 1.0
    assert conditions["viewer"]["refreshes"] >= 1  # the viewer looked during its phases
    assert all(n >= 1 for n in result["pictures_made"].values())  # ... and had pictures made
    assert conditions["off"]["refreshes"] == conditions["on"]["refreshes"] == 0
    assert all(c["median_ms"] > 0 and c["cpu_ms_per_tick"] > 0 for c in conditions.values())


def test_bench_live_prints_a_table(tmp_path, capsys: pytest.CaptureFixture[str]) -> None:
    models = write_model_dir(tmp_path / "models")
    argv = ["--models", str(models), "--cameras", "1", "--size", "320x240", "--ticks", "2",
            "--rounds", "1", "--refresh", "0.05"]  # fmt: skip
    assert main(argv) == 0
    out = capsys.readouterr().out
    for condition in ("off", "on", "viewer"):
        assert any(line.startswith(condition + " ") for line in out.splitlines()), out
