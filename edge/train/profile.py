"""``hrc bench profile``: where one network's time goes, per layer, from the runtime's own counters.

OpenVINO: the compiled model's profiling counters (``ov::enable_profiling``, key ``PERF_COUNT``)
read with ``InferRequest.get_profiling_info()`` after every call: per executed node its wall
time, its type and its exec type (the kernel, e.g. ``brgconv_avx512_amx_I8`` ran int8 on AMX,
``..._bf16`` / ``..._f32`` float). onnxruntime: ``SessionOptions.enable_profiling`` and the
JSON trace it writes (one ``Node`` event per kernel, its input dtypes tell int8 from fp32).

Nodes are grouped by network part from their names (the exporter names every node after its
torch module: ``/visual/res3/...``, ``/skeleton/person_units.2/...``, ``/attention4/...``) and
by op type; per group the median ms per clip over the timed calls, its share, and the ms per
precision. The GOP per clip is counted from the ONNX graph itself (2 x the multiply-adds of
every Conv / MatMul / Gemm, shapes from ONNX shape inference at batch 1).

With ``--levers`` the same run also measures, one after the other in this process (ratios
between rows are meaningful; absolute numbers are this box's): torch eager fp32, the int8
model with every convolution quantised, OpenVINO's THROUGHPUT hint with two asynchronous infer
requests, batch 2 and 4, onnxruntime int8, the onnxruntime OpenVINO execution provider (in a
separate interpreter, ``--ortov-python``) and an int8 matrix-multiply ceiling on OpenVINO.

    hrc bench profile --model fusion --variant full --levers --json
"""

from __future__ import annotations

import argparse
import json
import os
import re
import statistics
import subprocess
import sys
import tempfile
import time
from collections import defaultdict
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["PartMap", "classify", "count_macs", "exec_precision", "main", "run_profile"]

Inputs = Mapping[str, np.ndarray]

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


def exec_precision(exec_type: str) -> str:
    """int8 / bf16 / fp32 / fp16 from an OpenVINO exec type (``jit_avx512_amx_I8``,
    ``brgconv_avx512_amx_bf16``, ``ref_any_f32``, ``undef``: its last ``_`` token)."""
    token = exec_type.rsplit("_", 1)[-1].lower()
    return {"i8": "int8", "u8": "int8", "bf16": "bf16", "f32": "fp32", "fp32": "fp32"}.get(
        token, {"f16": "fp16", "fp16": "fp16"}.get(token, token or "unknown")
    )


# -- the work in the graph ---------------------------------------------------------------------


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


# -- per-node profiles -------------------------------------------------------------------------


def _aggregate(
    per_call: list[list[dict[str, Any]]], walls: list[float], batch: int, parts: PartMap
) -> dict[str, Any]:
    """Medians over calls: per node, then summed per part and per op type (ms per clip)."""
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
        info["ms"] = statistics.median(times[key]) / batch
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
        "wall_ms_per_clip": statistics.median(walls) * 1e3 / batch,
        "nodes_ms_per_clip": total,
        "node_sum_ms_per_clip_median": statistics.median(node_sums),
        "parts": table("part", PART_ORDER),
        "op_types": table("type"),
        "top_nodes": sorted(nodes.values(), key=lambda n: -n["ms"])[:25],
    }


def _ov_rows(request: Any) -> list[dict[str, Any]]:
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


def _ov_compile(
    path: Path, inputs: Inputs, threads: int, precision: str, *, profiling: bool, hint: str
) -> Any:
    from edge.inference.openvino import _core

    core = _core()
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
    compiled = _ov_compile(path, inputs, threads, precision, profiling=True, hint="LATENCY")
    request = compiled.create_infer_request()
    batch = next(iter(inputs.values())).shape[0]
    request.infer(dict(inputs))
    per_call, walls = [], []
    for _ in range(calls):
        start = time.perf_counter()
        request.infer(dict(inputs))
        walls.append(time.perf_counter() - start)
        per_call.append(_ov_rows(request))
    out = _aggregate(per_call, walls, batch, parts)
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
    return _aggregate(runs[1:], walls, batch, parts) | {"inference_precision": "as in the graph"}


