"""``hrc bench profile``: per-layer profiles add up, carry exec types, GOP counted from the graph.

No timing is asserted (the box is shared); only that the tables are built from the runtime's
own counters as documented. The exports need the train extra, the profiles openvino.
"""

from __future__ import annotations

import json

import pytest

from hrc.benchmarks.profile import main
from hrc.benchmarks.profile_graph import PART_ORDER

pytest.importorskip("torch")
openvino = pytest.importorskip("openvino")


@pytest.fixture(scope="module")
def model_dir(tmp_path_factory):
    return tmp_path_factory.mktemp("profile")


def _report(model_dir, capsys, *extra):
    args = ["--model", "fusion", "--variant", "tiny", "--calls", "3", "--json"]
    assert main([*args, "--model-dir", str(model_dir), *extra]) == 0
    return json.loads(capsys.readouterr().out)


@pytest.mark.parametrize("backend", ["openvino", "onnxruntime"])
def test_tiny_profile_parts_add_up_to_the_measured_total_and_carry_exec_types(
    model_dir, capsys, backend
):
    report = _report(model_dir, capsys, "--backend", backend)
    prof = report["profile"]
    parts, ops = prof["parts"], prof["op_types"]
    assert sum(p["ms"] for p in parts) == pytest.approx(prof["nodes_ms_per_clip"])
    assert sum(o["ms"] for o in ops) == pytest.approx(prof["nodes_ms_per_clip"])
    assert sum(p["share"] for p in parts) == pytest.approx(1.0)
    # About the measured total: the nodes' times are the call's less the runtime's overhead;
    # on a loaded box the per-call node sums reached 1.4x the wall median
    # (docs/performance.md), hence the loose bounds.
    assert 0.2 * prof["wall_ms_per_clip"] <= prof["node_sum_ms_per_clip_median"]
    assert prof["node_sum_ms_per_clip_median"] <= 2.0 * prof["wall_ms_per_clip"]
    for row in parts:
        assert row["exec"] and sum(row["ms_by_precision"].values()) == pytest.approx(row["ms"])
    names = {p["part"] for p in parts}
    # Every part of the network is found by name, none is lost into "other".
    want = {p for p in PART_ORDER if p.startswith(("visual", "ST-GCN", "attention"))}
    assert want <= names
    # int8 model: the convolutions of the stages ran int8 kernels.
    res3 = next(p for p in parts if p["part"] == "visual 3: res3")
    assert res3["ms_by_precision"].get("int8", 0) > 0
    assert report["gop_per_clip"] == pytest.approx(sum(report["gop_by_part"].values()))


def test_tiny_onnx_graph_gop_match_torch_flop_counter(model_dir, capsys):
    from edge.nets.registry import net_spec
    from edge.train.runners import count_flops

    report = _report(model_dir, capsys, "--precision", "fp32")
    spec = net_spec("fusion", "tiny")
    torch_gop = count_flops(spec.build_seeded(0), spec.example_inputs(batch=1)) / 1e9
    assert report["gop_per_clip"] == pytest.approx(torch_gop, rel=0.02)
    assert report["macs_uncounted_ops"] == []


def test_table_output_names_parts_and_op_types(model_dir, capsys):
    args = ["--model", "fusion", "--variant", "tiny", "--calls", "2", "--model-dir"]
    assert main([*args, str(model_dir), "--ceiling", "--ceiling-size", "256"]) == 0
    out = capsys.readouterr().out
    assert "visual 1: stem" in out and "ST-GCN 9" in out and "attention 2" in out
    assert "int8 matmul 256^3 ceiling on OpenVINO" in out


def test_int8_all_profiles_the_model_with_every_conv_int8_stem_included(model_dir, capsys):
    report = _report(model_dir, capsys, "--int8-all")
    assert report["onnx"] == "tiny-int8-all/fusion/tiny/model.int8.onnx"
    manifest = json.loads((model_dir / "tiny-int8-all/fusion/tiny/model.int8.json").read_text())
    assert manifest["quantization"]["min_conv_channels"] == 0
    float_nodes = manifest["quantization"]["float_nodes"]
    assert not any("Conv" in n for n in float_nodes) and any("softmax" in n for n in float_nodes)
    stem = next(p for p in report["profile"]["parts"] if p["part"] == "visual 1: stem")
    assert stem["ms_by_precision"].get("int8", 0) > 0
