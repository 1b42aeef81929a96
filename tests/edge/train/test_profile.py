"""``hrc bench profile``: per-layer profiles add up, carry exec types, GOP counted from the graph.

No timing is asserted (the box is shared); only that the tables are built from the runtime's
own counters as documented.
"""

from __future__ import annotations

import json

import numpy as np
import onnx
import pytest
from onnx import TensorProto, helper

from edge.train.profile import (
    OTHER,
    PART_ORDER,
    PartMap,
    classify,
    count_macs,
    exec_precision,
    main,
)
from edge.train.quantize import _float_nodes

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


def test_exec_precision_reads_the_last_token_of_openvino_exec_types():
    assert exec_precision("brgconv_avx512_amx_I8") == "int8"
    assert exec_precision("jit_avx512_amx_bf16") == "bf16"
    assert exec_precision("ref_any_f32") == "fp32"
    assert exec_precision("jit_avx512_U8") == "int8"


def test_parts_are_classified_by_torch_module_path():
    assert classify("visual.res4.2.conv2") == "visual 4: res4"
    assert classify("visual.stem.pool") == "visual 1: stem"
    assert classify("skeleton.person_units.5.tcn.2") == "ST-GCN 6"
    assert classify("skeleton.shared_units.0.gcn") == "ST-GCN 7"
    assert classify("skeleton.data_bn") == "skeleton data BN"
    assert classify("attention5.linear") == "attention 2 (res5, ST-GCN 9)"
    assert classify("visual.fc") == classify("") == "heads, fusion"
    assert classify(None) == OTHER


def test_runtime_names_take_the_part_of_their_longest_graph_name_prefix(tmp_path):
    conv = helper.make_node("Conv", ["x", "w"], ["relu_16"], name="node_Conv_8")
    conv.metadata_props.add(key="pkg.torch.onnx.name_scopes", value="['', 'visual.res3.0', 'c']")
    mm = helper.make_node("MatMul", ["relu_16", "m"], ["relu_1"], name="node_matmul")
    scopes = "['', 'skeleton.person_units.3.gcn', 'mm']"
    mm.metadata_props.add(key="pkg.torch.onnx.name_scopes", value=scopes)
    graph = helper.make_graph(
        [conv, mm],
        "g",
        [helper.make_tensor_value_info("x", TensorProto.FLOAT, [1, 4, 8, 8])],
        [helper.make_tensor_value_info("relu_1", TensorProto.FLOAT, None)],
        [
            onnx.numpy_helper.from_array(np.zeros((8, 4, 1, 1), np.float32), "w"),
            onnx.numpy_helper.from_array(np.zeros((8, 8), np.float32), "m"),
        ],
    )
    path = tmp_path / "g.onnx"
    onnx.save(helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)]), path)
    parts = PartMap(path)
    assert parts.part("node_Conv_8/WithoutBiases") == "visual 3: res3"
    assert parts.part("relu_16_QuantizeLinear") == "visual 3: res3"  # not relu_1's part
    assert parts.part("node_matmul_f32_u8_node_view_9") == "ST-GCN 4"
    assert parts.part("relu_1") == "ST-GCN 4"
    assert parts.part("node_Conv_81") == OTHER  # a prefix must end at a name boundary


def test_macs_of_a_conv_and_a_matmul_are_counted_from_graph_shapes(tmp_path):
    w = onnx.numpy_helper.from_array(np.zeros((8, 4, 3, 3), np.float32), "w")
    m = onnx.numpy_helper.from_array(np.zeros((8 * 6 * 6, 5), np.float32), "m")
    shape = helper.make_tensor("s", TensorProto.INT64, [2], [1, 8 * 6 * 6])
    graph = helper.make_graph(
        [
            helper.make_node("Conv", ["x", "w"], ["c"], name="/visual/res2/Conv"),
            helper.make_node("Reshape", ["c", "s"], ["r"], name="/Reshape"),
            helper.make_node("MatMul", ["r", "m"], ["y"], name="/visual/fc/MatMul"),
        ],
        "g",
        [helper.make_tensor_value_info("x", TensorProto.FLOAT, ["B", 4, 8, 8])],
        [helper.make_tensor_value_info("y", TensorProto.FLOAT, None)],
        [w, m, shape],
    )
    path = tmp_path / "g.onnx"
    onnx.save(helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)]), path)
    macs = count_macs(path)  # no exporter metadata here: every node is unattributed
    assert macs["by_op"] == {"Conv": 8 * 6 * 6 * 4 * 9, "MatMul": 8 * 6 * 6 * 5}
    assert macs["by_part"] == {OTHER: macs["total"]}
    assert macs["total"] == 8 * 6 * 6 * 4 * 9 + 8 * 6 * 6 * 5