# -- levers ------------------------------------------------------------------------------------


Unit = tuple[Callable[[], Any], int, dict[str, Any]]  # (one timed unit, clips in it, info)


def _ov_unit(
    path: Path,
    inputs: Inputs,
    threads: int,
    precision: str,
    hint: str = "LATENCY",
    requests: int = 1,
) -> Unit:
    """One call on one infer request (LATENCY), or ``requests`` calls kept in flight by an
    AsyncInferQueue under the THROUGHPUT hint (OpenVINO picks its streams)."""
    import openvino as ov

    compiled = _ov_compile(path, inputs, threads, precision, profiling=False, hint=hint)
    feed = dict(inputs)
    batch = next(iter(inputs.values())).shape[0]
    info = {
        "streams": int(compiled.get_property("NUM_STREAMS")),
        "optimal_requests": int(compiled.get_property("OPTIMAL_NUMBER_OF_INFER_REQUESTS")),
        "requests": requests,
        "batch": batch,
    }
    if hint == "LATENCY":
        request = compiled.create_infer_request()
        return (lambda: request.infer(feed)), batch, info
    queue = ov.AsyncInferQueue(compiled, requests)

    def unit() -> None:
        for _ in range(requests):
            queue.start_async(feed)
        queue.wait_all()

    return unit, batch * requests, info


def _ort_unit(path: Path, inputs: Inputs, threads: int) -> Unit:
    from edge.train.quantize import ort_session

    session = ort_session(path, threads)
    feed = dict(inputs)
    return (lambda: session.run(None, feed)), next(iter(inputs.values())).shape[0], {}


def _torch_unit(name: str, variant: str, inputs: Inputs, threads: int) -> Unit:
    import torch

    from edge.nets.registry import net_spec

    torch.set_num_threads(threads)
    model = net_spec(name, variant).build_seeded(0)
    args = [torch.from_numpy(a) for a in inputs.values()]

    def unit() -> Any:
        with torch.inference_mode():
            return model(*args)

    return unit, len(args[0]), {}


def _interleave(levers: list[dict[str, Any]], units: dict[str, Unit], rounds: int) -> None:
    """Warm every unit once, then ``rounds`` rounds that time each unit once, the order
    rotated every round: on a shared box the load drifts over minutes, and interleaving
    puts every lever under the same drift, so their ratios hold even where their absolute
    numbers do not. Per lever the median clips/s over the rounds."""
    keys = list(units)
    for key in keys:
        units[key][0]()
    times: dict[str, list[float]] = {k: [] for k in keys}
    for r in range(rounds):
        for key in keys[r % len(keys) :] + keys[: r % len(keys)]:
            start = time.perf_counter()
            units[key][0]()
            times[key].append(time.perf_counter() - start)
    for entry in levers:
        if entry["lever"] in times:
            seconds = statistics.median(times[entry["lever"]])
            clips = units[entry["lever"]][1]
            entry |= units[entry["lever"]][2]
            entry["ms_per_unit"] = seconds * 1e3
            entry["clips_per_unit"] = clips
            entry["clips_per_s"] = clips / seconds
            entry["clips_per_s_rounds"] = [clips / t for t in times[entry["lever"]]]


_ORTOV_PROBE = Path(__file__).with_name("ortov_probe.py")


