"""``hrc bench models``: parameters, GFLOPs and speed of every network on every back-end.

For each model and variant: parameter count, GFLOPs per clip (torch FlopCounterMode over
matmul/conv ops), then per back-end (torch eager fp32 and bf16 autocast, onnxruntime fp32 and
int8 QDQ, OpenVINO fp32 / bf16 hint / int8 QDQ reading the same ONNX files) the median
latency per call, clips/s, achieved GFLOP/s and its ratio to the matmul ceiling measured in
the same run. Ends with where the issue's speed goals stand. Numbers, never assertions.

    hrc bench models --models contact --variants full --batch contact=256 --json
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

from shared.model_specs import MODEL_SPECS

__all__ = ["GOALS", "ensure_exports", "main", "run_bench"]

DEFAULT_BATCH = {name.value: spec.bench_batch for name, spec in MODEL_SPECS.items()}

#: (model, variant, description, target, what): evaluated on the runs of this bench.
GOALS = (
    ("fusion", "full", "onnxruntime int8 >= 3x torch eager fp32", 3.0, "ort_int8_speedup"),
    ("fusion", "full", "toward 17 clips/s (P1's V100 figure)", 17.0, "best"),
    ("fusion", "edge", ">= 100 clips/s", 100.0, "best"),
    ("contact", "full", ">= 4,000 windows/s (batched)", 4000.0, "best"),
)


def _parse_batch(items: list[str]) -> dict[str, int]:
    batch = dict(DEFAULT_BATCH)
    for item in items:
        name, _, value = item.partition("=")
        if name not in batch or not value.isdigit() or int(value) < 1:
            raise SystemExit(f"--batch takes MODEL=N with MODEL in {sorted(batch)}, got {item!r}")
        batch[name] = int(value)
    return batch


def _cpu() -> dict[str, Any]:
    try:
        text = Path("/proc/cpuinfo").read_text()
    except OSError:
        return {"model": "unknown", "amx": None}
    names = [line.split(":", 1)[1].strip() for line in text.splitlines() if "model name" in line]
    return {"model": names[0] if names else "unknown", "amx": " amx_int8" in text}


def _bench_one(
    name: str, variant: str, model_dir: Path, args: argparse.Namespace, ceiling: dict[str, float]
) -> dict[str, Any]:

    from edge.nets.registry import net_spec
    from edge.train.quantize import synthetic_inputs
    from edge.train.runners import RUNTIMES, count_flops, time_calls

    spec = net_spec(name, variant)
    model = spec.build_seeded(0)
    params = sum(p.numel() for p in model.parameters())
    flops = count_flops(model, spec.example_inputs(batch=1))
    need_int8 = any(RUNTIMES[k].needs_int8 for k in args.runtimes)
    fp32_path, int8_path = ensure_exports(name, variant, model_dir / variant, int8=need_int8)

    batch = args.batch[name]
    example = spec.example_inputs(batch=1)
    shapes = {k: tuple(v.shape[1:]) for k, v in example.items()}
    dtypes = {k: str(v.numpy().dtype) for k, v in example.items()}
    inputs = synthetic_inputs(shapes, batch, seed=2, dtypes=dtypes)
    result: dict[str, Any] = {
        "model": name,
        "variant": variant,
        "params": params,
        "gflops_per_clip": flops / 1e9,
        "batch": batch,
        "runs": [],
    }
    base = None
    for key in args.runtimes:
        rt = RUNTIMES[key]
        entry: dict[str, Any] = {"runtime": key, "backend": rt.backend, "precision": rt.precision}
        try:
            run = rt.make(model, fp32_path, int8_path, inputs, args.threads)
            timing = time_calls(run, inputs, repeat=args.repeat, min_time=args.min_time)
        except Exception as exc:  # a back-end that cannot run this model is reported, not fatal
            entry["error"] = f"{type(exc).__name__}: {exc}"[:300]
            result["runs"].append(entry)
            continue
        clips = batch / timing.median_s
        gflops = flops * clips / 1e9
        peak = ceiling["fp32" if rt.precision == "fp32" else "bf16"]
        base = clips if key == "torch-fp32" else base
        entry |= {
            "median_ms": timing.median_s * 1e3,
            "best_ms": timing.best_s * 1e3,
            "calls": timing.calls,
            "clips_per_s": clips,
            "gflops_per_s": gflops,
            "ceiling_ratio": gflops / peak if peak else None,
            "speedup_vs_torch_fp32": clips / base if base else None,
        }
        result["runs"].append(entry)
    return result


def ensure_exports(
    name: str, variant: str, out_dir: Path, *, int8: bool, **export_options: Any
) -> tuple[Path, Path | None]:
    """The untrained (seed 0) fp32 ONNX file of ``name``/``variant`` in ``out_dir``, and its
    int8 QDQ file with ``int8``: an intact earlier export of the same architecture is reused,
    else both are exported (8 calibration and 8 held-out cell samples; ``export_options`` go
    to ``export_model``). Speed does not depend on the weights."""
    from edge.inference.repository import manifest_file, onnx_file, variant_dir
    from edge.nets.registry import net_spec
    from edge.train.export import export_model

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
    from edge.errors import ManifestError
    from edge.inference.manifest import load_manifest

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


def _goals(results: list[dict[str, Any]]) -> list[dict[str, Any]]:
    out = []
    for model, variant, text, target, what in GOALS:
        res = next((r for r in results if (r["model"], r["variant"]) == (model, variant)), None)
        if res is None:
            continue
        runs = {r["runtime"]: r for r in res["runs"] if "clips_per_s" in r}
        value, via = None, None
        if what == "ort_int8_speedup" and {"ort-int8", "torch-fp32"} <= set(runs):
            value = runs["ort-int8"]["clips_per_s"] / runs["torch-fp32"]["clips_per_s"]
            via = "ort-int8 / torch-fp32"
        elif what == "best" and runs:
            via = max(runs, key=lambda k: runs[k]["clips_per_s"])
            value = runs[via]["clips_per_s"]
        out.append(
            {
                "model": model,
                "variant": variant,
                "goal": text,
                "target": target,
                "value": value,
                "via": via,
                "batch": res["batch"],
                "met": value is not None and value >= target,
            }
        )
    return out


def run_bench(
    args: argparse.Namespace, on_result: Callable[[dict[str, Any]], None] | None = None
) -> dict[str, Any]:
    """Run the benchmark described by parsed ``args``; returns the JSON-able report.
    ``on_result`` sees the header (no "model" key) and then each model's result as it ends."""
    from edge.train.runners import matmul_ceiling

    report: dict[str, Any] = {
        "threads": args.threads,
        "cpu": _cpu(),
        "ceiling_gflops": matmul_ceiling(args.threads, size=args.ceiling_size),
        "ceiling_matmul": args.ceiling_size,
        "results": [],
    }
    if on_result:
        on_result(report)
    with tempfile.TemporaryDirectory(prefix="hrc-bench-") as tmp:
        model_dir = Path(args.model_dir) if args.model_dir else Path(tmp)
        for name in args.models:
            for variant in args.variants:
                if not _has_variant(name, variant):
                    continue
                result = _bench_one(name, variant, model_dir, args, report["ceiling_gflops"])
                report["results"].append(result)
                if on_result:
                    on_result(result)
    report["goals"] = _goals(report["results"])
    return report


