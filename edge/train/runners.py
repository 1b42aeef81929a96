"""Inference back-ends the model benchmark times, the FLOP counter and the matmul ceiling.

Each runner is built once per (model, variant) and called with a dict of numpy inputs; the
caller times it. Thread counts are set explicitly on every back-end: torch's intra-op pool,
onnxruntime's intra-op threads (inter-op 1), OpenVINO's ``INFERENCE_NUM_THREADS``.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch.utils.flop_counter import FlopCounterMode

from edge.train.quantize import ort_session
from shared.extras import require_extra

__all__ = [
    "RUNTIMES",
    "Runtime",
    "Timing",
    "count_flops",
    "matmul_ceiling",
    "openvino_available",
    "time_calls",
]

Inputs = Mapping[str, np.ndarray]
Runner = Callable[[Inputs], Any]


@dataclass(frozen=True)
class Runtime:
    """One way to run a model: ``make(model, fp32_onnx, int8_onnx, inputs, threads)``."""

    key: str
    backend: str
    precision: str
    make: Callable[[torch.nn.Module, Path, Path | None, Inputs, int], Runner]
    needs_int8: bool = False


def _torch(bf16: bool) -> Callable[..., Runner]:
    def make(model: torch.nn.Module, fp32: Path, int8: Path | None, inputs: Inputs, threads: int):
        torch.set_num_threads(threads)
        names = list(inputs)

        def run(x: Inputs) -> Any:
            args = [torch.from_numpy(x[n]) for n in names]
            with torch.inference_mode(), torch.autocast("cpu", torch.bfloat16, enabled=bf16):
                return model(*args)

        return run

    return make


def _ort(use_int8: bool) -> Callable[..., Runner]:
    def make(model: torch.nn.Module, fp32: Path, int8: Path | None, inputs: Inputs, threads: int):
        session = ort_session(int8 if use_int8 and int8 else fp32, threads)
        return lambda x: session.run(None, dict(x))

    return make


def openvino_available() -> bool:
    try:
        import openvino  # noqa: F401
    except ImportError:
        return False
    return True


def _openvino(hint: str | None, use_int8: bool) -> Callable[..., Runner]:
    def make(model: torch.nn.Module, fp32: Path, int8: Path | None, inputs: Inputs, threads: int):
        ov = require_extra("openvino", "openvino", "the OpenVINO runner")

        core = ov.Core()
        network = core.read_model(str(int8 if use_int8 and int8 else fp32))
        # A static batch lets OpenVINO plan its kernels; the ONNX batch axis is dynamic.
        network.reshape({name: list(array.shape) for name, array in inputs.items()})
        config: dict[str, Any] = {
            "INFERENCE_NUM_THREADS": threads,
            "NUM_STREAMS": 1,
            "PERFORMANCE_HINT": "LATENCY",
        }
        if hint is not None:
            config["INFERENCE_PRECISION_HINT"] = hint
        request = core.compile_model(network, "CPU", config).create_infer_request()
        return lambda x: request.infer(dict(x))

    return make


#: key -> runtime, in table order. "ov-int8" runs the QDQ model with OpenVINO's default
#: precision for the non-quantised rest (bf16 on AMX machines).
RUNTIMES: dict[str, Runtime] = {
    r.key: r
    for r in (
        Runtime("torch-fp32", "torch eager", "fp32", _torch(bf16=False)),
        Runtime("torch-bf16", "torch eager autocast", "bf16", _torch(bf16=True)),
        Runtime("ort-fp32", "onnxruntime CPU", "fp32", _ort(use_int8=False)),
        Runtime("ort-int8", "onnxruntime CPU", "int8", _ort(use_int8=True), needs_int8=True),
        Runtime("ov-fp32", "openvino", "fp32", _openvino("f32", use_int8=False)),
        Runtime("ov-bf16", "openvino", "bf16", _openvino("bf16", use_int8=False)),
        Runtime("ov-int8", "openvino", "int8", _openvino(None, use_int8=True), needs_int8=True),
    )
}


@dataclass(frozen=True)
class Timing:
    """The seconds of every timed call, in order (their percentiles are the benchmark's to
    take: ``hrc.benchmarks.common.percentile``)."""

    times: tuple[float, ...]

    @property
    def best_s(self) -> float:
        return min(self.times)

    @property
    def calls(self) -> int:
        return len(self.times)


def time_calls(
    run: Runner, inputs: Inputs, *, repeat: int, min_time: float, max_calls: int = 1000
) -> Timing:
    """One warm-up call, then at least ``repeat`` timed calls, continuing until ``min_time``
    seconds have been timed (at most ``max_calls``)."""
    run(inputs)
    times: list[float] = []
    while len(times) < max(1, repeat) or (sum(times) < min_time and len(times) < max_calls):
        start = time.perf_counter()
        run(inputs)
        times.append(time.perf_counter() - start)
    return Timing(tuple(times))


def count_flops(model: torch.nn.Module, inputs: Mapping[str, torch.Tensor]) -> int:
    """FLOPs (2 per multiply-add) of one forward pass, counted by torch's FlopCounterMode over
    the matmul and convolution ATen ops (mm, addmm, bmm, convolution, ...): elementwise ops,
    normalisation, pooling and softmax are not counted."""
    counter = FlopCounterMode(display=False)
    with torch.inference_mode(), counter:
        model(*inputs.values())
    return int(counter.get_total_flops())


def matmul_ceiling(threads: int, size: int = 4096, repeat: int = 3) -> dict[str, float]:
    """GFLOP/s of a ``size``^2 torch matmul in fp32 and bf16 with ``threads``: the best of
    ``repeat`` calls, since a ceiling is what the machine can do, not what it did on average."""
    torch.set_num_threads(threads)
    out = {}
    for label, dtype in (("fp32", torch.float32), ("bf16", torch.bfloat16)):
        a = torch.randn(size, size, dtype=dtype)
        b = torch.randn(size, size, dtype=dtype)
        timing = time_calls(lambda _x, a=a, b=b: a @ b, {}, repeat=repeat, min_time=0.0)
        out[label] = 2.0 * size**3 / timing.best_s / 1e9
    return out
