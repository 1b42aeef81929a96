"""The levers of ``hrc bench profile --levers``: the same network run every other way that
might make it faster (torch eager, OpenVINO hints, async requests, batches, onnxruntime, every
convolution int8, the onnxruntime OpenVINO execution provider), each a timed unit, timed in
rotated rounds and paired round by round with a reference lever.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from hrc.benchmarks import common
from hrc.benchmarks.profile_layers import Inputs, ov_compile

__all__ = ["Unit", "interleave", "pair", "rate", "run_levers"]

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

    compiled = ov_compile(path, inputs, threads, precision, profiling=False, hint=hint)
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


def interleave(levers: list[dict[str, Any]], units: dict[str, Unit], rounds: int) -> None:
    """Warm every unit once, then ``rounds`` rounds that time each unit once, the order
    rotated every round: on a shared box the load drifts over minutes, and interleaving
    puts every lever under the same drift, so their ratios hold even where their absolute
    numbers do not. Per lever the median (nearest rank) clips/s over the rounds."""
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
            seconds = common.percentile(times[entry["lever"]], 0.5)
            clips = units[entry["lever"]][1]
            entry |= units[entry["lever"]][2]
            entry["ms_per_unit"] = seconds * 1e3
            entry["clips_per_unit"] = clips
            entry["clips_per_s"] = clips / seconds
            entry["clips_per_s_rounds"] = [clips / t for t in times[entry["lever"]]]


_ORTOV_PROBE = Path(__file__).with_name("profile_ortov.py")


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
    result["ms_per_call"] = common.percentile(result.pop("call_ms"), 0.5)
    result["clips_per_s"] = next(iter(inputs.values())).shape[0] * 1e3 / result["ms_per_call"]
    return result


def run_levers(
    args: argparse.Namespace, fp32: Path, int8: Path | None, int8_all: Path | None
) -> list[dict[str, Any]]:
    """Every lever of ``args.model``/``args.variant`` that can run here (one that cannot is an
    ``error`` entry): built, then timed together (``interleave``) and paired with ``ov-int8``;
    with ``args.ortov_python`` the onnxruntime OpenVINO EP in that interpreter after them.
    The torch eager lever and the inputs come from ``edge.train.timing`` (the train extra)."""
    from edge.train.timing import example_inputs, torch_unit

    name, variant, threads = args.model, args.variant, args.threads
    one = example_inputs(name, variant, 1)
    plan: list[tuple[str, str, Callable[[], Unit]]] = [
        ("torch-fp32", "torch eager fp32", lambda: torch_unit(name, variant, one, threads)),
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
                lambda: _ov_unit(int8, example_inputs(name, variant, 2), threads, "int8"),
            ),
            (
                "ov-int8-batch4",
                "as ov-int8, batch 4 (4 cameras per call)",
                lambda: _ov_unit(int8, example_inputs(name, variant, 4), threads, "int8"),
            ),
            (
                "ov-int8-throughput-batch2",
                "as ov-int8, batch 2, THROUGHPUT, 2 async requests",
                lambda: _ov_unit(
                    int8, example_inputs(name, variant, 2), threads, "int8", "THROUGHPUT", 2
                ),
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
    load_before = common.loadavg()
    interleave(levers, units, args.calls)
    pair(levers, "ov-int8")
    for entry in levers:
        if entry["lever"] in units:
            entry["loadavg_before"], entry["loadavg_after"] = load_before, common.loadavg()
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
                "loadavg_before": common.loadavg(),
            }
            ref = units.get("ov-int8")
            try:
                entry |= _ortov(args.ortov_python, path, one, threads, args.calls)
            except Exception as exc:  # reported, not fatal
                entry["error"] = f"{type(exc).__name__}: {exc}"[:400]
            if ref is not None:
                entry["ov_int8_same_window_clips_per_s"] = rate(ref, args.calls)
            entry["loadavg_after"] = common.loadavg()
            levers.append(entry)
    return levers


def pair(levers: list[dict[str, Any]], reference: str) -> None:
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
        entry[f"paired_vs_{reference}"] = common.percentile(ratios, 0.5)
        entry[f"faster_than_{reference}_rounds"] = f"{sum(r > 1 for r in ratios)}/{len(ratios)}"


def rate(unit: Unit, calls: int) -> float:
    """Clips/s of ``unit`` over ``calls`` timed calls (median, nearest rank)."""
    times = []
    for _ in range(calls):
        start = time.perf_counter()
        unit[0]()
        times.append(time.perf_counter() - start)
    return unit[1] / common.percentile(times, 0.5)