def _has_variant(name: str, variant: str) -> bool:
    from edge.nets.registry import get

    return variant in get(name).load().VARIANTS


def _print_result(res: dict[str, Any]) -> None:
    print(
        f"\n{res['model']}/{res['variant']}: {res['params'] / 1e6:.2f} M params, "
        f"{res['gflops_per_clip']:.3f} GFLOP per clip, batch {res['batch']}"
    )
    print(f"  {'runtime':<11} {'ms/call':>10} {'clips/s':>10} {'GFLOP/s':>9} {'ceil':>6} {'x':>6}")
    for r in res["runs"]:
        if "error" in r:
            print(f"  {r['runtime']:<11} failed: {r['error']}")
            continue
        speedup = "-" if r["speedup_vs_torch_fp32"] is None else f"{r['speedup_vs_torch_fp32']:.2f}"
        print(
            f"  {r['runtime']:<11} {r['median_ms']:>10.2f} {r['clips_per_s']:>10.1f} "
            f"{r['gflops_per_s']:>9.1f} {r['ceiling_ratio']:>6.1%} {speedup:>6}"
        )
    sys.stdout.flush()


def _print_header(report: dict[str, Any]) -> None:
    c = report["ceiling_gflops"]
    print(
        f"cpu: {report['cpu']['model']} (amx: {report['cpu']['amx']}), threads {report['threads']}"
        f"; matmul {report['ceiling_matmul']}^2 ceiling: fp32 {c['fp32']:.0f} GFLOP/s, "
        f"bf16 {c['bf16']:.0f} GFLOP/s"
    )
    print("ceil: achieved GFLOP/s over the fp32 ceiling (fp32 rows) or bf16 ceiling (bf16/int8);")
    print("x: clips/s over torch eager fp32 of the same model in this run")


def _print_goals(goals: list[dict[str, Any]]) -> None:
    if not goals:
        return
    print("\ngoals:")
    for g in goals:
        value = "n/a" if g["value"] is None else f"{g['value']:.2f}"
        status = "met" if g["met"] else "not met"
        print(
            f"  {g['model']}/{g['variant']} {g['goal']}: {value} via {g['via']} "
            f"(batch {g['batch']}) -> {status}"
        )


def _parser() -> argparse.ArgumentParser:
    from edge.train.runners import RUNTIMES

    p = argparse.ArgumentParser(prog="hrc bench models", description=__doc__.split("\n\n")[0])
    p.add_argument("--models", nargs="+", default=["fusion", "safety", "contact"])
    p.add_argument("--variants", nargs="+", default=["tiny", "edge", "full"])
    p.add_argument("--runtimes", nargs="+", default=list(RUNTIMES), choices=list(RUNTIMES))
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--repeat", type=int, default=5, help="timed calls at least (default 5)")
    p.add_argument(
        "--min-time", type=float, default=1.0, help="keep timing until this many seconds"
    )
    p.add_argument("--batch", nargs="*", default=[], metavar="MODEL=N", help="clips per call")
    p.add_argument("--ceiling-size", type=int, default=4096, help="matmul size for the ceiling")
    p.add_argument("--model-dir", help="reuse/keep exports in DIR/VARIANT/ (default: temp dir)")
    p.add_argument("--json", action="store_true", help="print one JSON report instead")
    return p


def _print_progress(item: dict[str, Any]) -> None:
    if "model" in item:
        _print_result(item)
    else:
        _print_header(item)


def main(argv: list[str]) -> int:
    try:
        import torch  # noqa: F401
    except ImportError:
        print("hrc bench models needs the train extra: pip install -e '.[train]'", file=sys.stderr)
        return 2
    args = _parser().parse_args(argv)
    args.batch = _parse_batch(args.batch)
    if args.json:
        print(json.dumps(run_bench(args), indent=2))
    else:
        _print_goals(run_bench(args, on_result=_print_progress)["goals"])
    return 0
