"""The work in a network's ONNX graph, by part (``hrc bench profile``): which network part a
node belongs to, from the torch module scopes the exporter records, and the multiply-adds of
every Conv, MatMul and Gemm at a batch, from ONNX shape inference. Nothing here runs a model.
"""

from __future__ import annotations

import re
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["OTHER", "PART_ORDER", "PartMap", "classify", "count_macs"]

#: (pattern on the torch module path of a node, part), first match wins; the table's order.
_PARTS: tuple[tuple[str, str], ...] = (
    (r"^pixels", "pixels (normalise)"),
    (r"^visual\.stem", "visual 1: stem"),
    *((rf"^visual\.res{i}", f"visual {i}: res{i}") for i in range(2, 6)),
    *((rf"^skeleton\.person_units\.{i}\b", f"ST-GCN {i + 1}") for i in range(6)),
    *((rf"^skeleton\.shared_units\.{i}\b", f"ST-GCN {i + 7}") for i in range(3)),
    (r"^attention4", "attention 1 (res4, ST-GCN 6)"),
    (r"^attention5", "attention 2 (res5, ST-GCN 9)"),
    (r"^(visual|skeleton)\.fc|^$", "heads, fusion"),
    (r"^skeleton", "skeleton data BN"),
    (r"^visual", "visual 1: stem"),
)
_PART_RES = tuple((re.compile(p), part) for p, part in _PARTS)
OTHER = "other (unattributed)"
PART_ORDER = (*dict.fromkeys(part for _, part in _PARTS), OTHER)


def classify(module_path: str | None) -> str:
    """The network part of a torch module path (``visual.res3.1.conv2``,
    ``skeleton.person_units.2.gcn``, ``""`` for the top level: pooling, the late fusion's
    add and softmax, the reshapes between streams); ``OTHER`` for None."""
    if module_path is None:
        return OTHER
    for pattern, part in _PART_RES:
        if pattern.search(module_path):
            return part
    return OTHER


class PartMap:
    """Runtime node name -> network part, from the exporter's metadata in the fp32 ONNX file.

    torch's dynamo exporter records each node's module scopes (``pkg.torch.onnx.name_scopes``)
    but names nodes after ops (``node_Conv_811``, tensors ``relu_16``). The quantiser keeps
    those names and adds ``<tensor>_QuantizeLinear``; OpenVINO names a fused node after its
    first op (``node_linear/WithoutBiases/DequantizationMultiply``) and a reorder after the
    tensor it converts (``node_matmul_2_f32_u8_node_view_9``); onnxruntime appends ``_quant``
    and the like. So a runtime name takes the part of its longest prefix that is a node or
    tensor name of the graph (ending at a non-alphanumeric character): a reorder or a
    quantise step counts toward the layer that produced its input."""

    def __init__(self, onnx_path: Path) -> None:
        import ast

        import onnx

        graph = onnx.load(str(onnx_path), load_external_data=False).graph
        self._paths: dict[str, str] = {}
        for node in graph.node:
            meta = {p.key: p.value for p in node.metadata_props}
            scopes = meta.get("pkg.torch.onnx.name_scopes")
            if scopes is None:
                continue
            names = ast.literal_eval(scopes)
            path = names[-2] if len(names) > 1 else ""
            for key in (node.name, *node.output):
                if key:
                    self._paths.setdefault(key, path)

    def module_path(self, name: str) -> str | None:
        for end in range(len(name), 0, -1):
            if end < len(name) and name[end].isalnum():
                continue
            path = self._paths.get(name[:end])
            if path is not None:
                return path
        return None

    def part(self, name: str) -> str:
        return classify(self.module_path(name))


def count_macs(onnx_path: Path, batch: int = 1) -> dict[str, Any]:
    """Multiply-adds of every Conv, ConvTranspose-free MatMul and Gemm of the (fp32) ONNX
    graph at ``batch``, from ONNX shape inference: ``{"total": n, "by_part": {...},
    "by_op": {...}, "uncounted": [op types with weights we do not count]}``."""
    import onnx
    from onnx import shape_inference

    model = onnx.load(str(onnx_path))
    for port in model.graph.input:
        dims = port.type.tensor_type.shape.dim
        if dims and not dims[0].HasField("dim_value"):
            dims[0].dim_value = batch
    parts = PartMap(onnx_path)
    model = shape_inference.infer_shapes(model)
    shapes: dict[str, list[int]] = {}
    for vi in (*model.graph.value_info, *model.graph.input, *model.graph.output):
        dims = vi.type.tensor_type.shape.dim
        if all(d.HasField("dim_value") for d in dims):
            shapes[vi.name] = [d.dim_value for d in dims]
    for init in model.graph.initializer:
        shapes[init.name] = list(init.dims)
    by_part: dict[str, int] = defaultdict(int)
    by_op: dict[str, int] = defaultdict(int)
    unknown: set[str] = set()
    for node in model.graph.node:
        out = shapes.get(node.output[0]) if node.output else None
        if node.op_type == "Conv" and out is not None and node.input[1] in shapes:
            macs = int(np.prod(out)) * int(np.prod(shapes[node.input[1]][1:]))
        elif node.op_type == "MatMul" and out is not None and node.input[0] in shapes:
            macs = int(np.prod(out)) * shapes[node.input[0]][-1]
        elif node.op_type == "Gemm" and out is not None and node.input[0] in shapes:
            a = shapes[node.input[0]]
            trans_a = next((at.i for at in node.attribute if at.name == "transA"), 0)
            macs = int(np.prod(out)) * (a[0] if trans_a else a[-1])
        else:
            if node.op_type in ("Conv", "MatMul", "Gemm", "Einsum", "ConvTranspose"):
                unknown.add(node.op_type)
            continue
        by_part[parts.part(node.name)] += macs
        by_op[node.op_type] += macs
    return {
        "total": sum(by_part.values()),
        "by_part": dict(by_part),
        "by_op": dict(by_op),
        "uncounted": sorted(unknown),
    }
