"""Inference backends: one ONNX file opened for running, behind one small interface.

- ``onnxruntime`` (``OrtSession``): the CPU provider, ``intra_op`` threads from the settings,
  ``inter_op`` 1, sequential execution. The default and the fallback: portable, always
  installed.
- ``openvino`` (``edge.inference.openvino.OpenVinoSession``): the ``openvino`` PyPI package
  reading the same ONNX file, imported only when chosen (the ``openvino`` extra); 5-15x
  faster on CPUs with AMX bf16/int8 (DESIGN.md section 10). Never install
  ``onnxruntime-openvino`` beside ``onnxruntime``: both provide the module ``onnxruntime``.

``edge.inference.OnnxModel`` checks inputs before a session sees them and checks the
session's input/output names against the manifest, so both backends refuse the same models
and inputs with the same errors.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Protocol

import numpy as np
import onnxruntime as ort
from onnxruntime.capi import onnxruntime_pybind11_state as _ort_state

from edge.errors import ConfigError, ModelError

__all__ = ["BACKENDS", "OV_HINTS", "OrtSession", "Session", "open_session"]

BACKENDS = ("onnxruntime", "openvino")
#: OpenVINO inference precision hints: what it runs float layers in (an int8 model's too).
OV_HINTS = ("fp32", "bf16")

# Every exception onnxruntime raises from its C++ core, plus the Python-side checks of its
# wrapper (wrong names or types). Translated to ModelError at this adapter.
_ORT_ERRORS: tuple[type[BaseException], ...] = (
    *(
        getattr(_ort_state, name)
        for name in (
            "Fail",
            "InvalidArgument",
            "NoSuchFile",
            "NoModel",
            "EngineError",
            "RuntimeException",
            "InvalidProtobuf",
            "ModelLoaded",
            "NotImplemented",
            "InvalidGraph",
            "EPFail",
        )
        if hasattr(_ort_state, name)
    ),
    RuntimeError,
    ValueError,
    TypeError,
)


class Session(Protocol):
    """One opened ONNX file on one backend. ``run`` returns the named outputs in order and
    raises ``ModelError`` (the backend's exception as ``__cause__``); inputs are already
    checked by ``OnnxModel``. ``run`` may be called from several threads."""

    backend: str  # "onnxruntime" | "openvino"
    hint: str | None  # OpenVINO's precision hint, None for onnxruntime
    input_names: list[str]
    output_names: list[str]

    def run(self, inputs: Mapping[str, np.ndarray], outputs: list[str]) -> list[np.ndarray]: ...


class OrtSession:
    """onnxruntime's CPU provider with explicit threads (intra-op ``threads``, inter-op 1,
    sequential execution): the portable default."""

    backend = "onnxruntime"
    hint = None

    def __init__(self, onnx_path: Path, *, name: str, threads: int) -> None:
        self.name = name
        options = ort.SessionOptions()
        options.intra_op_num_threads = threads
        options.inter_op_num_threads = 1
        options.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
        options.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
        options.log_severity_level = 3
        try:
            self.session = ort.InferenceSession(
                str(onnx_path), sess_options=options, providers=["CPUExecutionProvider"]
            )
        except _ORT_ERRORS as exc:
            raise ModelError(f"{name}: onnxruntime cannot load {onnx_path}: {exc}") from exc
        self.input_names = [i.name for i in self.session.get_inputs()]
        self.output_names = [o.name for o in self.session.get_outputs()]

    def run(self, inputs: Mapping[str, np.ndarray], outputs: list[str]) -> list[np.ndarray]:
        try:
            return list(self.session.run(outputs, dict(inputs)))
        except _ORT_ERRORS as exc:
            raise ModelError(f"{self.name}: onnxruntime failed: {exc}") from exc


def open_session(
    onnx_path: Path, *, name: str, threads: int, backend: str = "onnxruntime", ov_hint: str = "fp32"
) -> Session:
    """Open ``onnx_path`` on ``backend``; ``ConfigError`` for an unknown backend or hint, or
    when the openvino package is missing."""
    if backend == "onnxruntime":
        return OrtSession(onnx_path, name=name, threads=threads)
    if backend == "openvino":
        from edge.inference.openvino import OpenVinoSession

        return OpenVinoSession(onnx_path, name=name, threads=threads, hint=ov_hint)
    raise ConfigError(f"inference backend is {backend!r}, expected one of {list(BACKENDS)}")