def _ortov(python: str, path: Path, inputs: Inputs, threads: int, calls: int) -> dict:
    """The onnxruntime OpenVINO EP, in another interpreter (its package installs the module
    ``onnxruntime`` too, so it never shares an environment with the CPU build)."""
    with tempfile.TemporaryDirectory(prefix="hrc-ortov-") as tmp:
        npz = Path(tmp) / "inputs.npz"
        np.savez(npz, **dict(inputs))
        cmd = [python, str(_ORTOV_PROBE), str(path), str(npz), str(threads), str(calls)]
        done = subprocess.run(cmd, capture_output=True, text=True, timeout=900, check=False)
    if done.returncode != 0:
        return {"error": (done.stderr or done.stdout).strip()[-400:]}
    result = json.loads(done.stdout.strip().splitlines()[-1])
    result["clips_per_s"] = next(iter(inputs.values())).shape[0] * 1e3 / result["ms_per_call"]
    return result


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
        compiled = _ov_compile(path, x, threads, "int8", profiling=True, hint="LATENCY")
    request = compiled.create_infer_request()
    request.infer(x)
    best, best_node, exec_types = float("inf"), float("inf"), set()
    for _ in range(calls):
        start = time.perf_counter()
        request.infer(x)
        best = min(best, time.perf_counter() - start)
        rows = [r for r in _ov_rows(request) if r["type"].startswith(("FullyConnected", "MatMul"))]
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


# -- the run -----------------------------------------------------------------------------------


def _load() -> list[float]:
    return [round(x, 2) for x in os.getloadavg()]


def _inputs(name: str, variant: str, batch: int) -> dict[str, np.ndarray]:
    from edge.nets.registry import net_spec
    from edge.train.quantize import synthetic_inputs

    example = net_spec(name, variant).example_inputs(batch=1)
    shapes = {k: tuple(v.shape[1:]) for k, v in example.items()}
    dtypes = {k: str(v.numpy().dtype) for k, v in example.items()}
    return synthetic_inputs(shapes, batch, seed=2, dtypes=dtypes)


def _profile(
    backend: str, path: Path, inputs: Inputs, args: argparse.Namespace, parts: PartMap
) -> dict[str, Any]:
    if backend == "openvino":
        return profile_openvino(
            path,
            inputs,
            threads=args.threads,
            precision=args.precision,
            calls=args.calls,
            parts=parts,
        )
    return profile_onnxruntime(path, inputs, threads=args.threads, calls=args.calls, parts=parts)


