"""``hrc bench twin``: the module imports without the twin extra and says what to install."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

import edge.twin  # noqa: F401  (the headless GL default, before mujoco loads)


def test_without_mujoco_the_twin_bench_says_which_extra_it_needs() -> None:
    code = (
        "import sys\n"
        "sys.modules['mujoco'] = None  # as if the twin extra were not installed\n"
        "from hrc.benchmarks import twin\n"
        "sys.exit(twin.main(['--repeat', '1']))\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert done.returncode == 2, done.stdout + done.stderr
    assert "needs the twin extra: pip install -e '.[twin]'" in done.stderr


def test_the_twin_bench_reports_rows_and_the_machine(capsys: pytest.CaptureFixture[str]) -> None:
    pytest.importorskip("mujoco")
    from hrc.benchmarks.twin import main

    assert main(["--repeat", "1", "--ticks", "20", "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert len(report["machine"]["load"]) == 3
    whats = [row["what"] for row in report["rows"]]
    assert "render 320x240 RGB+depth" in whats and "mcap write (frames + labels)" in whats
    assert all(row["per_s"] > 0 for row in report["rows"])
