"""``hrc bench edge`` times every configuration asked for in one run (no timing asserted)."""

from __future__ import annotations

import json

from edge.inference.models import MODEL_NAMES
from hrc.benchmarks.edge import main


def test_bench_edge_measures_every_backend_in_one_run(exported_models, openvino_installed, capsys):
    argv = ["--models", str(exported_models["tiny"]), "--backend", "onnxruntime"]
    argv += ["--backend", "openvino", "--precision", "fp32", "--precision", "int8"]
    argv += ["--cameras", "2", "--repeat", "1", "--ticks", "1", "--size", "320x240"]
    assert main([*argv, "--skip", "uplink", "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    configs = ["fp32 on onnxruntime", "fp32 on openvino fp32", "int8 on onnxruntime"]
    configs.append("int8 on openvino fp32")
    assert list(result["models"]) == list(result["tick"]) == configs
    for label in configs:
        assert set(result["models"][label]) == {
            f"{m} batch {b}" for m in MODEL_NAMES for b in (1, 2)
        }
        assert all(row["median_ms"] > 0 for row in result["models"][label].values())
        assert set(result["tick"][label]) == {"1 camera(s) 320x240", "2 camera(s) 320x240"}
    assert set(result["machine"]) >= {"cpu", "cores", "isa", "load"}


def test_the_table_starts_with_the_machine_and_its_load(exported_models, capsys):
    argv = ["--models", str(exported_models["tiny"]), "--repeat", "1", "--cameras", "1"]
    assert main([*argv, "--skip", "tick", "--skip", "uplink"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0].startswith("machine: ") and "; load " in out[0]
    assert any(line.startswith("models ") and "fusion batch 1" in line for line in out)
