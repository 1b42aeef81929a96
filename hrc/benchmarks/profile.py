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

The jobs, one module each: ``profile_graph`` (network parts, MACs from the ONNX graph),
``profile_layers`` (the two runtimes' per-layer profilers, the int8 ceiling),
``profile_levers`` (the levers runner; ``profile_ortov`` is its probe in the other
interpreter), and this module (the run, the goals, the printing). What needs torch (the
exports, the inputs of the networks' shapes, torch eager) is ``edge.train.timing``, imported
when the benchmark runs (the train extra). The report carries the machine (``"machine"``) and
the load average at the start, after the profile and at the end, and prints them.

    hrc bench profile --model fusion --variant full --levers --json
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path
from typing import Any

from hrc.benchmarks import common
from hrc.benchmarks.profile_graph import PartMap, count_macs
from hrc.benchmarks.profile_layers import (
    Inputs,
    int8_matmul_ceiling,
    profile_onnxruntime,
    profile_openvino,
)
from hrc.benchmarks.profile_levers import run_levers
from shared.errors import MissingExtraError
from shared.extras import require_extra

__all__ = ["main", "run_profile"]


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


def run_profile(args: argparse.Namespace) -> dict[str, Any]:
    """The JSON-able report of ``hrc bench profile`` for parsed ``args``."""
    from edge.train.timing import ensure_exports, example_inputs

    report: dict[str, Any] = {
        "model": args.model,
        "variant": args.variant,
        "backend": args.backend,
        "precision": args.precision,
        "int8_all": args.int8_all,
        "threads": args.threads,
        "batch": args.batch,
        "machine": common.machine(),
        "loadavg_start": common.loadavg(),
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
        inputs = example_inputs(args.model, args.variant, args.batch)
        prof = _profile(args.backend, path, inputs, args, PartMap(fp32))
        for part in prof["parts"]:
            gop = report["gop_by_part"].get(part["part"], 0.0)
            part["gop_per_clip"] = gop
            part["gops"] = gop / (part["ms"] / 1e3) if part["ms"] > 0 else None
        report["profile"] = prof
        report["clips_per_s"] = 1e3 / prof["wall_ms_per_clip"]
        report["achieved_gops"] = report["gop_per_clip"] * report["clips_per_s"]
        report["loadavg_after_profile"] = common.loadavg()
        if args.levers or args.ceiling:
            report["int8_ceiling"] = int8_matmul_ceiling(
                args.threads, args.ceiling_size, calls=args.ceiling_calls
            )
            report["achieved_over_int8_ceiling"] = (
                report["achieved_gops"] / report["int8_ceiling"]["gops"]
            )
        if args.levers:
            report["levers"] = run_levers(args, fp32, int8, int8_all)
            report["goals"] = _goals(report)
    report["loadavg_end"] = common.loadavg()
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
    print(common.machine_line(report["machine"]))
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
        require_extra("torch", "train", "hrc bench profile")
    except MissingExtraError as exc:
        print(exc, file=sys.stderr)
        return 2
    report = run_profile(args)
    if args.json:
        print(json.dumps(report, indent=2, default=str))
    else:
        _print(report)
    return 0
