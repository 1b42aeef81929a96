"""Where a network's time goes, per layer, from the runtime's own counters (``hrc bench
profile``): OpenVINO's profiling counters (``PERF_COUNT``, ``InferRequest.profiling_info``
after every call) and onnxruntime's profiling trace (one ``Node`` event per kernel), both
aggregated to medians per node, per network part and per op type; and an int8 matrix-multiply
ceiling on OpenVINO.
"""

from __future__ import annotations

import json
import tempfile
import time
from collections import defaultdict
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from hrc.benchmarks import common
from hrc.benchmarks.profile_graph import PART_ORDER, PartMap

__all__ = [
    "Inputs",
    "aggregate",
    "exec_precision",
    "int8_matmul_ceiling",
    "ov_compile",
    "ov_rows",
    "profile_onnxruntime",
    "profile_openvino",
]

Inputs = Mapping[str, np.ndarray]


def exec_precision(exec_type: str) -> str:
    """int8 / bf16 / fp32 / fp16 from an OpenVINO exec type (``jit_avx512_amx_I8``,
    ``brgconv_avx512_amx_bf16``, ``ref_any_f32``, ``undef``: its last ``_`` token)."""
    token = exec_type.rsplit("_", 1)[-1].lower()
    return {"i8": "int8", "u8": "int8", "bf16": "bf16", "f32": "fp32", "fp32": "fp32"}.get(
        token, {"f16": "fp16", "fp16": "fp16"}.get(token, token or "unknown")
    )


def aggregate(
    per_call: list[list[dict[str, Any]]], walls: list[float], batch: int, parts: PartMap
) -> dict[str, Any]:
    """Medians (nearest rank) over calls: per node, then summed per part and per op type (ms
    per clip)."""
    nodes: dict[str, dict[str, Any]] = {}
    times: dict[str, list[float]] = defaultdict(list)
    for call in per_call:
        seen: dict[str, float] = defaultdict(float)
        for row in call:
            key = row["name"]
            seen[key] += row["ms"]
            nodes.setdefault(key, {k: v for k, v in row.items() if k != "ms"})
        for key, ms in seen.items():
            times[key].append(ms)
    for key, info in nodes.items():
        info["ms"] = common.percentile(times[key], 0.5) / batch
        info["part"] = parts.part(key)
    node_sums = [sum(r["ms"] for r in call) / batch for call in per_call]
    total = sum(n["ms"] for n in nodes.values())

    def table(key: str, order: tuple[str, ...] = ()) -> list[dict[str, Any]]:
        groups: dict[str, dict[str, Any]] = {}
        for n in nodes.values():
            g = groups.setdefault(
                n[key], {key: n[key], "ms": 0.0, "nodes": 0, "ms_by_precision": {}, "exec": {}}
            )
            g["ms"] += n["ms"]
            g["nodes"] += 1
            prec = g["ms_by_precision"]
            prec[n["precision"]] = prec.get(n["precision"], 0.0) + n["ms"]
            g["exec"][n["exec_type"]] = g["exec"].get(n["exec_type"], 0) + 1
        rows = list(groups.values())
        rank = {name: i for i, name in enumerate(order)}
        rows.sort(key=lambda g: (rank.get(g[key], len(rank)), -g["ms"]))
        for g in rows:
            g["share"] = g["ms"] / total if total else 0.0
        return rows

    return {
        "calls": len(per_call),
        "wall_ms_per_clip": common.percentile(walls, 0.5) * 1e3 / batch,
        "nodes_ms_per_clip": total,
        "node_sum_ms_per_clip_median": common.percentile(node_sums, 0.5),
        "parts": table("part", PART_ORDER),
        "op_types": table("type"),
        "top_nodes": sorted(nodes.values(), key=lambda n: -n["ms"])[:25],
    }


def ov_rows(request: Any) -> list[dict[str, Any]]:
    """The executed nodes of an OpenVINO infer request's last call: name, type, exec type,
    its precision and its wall ms."""
    rows = []
    for info in request.profiling_info:
        if str(info.status).rsplit(".", 1)[-1] != "EXECUTED":
            continue
        rows.append(
            {
                "name": info.node_name,
                "type": info.node_type,
                "exec_type": info.exec_type,
                "precision": exec_precision(info.exec_type),
                "ms": info.real_time.total_seconds() * 1e3,
            }
        )
    return rows


def ov_compile(
    path: Path, inputs: Inputs, threads: int, precision: str, *, profiling: bool, hint: str
) -> Any:
    """The ONNX file at ``path`` compiled for OpenVINO's CPU at the static shapes of
    ``inputs``, with ``threads``, the performance ``hint`` (LATENCY: one stream) and, for
    fp32/bf16, that inference precision; ``profiling`` turns the per-node counters on."""
    from edge.inference.openvino import openvino_core

    core = openvino_core()
    network = core.read_model(str(path))
    # A static batch lets OpenVINO plan its kernels (as `hrc bench models` does).
    network.reshape({name: list(array.shape) for name, array in inputs.items()})
    config: dict[str, Any] = {
        "INFERENCE_NUM_THREADS": threads,
        "PERFORMANCE_HINT": hint,
        "ENABLE_CPU_PINNING": False,
        "PERF_COUNT": profiling,  # ov::enable_profiling
    }
    if hint == "LATENCY":
        config["NUM_STREAMS"] = 1
    # int8: the QDQ model with OpenVINO's own choice for the float rest (bf16 on AMX).
    if precision in ("fp32", "bf16"):
        config["INFERENCE_PRECISION_HINT"] = {"fp32": "f32", "bf16": "bf16"}[precision]
    return core.compile_model(network, "CPU", config)