def _run_levers(
    args: argparse.Namespace, fp32: Path, int8: Path | None, int8_all: Path | None
) -> list[dict[str, Any]]:
    name, variant, threads = args.model, args.variant, args.threads
    one = _inputs(name, variant, 1)
    plan: list[tuple[str, str, Callable[[], Unit]]] = [
        ("torch-fp32", "torch eager fp32", lambda: _torch_unit(name, variant, one, threads)),
        (
            "ov-bf16",
            "OpenVINO, fp32 graph, bf16 hint",
            lambda: _ov_unit(fp32, one, threads, "bf16"),
        ),
    ]
    if int8 is not None:
        plan += [
            (
                "ov-int8",
                "OpenVINO int8 QDQ (default quantisation: stem and 3-channel convs "
                "float), LATENCY, 1 request",
                lambda: _ov_unit(int8, one, threads, "int8"),
            ),
            (
                "ov-int8-throughput",
                "as ov-int8, THROUGHPUT hint, 2 async requests",
                lambda: _ov_unit(int8, one, threads, "int8", "THROUGHPUT", 2),
            ),
            (
                "ov-int8-batch2",
                "as ov-int8, batch 2 (2 cameras per call)",
                lambda: _ov_unit(int8, _inputs(name, variant, 2), threads, "int8"),
            ),
            (
                "ov-int8-batch4",
                "as ov-int8, batch 4 (4 cameras per call)",
                lambda: _ov_unit(int8, _inputs(name, variant, 4), threads, "int8"),
            ),
            (
                "ov-int8-throughput-batch2",
                "as ov-int8, batch 2, THROUGHPUT, 2 async requests",
                lambda: _ov_unit(int8, _inputs(name, variant, 2), threads, "int8", "THROUGHPUT", 2),
            ),
            (
                "ort-int8",
                "onnxruntime CPU EP, the same int8 QDQ file",
                lambda: _ort_unit(int8, one, threads),
            ),
        ]
    if int8_all is not None:
        plan.append(
            (
                "ov-int8-all",
                "OpenVINO int8 QDQ, every conv quantised (stem too), LATENCY",
                lambda: _ov_unit(int8_all, one, threads, "int8"),
            )
        )
    levers: list[dict[str, Any]] = []
    units: dict[str, Unit] = {}
    for key, what, make in plan:
        entry: dict[str, Any] = {"lever": key, "what": what}
        try:
            units[key] = make()
        except Exception as exc:  # a lever that cannot run here is reported, not fatal
            entry["error"] = f"{type(exc).__name__}: {exc}"[:400]
        levers.append(entry)
    load_before = _load()
    _interleave(levers, units, args.calls)
    _pair(levers, "ov-int8")
    for entry in levers:
        if entry["lever"] in units:
            entry["loadavg_before"], entry["loadavg_after"] = load_before, _load()
    if args.ortov_python:
        # Another interpreter: not interleaved; ov-int8 is timed again right before and
        # after it, so it can be compared with what the same window gave OpenVINO itself.
        for path, label in ((int8, "ortov-int8"), (int8_all, "ortov-int8-all")):
            if path is None:
                continue
            entry = {
                "lever": label,
                "what": f"onnxruntime-openvino EP, {path.parent.name} "
                "int8 QDQ (separate venv, not interleaved)",
                "loadavg_before": _load(),
            }
            ref = units.get("ov-int8")
            try:
                entry |= _ortov(args.ortov_python, path, one, threads, args.calls)
            except Exception as exc:  # reported, not fatal
                entry["error"] = f"{type(exc).__name__}: {exc}"[:400]
            if ref is not None:
                entry["ov_int8_same_window_clips_per_s"] = _rate(ref, args.calls)
            entry["loadavg_after"] = _load()
            levers.append(entry)
    return levers


def _pair(levers: list[dict[str, Any]], reference: str) -> None:
    """Per lever its clips/s over the reference's in the same round: the median of those
    ratios and in how many rounds it was faster (the shared box's load moves clips/s by 2-5x
    between rounds, far more than any lever does)."""
    ref = next((e for e in levers if e["lever"] == reference and "clips_per_s_rounds" in e), None)
    if ref is None:
        return
    for entry in levers:
        rounds = entry.get("clips_per_s_rounds")
        if rounds is None:
            continue
        ratios = [a / b for a, b in zip(rounds, ref["clips_per_s_rounds"], strict=True)]
        entry[f"paired_vs_{reference}"] = statistics.median(ratios)
        entry[f"faster_than_{reference}_rounds"] = f"{sum(r > 1 for r in ratios)}/{len(ratios)}"


def _rate(unit: Unit, calls: int) -> float:
    times = []
    for _ in range(calls):
        start = time.perf_counter()
        unit[0]()
        times.append(time.perf_counter() - start)
    return unit[1] / statistics.median(times)


