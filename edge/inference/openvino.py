"""The OpenVINO backend: the ``openvino`` package reading the edge's ONNX files (DESIGN.md 10).

Chosen with ``hrc edge --backend openvino`` (``HRC_BACKEND=openvino``) and imported only then,
so the base install (onnxruntime only) never needs it; without the package the choice is a
``MissingExtraError`` naming the extra. Per model one compiled model on the CPU device and one
infer request, configured explicitly:

- ``INFERENCE_NUM_THREADS`` from the settings, ``NUM_STREAMS`` 1, ``PERFORMANCE_HINT``
  ``LATENCY``: one call at a time, as the edge's worker and contact threads make them.
- ``ENABLE_CPU_PINNING`` off: the edge's own threads (decoding, ingest, the contact model)
  share the same few cores; pinned inference threads were no faster here and let two
  compiled models crowd one core.
- ``INFERENCE_PRECISION_HINT`` always set, because OpenVINO's own default on AMX CPUs is
  bf16: ``fp32`` must be asked for. ``bf16`` is refused on a CPU whose
  ``OPTIMIZATION_CAPABILITIES`` lack BF16 (OpenVINO would quietly run fp32 there). For an
  int8 (QDQ) model the hint is the precision of the layers left in float.
- The batch axis stays dynamic: one compile serves every batch size. The first call of a new
  size costs 20-200 ms more (its kernels are planned then cached); later calls were within
  noise of a model compiled for that static size, which would cost a compile per size.

An infer request is not re-entrant, so ``run`` holds a lock. ``run`` checks each input's
shape against the compiled model itself: OpenVINO 2026.4 with ``INFERENCE_NUM_THREADS`` 1
(the contact model's default) ran a [1, 100, 28] window for a [?, 200, 28] input and returned
zero rows instead of raising (``edge.inference.OnnxModel`` guards inputs before that too).
OpenVINO's exceptions (its C++ core raises ``RuntimeError``) become ``ModelError`` with the
original as ``__cause__``.
"""

from __future__ import annotations

import functools
import threading
from collections.abc import Mapping
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np

from edge.errors import ConfigError, ModelError
from shared.extras import require_extra

__all__ = ["OpenVinoSession", "cpu_capabilities", "import_openvino", "openvino_core"]

#: Our hint names -> OpenVINO's element types.
_HINTS = {"fp32": "f32", "bf16": "bf16"}


def import_openvino() -> ModuleType:
    """The ``openvino`` module, or ``MissingExtraError`` saying which extra installs it."""
    return require_extra(
        "openvino",
        "openvino",
        "the openvino backend",
        hint="the PyPI package 'openvino', never 'onnxruntime-openvino' beside onnxruntime; "
        "or use the onnxruntime backend",
    )


def _errors(ov: ModuleType) -> tuple[type[BaseException], ...]:
    return (ov.exceptions.OVError, RuntimeError, ValueError, TypeError)


@functools.cache
def openvino_core() -> Any:
    """One ``openvino.Core`` per process (it caches plugins; creating it is not free)."""
    ov = import_openvino()
    try:
        return ov.Core()
    except _errors(ov) as exc:
        raise ModelError(f"openvino cannot start its runtime: {exc}") from exc


def cpu_capabilities(core: Any) -> list[str]:
    """OpenVINO's ``OPTIMIZATION_CAPABILITIES`` of the CPU device (FP32, BF16, INT8, ...)."""
    return [str(c) for c in core.get_property("CPU", "OPTIMIZATION_CAPABILITIES")]


def _graph_name(port: Any, graph_inputs: list[str]) -> str:
    names = port.get_names()
    return next((n for n in graph_inputs if n in names), port.get_any_name())


class OpenVinoSession:
    """One ONNX file compiled by OpenVINO for the CPU (``edge.inference.backends.Session``)."""

    backend = "openvino"

    def __init__(self, onnx_path: Path, *, name: str, threads: int, hint: str = "fp32") -> None:
        if hint not in _HINTS:
            raise ConfigError(f"{name}: openvino hint is {hint!r}, expected one of {list(_HINTS)}")
        ov = import_openvino()
        self._ov = ov
        self._errors = _errors(ov)
        self.name = name
        self.hint = hint
        core = openvino_core()
        if hint == "bf16":
            capabilities = cpu_capabilities(core)
            if "BF16" not in capabilities:
                raise ConfigError(
                    f"{name}: openvino hint bf16 asked for, but this CPU has no bf16 support "
                    f"(OpenVINO's CPU capabilities: {capabilities}); use the fp32 hint"
                )
        config = {
            "INFERENCE_NUM_THREADS": threads,
            "NUM_STREAMS": 1,
            "PERFORMANCE_HINT": "LATENCY",
            "ENABLE_CPU_PINNING": False,
            "INFERENCE_PRECISION_HINT": _HINTS[hint],
        }
        try:
            model = core.read_model(str(onnx_path))
            graph_inputs = [port.get_any_name() for port in model.inputs]
            self._compiled = core.compile_model(model, "CPU", config)
            self._request = self._compiled.create_infer_request()
        except self._errors as exc:
            raise ModelError(f"{name}: openvino cannot load {onnx_path}: {exc}") from exc
        # A compiled port can carry several names: a uint8 input whose Cast the int8 graph
        # quantises right away is named after that QuantizeLinear too, and get_any_name()
        # may pick that one. The ONNX graph's own input name is the one the manifest knows.
        self._input_shapes = {
            _graph_name(port, graph_inputs): port.get_partial_shape()
            for port in self._compiled.inputs
        }
        self.input_names = list(self._input_shapes)
        self._outputs = {port.get_any_name(): port for port in self._compiled.outputs}
        self.output_names = list(self._outputs)
        self._lock = threading.Lock()

    def run(self, inputs: Mapping[str, np.ndarray], outputs: list[str]) -> list[np.ndarray]:
        try:
            ports = [self._outputs[name] for name in outputs]
        except KeyError as exc:
            raise ModelError(
                f"{self.name}: no output {exc.args[0]!r}, the graph has {self.output_names}"
            ) from exc
        for name, array in inputs.items():
            want = self._input_shapes.get(name)
            if want is not None and not want.compatible(self._ov.PartialShape(list(array.shape))):
                raise ModelError(
                    f"{self.name}: openvino input {name!r} got shape {list(array.shape)}, "
                    f"the compiled model takes {want}"
                )
        try:
            with self._lock:
                # share_outputs=False (the default) copies the results out of the request.
                result = self._request.infer(dict(inputs))
            return [np.asarray(result[port]) for port in ports]
        except self._errors as exc:
            raise ModelError(f"{self.name}: openvino failed: {exc}") from exc
