"""Export a network of ``edge.nets`` to ONNX with its manifest (DESIGN.md section 7).

A model repository (``edge.inference.repository``) holds, per model NAME (fusion, safety,
contact) and VARIANT:

    NAME/VARIANT/model.onnx       model.json        fp32, always written
    NAME/VARIANT/model.int8.onnx  model.int8.json   int8 QDQ, written with ``int8=True`` (its
                                                    manifest's ``quantization`` holds the
                                                    agreement report)
    repository.json               the variant of each model the edge loads by default: an
                                  export becomes it when the model has none (or ``default``)

Every ONNX file has a dynamic batch axis "B" on all inputs and outputs, opset ``OPSET``, and
is checked against torch with onnxruntime before its manifest is written.
"""

from __future__ import annotations

import contextlib
import io
import logging
import os
import warnings
from collections import Counter
from collections.abc import Mapping
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path

import numpy as np
import torch
from pydantic import ValidationError

from edge.errors import ConfigError, ModelError, NetError
from edge.inference.manifest import Manifest, TensorSpec, TrainingInfo, sha256_file
from edge.inference.repository import (
    flat_files,
    manifest_file,
    onnx_file,
    set_default,
    variant_dir,
)
from edge.nets.checkpoint import checkpoint_spec, load_checkpoint
from edge.nets.registry import NetSpec, net_spec
from edge.train import calibration_data, quantize

__all__ = [
    "OPSET",
    "ExportResult",
    "export_all",
    "export_model",
    "op_counts",
]

log = logging.getLogger(__name__)

OPSET = 18
#: ONNX vs torch tolerance at export time (max abs difference / max abs reference).
_EXPORT_RTOL = 1e-3
#: Ops that are slow in onnxruntime's CPU provider (DESIGN.md section 10).
_SLOW_OPS = frozenset({"Einsum"})
#: Where int8 calibration inputs come from without a dataset file.
_GENERATORS = ("cell", "random")


@dataclass(frozen=True)
class ExportResult:
    fp32: Manifest
    fp32_path: Path
    int8: Manifest | None = None
    int8_path: Path | None = None


def op_counts(path: Path) -> Counter[str]:
    """How often each op type occurs in the ONNX graph (top level and subgraphs)."""
    import onnx

    model = onnx.load(str(path), load_external_data=False)
    counts: Counter[str] = Counter()
    graphs = [model.graph]
    while graphs:
        graph = graphs.pop()
        for node in graph.node:
            counts[node.op_type] += 1
            graphs += [a.g for a in node.attribute if a.type == onnx.AttributeProto.GRAPH]
    return counts


def _load_weights(spec: NetSpec, model: torch.nn.Module, path: Path) -> TrainingInfo | None:
    """Load a checkpoint of exactly this network, variant and architecture version
    (``edge.nets.checkpoint``; anything else is refused with ``ConfigError``); returns its
    training info (None when the checkpoint has none)."""
    try:
        checkpoint = load_checkpoint(path, model, spec)
    except NetError as exc:
        raise ConfigError(str(exc)) from exc
    if checkpoint.training is None:
        return None
    try:
        return TrainingInfo.model_validate(checkpoint.training)
    except ValidationError as exc:
        raise ConfigError(f"checkpoint {path}: its training info is invalid: {exc}") from exc


def _to_onnx(spec: NetSpec, model: torch.nn.Module, path: Path, opset: int) -> None:
    # Batch 2 for tracing: torch.export specialises sizes 0 and 1.
    example = spec.example_inputs(batch=2)
    batch = torch.export.Dim("B", min=1)
    progress = io.StringIO()
    registration = logging.getLogger("torch.onnx._internal.exporter._registration")
    level = registration.level
    try:
        # The exporter prints progress to stdout and warns that torchvision (which we never
        # install) is missing; keep both out of the CLI's output.
        registration.setLevel(logging.ERROR)
        with contextlib.redirect_stdout(progress), warnings.catch_warnings():
            warnings.simplefilter("ignore", FutureWarning)  # torch-internal deprecations
            # Inputs sharing the one batch Dim make the exporter say it keeps one name "B".
            warnings.filterwarnings("ignore", message=r".*axis name: B will not be used")
            program = torch.onnx.export(
                model,
                tuple(example[name] for name in spec.input_names),
                input_names=list(spec.input_names),
                output_names=list(spec.output_names),
                dynamic_shapes=tuple({0: batch} for _ in spec.input_names),
                opset_version=opset,
                dynamo=True,
                verbose=False,
            )
        program.save(str(path), external_data=False)
    except Exception as exc:  # the exporter raises many unrelated types
        raise ModelError(
            f"torch.onnx.export of {spec.name}/{spec.variant} failed: {exc}\n{progress.getvalue()}"
        ) from exc
    finally:
        registration.setLevel(level)
    log.debug("%s", progress.getvalue())