def run_profile(args: argparse.Namespace) -> dict[str, Any]:
    """The JSON-able report of ``hrc bench profile`` for parsed ``args``."""
    from edge.train.bench import _cpu, ensure_exports

    report: dict[str, Any] = {
        "model": args.model,
        "variant": args.variant,
        "backend": args.backend,
        "precision": args.precision,
        "int8_all": args.int8_all,
        "threads": args.threads,
        "batch": args.batch,
        "cpu": _cpu(),
        "loadavg_start": _load(),
    }
    with tempfile.TemporaryDirectory(prefix="hrc-profile-") as tmp:
        root = Path(args.model_dir) if args.model_dir else Path(tmp)
        need_int8 = args.precision == "int8" or args.levers
        fp32, int8 = ensure_exports(args.model, args.variant, root / args.variant, int8=need_int8)
        int8_all = None
        if args.levers or args.int8_all:
            _, int8_all = ensure_exports(
                args.model,
                args.variant,
                root / f"{args.variant}-int8-all",
                int8=True,
                int8_min_conv_channels=0,
            )
        macs = count_macs(fp32)
        report["gop_per_clip"] = 2 * macs["total"] / 1e9
        report["gop_by_part"] = {k: 2 * v / 1e9 for k, v in macs["by_part"].items()}
        report["gop_by_op"] = {k: 2 * v / 1e9 for k, v in macs["by_op"].items()}
        report["macs_uncounted_ops"] = macs["uncounted"]
        path = (int8_all if args.int8_all else int8) if args.precision == "int8" else fp32
        assert path is not None
        report["onnx"] = path.relative_to(root).as_posix()
        inputs = _inputs(args.model, args.variant, args.batch)
        prof = _profile(args.backend, path, inputs, args, PartMap(fp32))
        for part in prof["parts"]:
            gop = report["gop_by_part"].get(part["part"], 0.0)
            part["gop_per_clip"] = gop
            part["gops"] = gop / (part["ms"] / 1e3) if part["ms"] > 0 else None
        report["profile"] = prof
        report["clips_per_s"] = 1e3 / prof["wall_ms_per_clip"]
        report["achieved_gops"] = report["gop_per_clip"] * report["clips_per_s"]
        report["loadavg_after_profile"] = _load()
        if args.levers or args.ceiling:
            report["int8_ceiling"] = int8_matmul_ceiling(
                args.threads, args.ceiling_size, calls=args.ceiling_calls
            )
            report["achieved_over_int8_ceiling"] = (
                report["achieved_gops"] / report["int8_ceiling"]["gops"]
            )
        if args.levers:
            report["levers"] = _run_levers(args, fp32, int8, int8_all)
            report["goals"] = _goals(report)
    report["loadavg_end"] = _load()
    return report


def _goals(report: dict[str, Any]) -> dict[str, Any]:
    runs = {r["lever"]: r for r in report["levers"] if "clips_per_s" in r}
    if not runs:
        return {}
    best = max(runs, key=lambda k: runs[k]["clips_per_s"])
    rate = runs[best]["clips_per_s"]
    torch_rate = runs.get("torch-fp32", {}).get("clips_per_s")
    out: dict[str, Any] = {
        "best": best,
        "best_clips_per_s": rate,
        "clips_per_s_goal": 24.0,
        "speedup_vs_torch_fp32": rate / torch_rate if torch_rate else None,
        "speedup_goal": 15.0,
        "best_gops": rate * report["gop_per_clip"],
    }
    if "int8_ceiling" in report:
        out["best_over_int8_ceiling"] = out["best_gops"] / report["int8_ceiling"]["gops"]
    return out


# -- printing ----------------------------------------------------------------------------------


def _fmt_prec(row: dict[str, Any]) -> str:
    total = row["ms"] or 1.0
    parts = sorted(row["ms_by_precision"].items(), key=lambda kv: -kv[1])
    return " ".join(f"{p} {ms / total:.0%}" for p, ms in parts)


