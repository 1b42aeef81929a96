"""The fusion network exports to ONNX with a dynamic batch axis and onnxruntime agrees with
torch (relative error <= 1e-4, fp32). ``hrc export`` uses the dynamo exporter; the
TorchScript exporter is checked too, on tiny, as the fallback."""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import onnx
import onnxruntime as ort
import pytest
import torch

from edge.nets.fusion import INPUT_NAMES, OUTPUT_NAMES, VARIANTS, build, example_inputs

RTOL = 1e-4


def _export(variant: str, path: Path, *, dynamo: bool) -> torch.nn.Module:
    torch.manual_seed(0)
    model = build(VARIANTS[variant])
    example = example_inputs(VARIANTS[variant], batch=2)  # dynamo specialises batch 1
    args = tuple(example[name] for name in INPUT_NAMES)
    common = dict(input_names=list(INPUT_NAMES), output_names=list(OUTPUT_NAMES))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # exporter chatter (deprecations, tracer notes)
        if dynamo:
            batch = torch.export.Dim("B", min=1)
            program = torch.onnx.export(
                model,
                args,
                dynamo=True,
                opset_version=18,
                dynamic_shapes=tuple({0: batch} for _ in INPUT_NAMES),
                verbose=False,
                **common,
            )
            program.save(str(path), external_data=False)
        else:
            torch.onnx.export(
                model,
                args,
                str(path),
                dynamo=False,
                opset_version=17,
                dynamic_axes={name: {0: "B"} for name in INPUT_NAMES + OUTPUT_NAMES},
                **common,
            )
    return model


def _session(path: Path) -> ort.InferenceSession:
    options = ort.SessionOptions()
    options.intra_op_num_threads = 2
    return ort.InferenceSession(str(path), options, providers=["CPUExecutionProvider"])


def _relative_error(got: np.ndarray, want: np.ndarray) -> float:
    return float(np.abs(got - want).max() / max(float(np.abs(want).max()), 1e-12))


def _check_parity(variant: str, path: Path, model: torch.nn.Module, batches=(1, 3)) -> None:
    session = _session(path)
    assert [i.name for i in session.get_inputs()] == list(INPUT_NAMES)
    assert [o.name for o in session.get_outputs()] == list(OUTPUT_NAMES)
    for spec in (*session.get_inputs(), *session.get_outputs()):
        assert isinstance(spec.shape[0], str), f"{spec.name} has a fixed batch axis"
    for batch in batches:
        inputs = example_inputs(VARIANTS[variant], batch=batch)
        with torch.no_grad():
            want = model(**inputs)
        got = session.run(list(OUTPUT_NAMES), {k: v.numpy() for k, v in inputs.items()})
        for name, g, w in zip(OUTPUT_NAMES, got, want, strict=True):
            assert g.shape == tuple(w.shape) == (batch, 5), name
            err = _relative_error(g, w.numpy())
            assert err <= RTOL, f"{variant} {name} batch {batch}: relative error {err:.2e}"
    ops = {node.op_type for node in onnx.load(str(path)).graph.node}
    assert "Einsum" not in ops  # the graph conv is MatMul (Einsum is slow on CPU)


@pytest.mark.parametrize("variant", ["tiny", "edge"])
def test_dynamo_export_matches_torch_at_any_batch(variant, tmp_path):
    path = tmp_path / f"fusion-{variant}.onnx"
    model = _export(variant, path, dynamo=True)
    _check_parity(variant, path, model)


def test_torchscript_export_matches_torch_at_any_batch(tmp_path):
    path = tmp_path / "fusion-tiny-ts.onnx"
    model = _export("tiny", path, dynamo=False)
    _check_parity("tiny", path, model)


@pytest.mark.slow
def test_full_variant_exports_and_matches_torch(tmp_path):
    path = tmp_path / "fusion-full.onnx"
    model = _export("full", path, dynamo=True)
    _check_parity("full", path, model, batches=(1,))