def profile_openvino(
    path: Path, inputs: Inputs, *, threads: int, precision: str, calls: int, parts: PartMap
) -> dict[str, Any]:
    compiled = ov_compile(path, inputs, threads, precision, profiling=True, hint="LATENCY")
    request = compiled.create_infer_request()
    batch = next(iter(inputs.values())).shape[0]
    request.infer(dict(inputs))
    per_call, walls = [], []
    for _ in range(calls):
        start = time.perf_counter()
        request.infer(dict(inputs))
        walls.append(time.perf_counter() - start)
        per_call.append(ov_rows(request))
    out = aggregate(per_call, walls, batch, parts)
    out["inference_precision"] = str(compiled.get_property("INFERENCE_PRECISION_HINT"))
    return out


def profile_onnxruntime(
    path: Path, inputs: Inputs, *, threads: int, calls: int, parts: PartMap
) -> dict[str, Any]:
    import onnxruntime as ort

    with tempfile.TemporaryDirectory(prefix="hrc-ortprof-") as tmp:
        options = ort.SessionOptions()
        options.intra_op_num_threads = threads
        options.inter_op_num_threads = 1
        options.enable_profiling = True
        options.profile_file_prefix = str(Path(tmp) / "ort")
        session = ort.InferenceSession(str(path), options, providers=["CPUExecutionProvider"])
        session.run(None, dict(inputs))
        walls = []
        for _ in range(calls):
            start = time.perf_counter()
            session.run(None, dict(inputs))
            walls.append(time.perf_counter() - start)
        trace = json.loads(Path(session.end_profiling()).read_text())
    runs: list[list[dict[str, Any]]] = []
    current: list[dict[str, Any]] = []
    for event in trace:
        if event.get("cat") == "Session" and event.get("name") == "model_run":
            runs.append(current)
            current = []
        elif event.get("cat") == "Node" and event.get("name", "").endswith("_kernel_time"):
            args = event.get("args", {})
            dtypes = [next(iter(d)) for d in args.get("input_type_shape", []) if d]
            int8 = bool(dtypes) and dtypes[0] in ("int8", "uint8")
            op = args.get("op_name", "?")
            current.append(
                {
                    "name": event["name"][: -len("_kernel_time")],
                    "type": op,
                    "exec_type": f"{args.get('provider', '?')}:{op}:{dtypes[0] if dtypes else '?'}",
                    "precision": "int8" if int8 else "fp32",
                    "ms": event["dur"] / 1e3,
                }
            )
    # Node events of a run come before its model_run event; the first run is the warm-up.
    batch = next(iter(inputs.values())).shape[0]
    return aggregate(runs[1:], walls, batch, parts) | {"inference_precision": "as in the graph"}


def int8_matmul_ceiling(threads: int, size: int = 4096, calls: int = 5) -> dict[str, Any]:
    """int8 operations per second of a QDQ ONNX MatMul ``size``^3 on OpenVINO: float input
    -> QuantizeLinear (uint8) -> DequantizeLinear, int8 weights -> DequantizeLinear, MatMul,
    which OpenVINO runs as one int8 FullyConnected (an input of uint8 straight into
    DequantizeLinear is not taken as int8: it ran bf16 here). ``gops``: 2 * size^3 over the
    best time of that node by the profiling counters; ``gops_call``: over the best whole call
    (which also quantises the float input)."""
    import onnx
    from onnx import TensorProto, helper

    rng = np.random.default_rng(0)
    weight = rng.integers(-127, 128, size=(size, size), dtype=np.int8)
    graph = helper.make_graph(
        [
            helper.make_node("QuantizeLinear", ["x", "xs", "xz"], ["xq"]),
            helper.make_node("DequantizeLinear", ["xq", "xs", "xz"], ["xf"]),
            helper.make_node("DequantizeLinear", ["w", "ws"], ["wf"]),
            helper.make_node("MatMul", ["xf", "wf"], ["y"]),
        ],
        "int8_matmul",
        [helper.make_tensor_value_info("x", TensorProto.FLOAT, [size, size])],
        [helper.make_tensor_value_info("y", TensorProto.FLOAT, [size, size])],
        [
            helper.make_tensor("xs", TensorProto.FLOAT, [], [0.02]),
            helper.make_tensor("xz", TensorProto.UINT8, [], [128]),
            helper.make_tensor("ws", TensorProto.FLOAT, [], [0.01]),
            onnx.numpy_helper.from_array(weight, "w"),
        ],
    )
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)])
    x = {"x": rng.standard_normal((size, size), dtype=np.float32)}
    with tempfile.TemporaryDirectory(prefix="hrc-ceil-") as tmp:
        path = Path(tmp) / "matmul.onnx"
        onnx.save(model, str(path))
        compiled = ov_compile(path, x, threads, "int8", profiling=True, hint="LATENCY")
    request = compiled.create_infer_request()
    request.infer(x)
    best, best_node, exec_types = float("inf"), float("inf"), set()
    for _ in range(calls):
        start = time.perf_counter()
        request.infer(x)
        best = min(best, time.perf_counter() - start)
        rows = [r for r in ov_rows(request) if r["type"].startswith(("FullyConnected", "MatMul"))]
        exec_types |= {r["exec_type"] for r in rows}
        if rows:
            best_node = min(best_node, sum(r["ms"] for r in rows) / 1e3)
    ops = 2.0 * size**3
    return {
        "size": size,
        # the faster of the two readings: a ceiling is what the machine can do
        "gops": ops / min(best, best_node) / 1e9,
        "gops_call": ops / best / 1e9,
        "best_ms": best * 1e3,
        "best_node_ms": best_node * 1e3,
        "exec_types": sorted(exec_types),
        "int8": all(exec_precision(e) == "int8" for e in exec_types) and bool(exec_types),
    }
