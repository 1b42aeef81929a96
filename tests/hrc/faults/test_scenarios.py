"""The fault suite, shortened (``quick``) but every scenario run: real cloud, edge, zenoh
router and sources as child processes on loopback, on the exported tiny models."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from hrc.faults.scenarios import SCENARIOS, run_scenario


@pytest.fixture(scope="module")
def models(exported_models):
    return exported_models["tiny"]


@pytest.mark.parametrize("name", list(SCENARIOS))
def test_each_fault_scenario_holds_what_the_product_promises(name, models, tmp_path):
    record = run_scenario(name, tmp_path, models, quick=True)
    assert record.passed, json.dumps(record.as_dict(), indent=2)


def test_hrc_faults_json_prints_one_record_per_scenario(models, tmp_path):
    result = subprocess.run(
        [sys.executable, "-m", "hrc", "faults", "--json", "--quick", "--models", str(models),
         "--var", str(tmp_path), "--only", "second-engine", "--only", "corrupt-spool"],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert result.returncode == 0, result.stdout + result.stderr
    records = [json.loads(line) for line in result.stdout.splitlines()]
    assert [r["name"] for r in records] == ["second engine refused", "corrupt spool at start"]
    assert all(set(r) == {"name", "expected", "measured", "passed"} for r in records)
    assert all(r["passed"] is True for r in records)
