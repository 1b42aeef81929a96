"""``hrc bench models``: the report's numbers are counted and computed as documented."""

from __future__ import annotations

import json

import pytest

from hrc.benchmarks.models import main

pytest.importorskip("torch")  # the networks are built and exported with the train extra

# contact/tiny by hand (docs/models.md): valid convs of kernel 5 with ceil pools of 2 over
# W = 200 give conv lengths 196, 94, 43, 18 and 9 samples into the dense layer.
CONTACT_TINY_FLOPS = 2 * (
    28 * 16 * 5 * 196
    + 16 * 16 * 5 * 94
    + 16 * 16 * 5 * 43
    + 16 * 16 * 5 * 18
    + 16 * 9 * 16
    + 16 * 5
)
CONTACT_TINY_PARAMS = (
    (28 * 16 * 5 + 16) + 2 * 16 + 3 * (16 * 16 * 5 + 16) + (16 * 9 * 16 + 16) + (16 * 5 + 5)
)


def test_json_report_has_counted_params_and_flops_and_timed_runs(tmp_path, capsys):
    args = ["--models", "contact", "--variants", "tiny", "--json", "--repeat", "2"]
    args += ["--min-time", "0", "--ceiling-size", "256", "--model-dir", str(tmp_path)]
    args += ["--runtimes", "torch-fp32", "ort-fp32", "ort-int8", "--batch", "contact=8"]
    assert main(args) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["threads"] == 2 and report["ceiling_matmul"] == 256
    assert len(report["machine"]["load"]) == 3
    assert report["ceiling_gflops"]["fp32"] > 0 and report["ceiling_gflops"]["bf16"] > 0
    (result,) = report["results"]
    assert (result["model"], result["variant"], result["batch"]) == ("contact", "tiny", 8)
    assert result["params"] == CONTACT_TINY_PARAMS
    assert result["gflops_per_clip"] == pytest.approx(CONTACT_TINY_FLOPS / 1e9)
    runs = {r["runtime"]: r for r in result["runs"]}
    assert set(runs) == {"torch-fp32", "ort-fp32", "ort-int8"}
    for run in runs.values():
        assert "error" not in run
        assert run["calls"] >= 2 and run["best_ms"] <= run["median_ms"]
        assert run["clips_per_s"] == pytest.approx(8 / (run["median_ms"] / 1e3))
        assert run["gflops_per_s"] == pytest.approx(run["clips_per_s"] * CONTACT_TINY_FLOPS / 1e9)
    assert runs["torch-fp32"]["speedup_vs_torch_fp32"] == pytest.approx(1.0)
    assert report["goals"] == []  # no goal concerns contact/tiny
    assert (tmp_path / "tiny/contact/tiny/model.int8.json").is_file()  # exports kept for reuse


def test_table_prints_the_ceiling_and_one_row_per_runtime_and_the_goal(tmp_path, capsys):
    args = ["--models", "contact", "--variants", "full", "--repeat", "1", "--min-time", "0"]
    args += ["--ceiling-size", "256", "--model-dir", str(tmp_path), "--runtimes", "ort-fp32"]
    assert main(args) == 0
    out = capsys.readouterr().out
    assert out.startswith("machine: ")
    assert "matmul 256^2 ceiling: fp32" in out
    assert "contact/full: 0.15 M params" in out
    assert out.count("ort-fp32") >= 2  # its row and the goal line naming it
    assert "contact/full >= 4,000 windows/s (batched)" in out


def test_bad_batch_argument_is_refused_with_the_expected_form():
    with pytest.raises(SystemExit, match="MODEL=N"):
        main(["--batch", "contact=lots"])