def _check_against_torch(
    spec: NetSpec, model: torch.nn.Module, path: Path
) -> dict[str, list[int | str]]:
    """Run the ONNX file at batch 2 and compare with torch; returns output name -> shape."""
    inputs = spec.example_inputs(batch=2)
    session = quantize.ort_session(path, threads=max(1, min(2, os.cpu_count() or 1)))
    got = session.run(list(spec.output_names), {k: v.numpy() for k, v in inputs.items()})
    with torch.inference_mode():
        want = model(*(inputs[name] for name in spec.input_names))
    want = want if isinstance(want, tuple) else (want,)
    shapes: dict[str, list[int | str]] = {}
    for name, g, w in zip(spec.output_names, got, want, strict=True):
        w = w.numpy()
        err = float(np.abs(g - w).max() / max(float(np.abs(w).max()), 1e-12))
        if g.shape != w.shape or not err <= _EXPORT_RTOL:
            raise ModelError(
                f"{path}: output {name!r} has shape {g.shape} and relative error {err:.2e} vs "
                f"torch; expected shape {w.shape} and error <= {_EXPORT_RTOL}"
            )
        shapes[name] = ["B", *w.shape[1:]]
    return shapes


def _write_manifest(path: Path, manifest: Manifest) -> None:
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(manifest.model_dump_json(indent=2) + "\n")
    os.replace(tmp, path)


def _per_sample_shapes(spec: NetSpec) -> dict[str, tuple[int, ...]]:
    return {k: tuple(v.shape[1:]) for k, v in spec.example_inputs(batch=1).items()}


def _input_dtypes(spec: NetSpec) -> dict[str, str]:
    """numpy dtype names of the inputs (uint8 images, float32 skeleton and window)."""
    return {k: str(v.numpy().dtype) for k, v in spec.example_inputs(batch=1).items()}


