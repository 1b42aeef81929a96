"""The torch side of ``hrc bench models`` and ``hrc bench profile``: what needs torch to be
timed or built (the networks, their exports, torch eager calls). The benchmarks' orchestration
and printing are ``hrc.benchmarks.models`` and ``hrc.benchmarks.profile`` (torch-free); the
runtimes, the FLOP counter and the matmul ceiling are ``edge.train.runners``.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch

from edge.errors import ManifestError
from edge.inference.manifest import load_manifest
from edge.inference.repository import manifest_file, onnx_file, variant_dir
from edge.nets.registry import get, net_spec
from edge.train.export import export_model
from edge.train.quantize import synthetic_inputs
from edge.train.runners import RUNTIMES, count_flops, time_calls

__all__ = ["ensure_exports", "example_inputs", "has_variant", "time_model", "torch_unit"]


def example_inputs(name: str, variant: str, batch: int) -> dict[str, np.ndarray]:
    """``batch`` structured random inputs (seed 2) of the network's shapes and dtypes."""
    example = net_spec(name, variant).example_inputs(batch=1)
    shapes = {k: tuple(v.shape[1:]) for k, v in example.items()}
    dtypes = {k: str(v.numpy().dtype) for k, v in example.items()}
    return synthetic_inputs(shapes, batch, seed=2, dtypes=dtypes)


def has_variant(name: str, variant: str) -> bool:
    """Whether the network ``name`` has ``variant``."""
    return variant in get(name).load().VARIANTS


def time_model(
    name: str,
    variant: str,
    model_dir: Path,
    *,
    runtimes: Sequence[str],
    batch: int,
    threads: int,
    repeat: int,
    min_time: float,
) -> dict[str, Any]:
    """One network (seed 0) on every runtime of ``runtimes`` (keys of ``RUNTIMES``): its
    parameters, GFLOPs per clip and, per runtime, the seconds of every timed call of
    ``batch`` clips (``call_s``, after one warm-up call: ``time_calls``). The exports are
    ``ensure_exports``' in ``model_dir / variant``. A runtime that cannot run the model is
    an ``error`` entry, not a failure. What the times come to (median, clips/s, GFLOP/s) is
    ``hrc.benchmarks.models``' arithmetic."""
    spec = net_spec(name, variant)
    model = spec.build_seeded(0)
    params = sum(p.numel() for p in model.parameters())
    flops = count_flops(model, spec.example_inputs(batch=1))
    need_int8 = any(RUNTIMES[k].needs_int8 for k in runtimes)
    fp32_path, int8_path = ensure_exports(name, variant, model_dir / variant, int8=need_int8)
    inputs = example_inputs(name, variant, batch)
    result: dict[str, Any] = {
        "model": name,
        "variant": variant,
        "params": params,
        "gflops_per_clip": flops / 1e9,
        "batch": batch,
        "runs": [],
    }
    for key in runtimes:
        rt = RUNTIMES[key]
        entry: dict[str, Any] = {"runtime": key, "backend": rt.backend, "precision": rt.precision}
        try:
            run = rt.make(model, fp32_path, int8_path, inputs, threads)
            timing = time_calls(run, inputs, repeat=repeat, min_time=min_time)
        except Exception as exc:  # a back-end that cannot run this model is reported, not fatal
            entry["error"] = f"{type(exc).__name__}: {exc}"[:300]
            result["runs"].append(entry)
            continue
        entry["call_s"] = list(timing.times)
        result["runs"].append(entry)
    return result


def ensure_exports(
    name: str, variant: str, out_dir: Path, *, int8: bool, **export_options: Any
) -> tuple[Path, Path | None]:
    """The untrained (seed 0) fp32 ONNX file of ``name``/``variant`` in ``out_dir``, and its
    int8 QDQ file with ``int8``: an intact earlier export of the same architecture is reused,
    else both are exported (8 calibration and 8 held-out cell samples; ``export_options`` go
    to ``export_model``). Speed does not depend on the weights."""
    spec = net_spec(name, variant)
    precisions = ["fp32", "int8"] if int8 else ["fp32"]
    folder = variant_dir(out_dir, name, variant)
    if not all(_reusable(folder / manifest_file(p), spec) for p in precisions):
        export_model(
            name,
            variant,
            out_dir,
            int8=int8,
            calibration_samples=8,
            held_out_samples=8,
            **export_options,
        )
    return folder / onnx_file(), (folder / onnx_file("int8") if int8 else None)


def _reusable(path: Path, spec: Any) -> bool:
    """An earlier export of the same variant and architecture version, intact."""
    if not path.is_file():
        return False
    try:
        manifest = load_manifest(path)
    except ManifestError:
        return False
    return (manifest.variant, manifest.architecture_version) == (
        spec.variant,
        spec.architecture_version,
    )


def torch_unit(
    name: str, variant: str, inputs: Mapping[str, np.ndarray], threads: int
) -> tuple[Callable[[], Any], int, dict[str, Any]]:
    """One torch eager fp32 call of the network (seed 0) on ``inputs`` with ``threads``: (the
    call, the clips in it, nothing more to report), a lever of ``hrc bench profile``."""
    torch.set_num_threads(threads)
    model = net_spec(name, variant).build_seeded(0)
    args = [torch.from_numpy(a) for a in inputs.values()]

    def unit() -> Any:
        with torch.inference_mode():
            return model(*args)

    return unit, len(args[0]), {}