def test_min_conv_channels_zero_quantises_the_stem_too(tmp_path):
    w = onnx.numpy_helper.from_array(np.zeros((8, 3, 7, 7), np.float32), "w")
    graph = helper.make_graph(
        [helper.make_node("Conv", ["x", "w"], ["y"], name="stem")],
        "g",
        [helper.make_tensor_value_info("x", TensorProto.FLOAT, [1, 3, 16, 16])],
        [helper.make_tensor_value_info("y", TensorProto.FLOAT, None)],
        [w],
    )
    path = tmp_path / "g.onnx"
    onnx.save(helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)]), path)
    assert _float_nodes(path) == ["stem"]  # the default keeps 3-channel convs float
    assert _float_nodes(path, min_conv_channels=0) == []


def test_levers_are_timed_in_rotated_rounds_and_report_median_clips_per_s():
    from edge.train.profile import _interleave

    order: list[str] = []
    units = {
        key: ((lambda key=key: order.append(key)), clips, {"info": key})
        for key, clips in (("a", 1), ("b", 2), ("c", 4))
    }
    levers = [{"lever": "a"}, {"lever": "b"}, {"lever": "c"}, {"lever": "x", "error": "no"}]
    _interleave(levers, units, rounds=3)
    assert order[:3] == ["a", "b", "c"]  # the warm-up
    assert order[3:] == ["a", "b", "c", "b", "c", "a", "c", "a", "b"]
    for entry in levers[:3]:
        assert len(entry["clips_per_s_rounds"]) == 3 and entry["info"] == entry["lever"]
        assert entry["clips_per_s"] == pytest.approx(
            entry["clips_per_unit"] / (entry["ms_per_unit"] / 1e3)
        )
    assert levers[2]["clips_per_unit"] == 4
    assert "clips_per_s" not in levers[3]


def test_int8_ceiling_runs_an_int8_kernel():
    from edge.train.profile import int8_matmul_ceiling

    ceiling = int8_matmul_ceiling(threads=1, size=128, calls=2)
    assert ceiling["int8"] and ceiling["exec_types"]
    assert ceiling["gops"] >= ceiling["gops_call"] > 0


def test_levers_are_paired_with_the_reference_round_by_round():
    from edge.train.profile import _pair

    levers = [
        {"lever": "ov-int8", "clips_per_s_rounds": [2.0, 4.0, 8.0]},
        {"lever": "b", "clips_per_s_rounds": [3.0, 2.0, 12.0]},
        {"lever": "c", "error": "no"},
    ]
    _pair(levers, "ov-int8")
    assert levers[1]["paired_vs_ov-int8"] == pytest.approx(1.5)
    assert levers[1]["faster_than_ov-int8_rounds"] == "2/3"
    assert levers[0]["paired_vs_ov-int8"] == 1.0
    assert "paired_vs_ov-int8" not in levers[2]


def test_int8_all_profiles_the_model_with_every_conv_int8_stem_included(model_dir, capsys):
    report = _report(model_dir, capsys, "--int8-all")
    assert report["onnx"] == "tiny-int8-all/fusion/tiny/model.int8.onnx"
    manifest = json.loads((model_dir / "tiny-int8-all/fusion/tiny/model.int8.json").read_text())
    assert manifest["quantization"]["min_conv_channels"] == 0
    float_nodes = manifest["quantization"]["float_nodes"]
    assert not any("Conv" in n for n in float_nodes) and any("softmax" in n for n in float_nodes)
    stem = next(p for p in report["profile"]["parts"] if p["part"] == "visual 1: stem")
    assert stem["ms_by_precision"].get("int8", 0) > 0


def test_export_refuses_min_conv_channels_without_int8(tmp_path):
    import argparse

    from edge.errors import ConfigError
    from hrc.commands import export

    parser = argparse.ArgumentParser()
    export.register(parser.add_subparsers())
    args = parser.parse_args(
        ["export", "--model", "fusion", "--out", str(tmp_path), "--int8-min-conv-channels", "0"]
    )
    with pytest.raises(ConfigError, match="only used with --int8"):
        args.func(args)
