"""``hrc bench models``: parameters, GFLOPs and speed of every network on every back-end.

For each model and variant: parameter count, GFLOPs per clip (torch FlopCounterMode over
matmul/conv ops), then per back-end (torch eager fp32 and bf16 autocast, onnxruntime fp32 and
int8 QDQ, OpenVINO fp32 / bf16 hint / int8 QDQ reading the same ONNX files) the median
latency per call, clips/s, achieved GFLOP/s and its ratio to the matmul ceiling measured in
the same run. Ends with where the speed goals (``GOALS``) stand. Numbers, never assertions.

This module orchestrates and prints; what needs torch (building, exporting and timing the
networks) is ``edge.train.timing``, imported when the benchmark runs (the train extra). The
report carries the machine and its load average (``"machine"``, the table's first line).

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

from hrc.benchmarks import common
from shared.errors import MissingExtraError
from shared.extras import require_extra
from shared.model_specs import MODEL_SPECS

__all__ = ["GOALS", "main", "run_bench"]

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


def _rates(result: dict[str, Any], ceiling: dict[str, float]) -> None:
    """Per run of ``result`` (``edge.train.timing.time_model``'s), its call times become the
    median ms per call (nearest rank) and the best, clips/s and GFLOP/s at the median, their
    ratio to the matmul ``ceiling`` of the run's precision (GFLOP/s, bf16 for int8), and
    clips/s over torch eager fp32's when that ran before it."""
    base = None
    for entry in result["runs"]:
        if "call_s" not in entry:
            continue
        times = entry.pop("call_s")
        median_s = common.percentile(times, 0.5)
        clips = result["batch"] / median_s
        gflops = result["gflops_per_clip"] * clips
        peak = ceiling["fp32" if entry["precision"] == "fp32" else "bf16"]
        base = clips if entry["runtime"] == "torch-fp32" else base
        entry |= {
            "median_ms": median_s * 1e3,
            "best_ms": min(times) * 1e3,
            "calls": len(times),
            "clips_per_s": clips,
            "gflops_per_s": gflops,
            "ceiling_ratio": gflops / peak if peak else None,
            "speedup_vs_torch_fp32": clips / base if base else None,
        }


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
    from edge.train.timing import has_variant, time_model

    report: dict[str, Any] = {
        "threads": args.threads,
        "machine": common.machine(),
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
                if not has_variant(name, variant):
                    continue
                result = time_model(
                    name,
                    variant,
                    model_dir,
                    runtimes=args.runtimes,
                    batch=args.batch[name],
                    threads=args.threads,
                    repeat=args.repeat,
                    min_time=args.min_time,
                )
                _rates(result, report["ceiling_gflops"])
                report["results"].append(result)
                if on_result:
                    on_result(result)
    report["goals"] = _goals(report["results"])
    return report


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
    print(common.machine_line(report["machine"]))
    print(
        f"threads {report['threads']}; matmul {report['ceiling_matmul']}^2 ceiling: "
        f"fp32 {c['fp32']:.0f} GFLOP/s, bf16 {c['bf16']:.0f} GFLOP/s"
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
        require_extra("torch", "train", "hrc bench models")
    except MissingExtraError as exc:
        print(exc, file=sys.stderr)
        return 2
    args = _parser().parse_args(argv)
    args.batch = _parse_batch(args.batch)
    if args.json:
        print(json.dumps(run_bench(args), indent=2))
    else:
        _print_goals(run_bench(args, on_result=_print_progress)["goals"])
    return 0