def _print(report: dict[str, Any]) -> None:
    prof = report["profile"]
    print(
        f"{report['model']}/{report['variant']} on {report['backend']} {report['precision']} "
        f"({report['onnx']}, float rest {prof['inference_precision']}), batch {report['batch']}, "
        f"{report['threads']} threads, load {report['loadavg_start']}"
    )
    print(
        f"wall {prof['wall_ms_per_clip']:.2f} ms/clip ({report['clips_per_s']:.1f} clips/s), "
        f"nodes {prof['nodes_ms_per_clip']:.2f} ms, {report['gop_per_clip']:.2f} GOP/clip, "
        f"{report['achieved_gops']:.0f} GOP/s"
    )
    print(f"\n{'part':<34} {'ms':>8} {'share':>6} {'GOP':>7}  precision (share of its ms)")
    for row in prof["parts"]:
        print(
            f"{row['part']:<34} {row['ms']:>8.2f} {row['share']:>6.1%} "
            f"{row['gop_per_clip']:>7.2f}  {_fmt_prec(row)}"
        )
    print(f"\n{'op type':<34} {'ms':>8} {'share':>6} {'nodes':>5}  exec types")
    for row in prof["op_types"]:
        execs = ", ".join(sorted(row["exec"]))[:80]
        print(
            f"{row['type']:<34} {row['ms']:>8.2f} {row['share']:>6.1%} {row['nodes']:>5}  {execs}"
        )
    if "int8_ceiling" in report:
        c = report["int8_ceiling"]
        print(
            f"\nint8 matmul {c['size']}^3 ceiling on OpenVINO: {c['gops']:.0f} GOP/s "
            f"({', '.join(c['exec_types'])}); this profile reached "
            f"{report['achieved_over_int8_ceiling']:.1%} of it"
        )
    for lever in report.get("levers", []):
        if "error" in lever:
            print(f"  {lever['lever']:<26} failed: {lever['error'][:200]}")
        else:
            paired = lever.get("paired_vs_ov-int8")
            paired_text = "" if paired is None else f"  x{paired:.2f} of ov-int8 (paired)"
            print(
                f"  {lever['lever']:<26} {lever['clips_per_s']:>8.1f} clips/s{paired_text}  "
                f"load {lever['loadavg_before']}"
            )
    if report.get("goals"):
        print(f"goals: {report['goals']}")
    print(f"load at the end: {report['loadavg_end']}")


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="hrc bench profile", description=__doc__.split("\n\n")[0])
    # The parts table knows the fusion network's modules; other nets would be all "other".
    p.add_argument("--model", default="fusion", choices=["fusion"])
    p.add_argument("--variant", default="full")
    p.add_argument("--backend", default="openvino", choices=["openvino", "onnxruntime"])
    p.add_argument("--precision", default="int8", choices=["int8", "bf16", "fp32"])
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--batch", type=int, default=1, help="clips per call of the profile")
    p.add_argument("--calls", type=int, default=5, help="timed calls per measurement (medians)")
    p.add_argument("--levers", action="store_true", help="also measure the levers (see above)")
    p.add_argument(
        "--int8-all",
        action="store_true",
        help="with --precision int8: profile the model with every conv quantised "
        "(hrc export --int8-min-conv-channels 0; exported into DIR/VARIANT-int8-all/)",
    )
    p.add_argument("--ceiling", action="store_true", help="measure the int8 matmul ceiling")
    p.add_argument("--ceiling-size", type=int, default=4096)
    p.add_argument(
        "--ceiling-calls",
        type=int,
        default=5,
        help="matmul calls of the ceiling, the best counts (more find quieter slices)",
    )
    p.add_argument(
        "--ortov-python",
        help="python of a separate venv with onnxruntime-openvino, for its lever row",
    )
    p.add_argument("--model-dir", help="reuse/keep exports in DIR/VARIANT/ (default: temp dir)")
    p.add_argument("--json", action="store_true", help="print one JSON report instead")
    return p


def main(argv: list[str]) -> int:
    args = _parser().parse_args(argv)
    if args.backend == "onnxruntime" and args.precision == "bf16":
        print("onnxruntime's CPU provider has no bf16 path: use fp32 or int8", file=sys.stderr)
        return 2
    try:
        import torch  # noqa: F401
    except ImportError:
        print("hrc bench profile needs the train extra: pip install -e '.[train]'", file=sys.stderr)
        return 2
    report = run_profile(args)
    if args.json:
        print(json.dumps(report, indent=2, default=str))
    else:
        _print(report)
    return 0
