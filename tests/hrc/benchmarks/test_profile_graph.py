"""Network parts and multiply-adds read from an ONNX graph (no model is run)."""

from __future__ import annotations

import numpy as np
import onnx
from onnx import TensorProto, helper

from hrc.benchmarks.profile_graph import OTHER, PartMap, classify, count_macs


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