def export_model(
    name: str,
    variant: str,
    out_dir: Path,
    *,
    int8: bool = False,
    calibration: Path | None = None,
    weights: Path | None = None,
    calibration_samples: int = 32,
    held_out_samples: int = 32,
    generator: str = "cell",
    opset: int = OPSET,
    int8_min_conv_channels: int = quantize.MIN_INT8_CONV_CHANNELS,
    default: bool = False,
) -> ExportResult:
    """Export ``name``/``variant`` into the repository ``out_dir`` (created) as
    ``out_dir/name/variant/``; see the module doc for files. It becomes the model's default
    variant in ``repository.json`` when the model has none there yet, or with ``default``.

    ``weights``: a checkpoint of this network, variant and architecture version
    (``edge.nets.checkpoint``; random initialisation of seed 0 without it, and the manifest's
    ``training`` is then null). ``calibration``: ``.npz`` of inputs for int8 (its last quarter
    is held out for the agreement report). Without it ``generator`` makes them:
    ``"cell"`` (default) ``calibration_samples`` ticks of the synthetic cell seed 0 through
    the edge's preprocessing (``edge.train.calibration_data``), ``held_out_samples`` of seed 1
    for the report; ``"random"`` the structured noise of ``quantize.synthetic_inputs``.
    """
    if generator not in _GENERATORS:
        raise ConfigError(f"calibration generator {generator!r}: expected one of {_GENERATORS}")
    spec = net_spec(name, variant)
    if weights is not None:  # trained feeder statistics (contact mean/std) live in its config
        try:
            spec = checkpoint_spec(Path(weights), spec)
        except NetError as exc:
            raise ConfigError(str(exc)) from exc
    repository = Path(out_dir)
    if flat_files(repository):
        raise ConfigError(
            f"{repository} has the old flat model layout; convert it first: hrc models convert "
            f"{repository}"
        )
    out_dir = variant_dir(repository, name, variant)
    out_dir.mkdir(parents=True, exist_ok=True)
    model = spec.build_seeded(0)  # untrained exports are reproducible
    training = _load_weights(spec, model, Path(weights)) if weights is not None else None

    onnx_path = out_dir / onnx_file()
    _to_onnx(spec, model, onnx_path, opset)
    slow = _SLOW_OPS & set(op_counts(onnx_path))
    if slow:
        log.warning("%s: graph contains %s (slow on onnxruntime CPU)", onnx_path, sorted(slow))
    outputs = _check_against_torch(spec, model, onnx_path)
    shapes = _per_sample_shapes(spec)
    dtypes = _input_dtypes(spec)
    common = {
        "name": name,
        "variant": variant,
        "architecture_version": spec.architecture_version,
        "inputs": [TensorSpec(name=k, shape=["B", *v], dtype=dtypes[k]) for k, v in shapes.items()],
        "outputs": [TensorSpec(name=k, shape=v) for k, v in outputs.items()],
        "labels": spec.entry.labels,
        "preprocessing": spec.preprocessing(),
        "opset": opset,
        "training": training,
    }
    fp32 = Manifest(
        **common,
        onnx_file=onnx_path.name,
        onnx_sha256=sha256_file(onnx_path),
        created_at=datetime.now(UTC),
    )
    fp32_path = out_dir / manifest_file()
    _write_manifest(fp32_path, fp32)
    # An older int8 pair was quantised from another fp32 file: never leave it beside this one.
    for stale in (out_dir / manifest_file("int8"), out_dir / onnx_file("int8")):
        stale.unlink(missing_ok=True)
    set_default(repository, name, variant, replace=default)
    if not int8:
        return ExportResult(fp32=fp32, fp32_path=fp32_path)

    if calibration is not None:
        calib, held = quantize.split_dataset(
            quantize.load_dataset(Path(calibration), shapes, dtypes)
        )
        calib_source = held_source = str(calibration)
    elif generator == "random":
        calib = quantize.synthetic_inputs(shapes, calibration_samples, seed=0, dtypes=dtypes)
        held = quantize.synthetic_inputs(shapes, held_out_samples, seed=1, dtypes=dtypes)
        calib_source, held_source = "random synthetic seed 0", "random synthetic seed 1"
    else:
        # The edge's own input path on the synthetic cell; held out: another cell (seed 1).
        calib_set = calibration_data.cell_set(name, fp32, calibration_samples, seed=0)
        held_set = calibration_data.cell_set(name, fp32, held_out_samples, seed=1)
        calib, held = calib_set.inputs, held_set.inputs
        calib_source, held_source = calib_set.source, held_set.source
    int8_onnx = out_dir / onnx_file("int8")
    report = quantize.quantize_int8(
        onnx_path,
        int8_onnx,
        calibration=calib,
        held_out=held,
        calibration_source=calib_source,
        held_out_source=held_source,
        min_conv_channels=int8_min_conv_channels,
    )
    report["fp32_onnx_sha256"] = fp32.onnx_sha256
    quantized = Manifest(
        **common,
        onnx_file=int8_onnx.name,
        onnx_sha256=sha256_file(int8_onnx),
        precision="int8",
        quantization=report,
        created_at=datetime.now(UTC),
    )
    int8_path = out_dir / manifest_file("int8")
    _write_manifest(int8_path, quantized)
    return ExportResult(fp32=fp32, fp32_path=fp32_path, int8=quantized, int8_path=int8_path)


def export_all(
    out_dir: Path, variant_per_model: Mapping[str, str], int8: bool = False
) -> dict[str, ExportResult]:
    """Export each ``model -> variant`` into one repository, each the model's default (e.g.
    for the demo: ``export_all(dir, {"fusion": "tiny", "safety": "tiny", "contact": "full"})``)."""
    return {
        name: export_model(name, variant, Path(out_dir), int8=int8, default=True)
        for name, variant in variant_per_model.items()
    }
