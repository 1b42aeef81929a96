"""``hrc bench detection``: the contact model's own detection delay, offline, on twin recordings.

The term a trained model adds to the pipeline's reaction time (``hrc bench reaction``): how
long after an incidental contact begins the edge's contact path first says incidental (the
label that makes the cloud stop under every safety state). Each contact recording of the
index is fed batch by batch, in its own time, through the edge's code path: the
``ContactMonitor`` of ``edge/pipeline/contact.py`` (ring buffer, W-sample window, the
manifest's normalisation, a run every ``--stride`` samples, eq. (1) beside it) with the
model's ONNX file on onnxruntime. Times are the recordings' sample times, so the figure is
the model's and the stride's, not this box's speed.

Per incidental contact (ground truth: the labels' ``contact`` and ``contact_onset``): the
delay from its onset to the newest sample of the first window whose result is an incidental
label (either link: the cloud's level is the same); a contact is missed when no such result
comes before the window has slid past its end. Also counted: windows said incidental outside
any incidental contact (stops without a collision), eq. (1)'s delay for the same contacts, and
this box's mean wall ms per contact run (``run_ms_mean``, which adds to the delay live).

    hrc bench detection --models DIR [--index /work/data/small-heldout/index.json] [--json]
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import dataclass
from pathlib import Path

from hrc.benchmarks import common

__all__ = ["Contact", "delays", "main"]

_INCIDENTAL = ("incidental_link5", "incidental_link6")


@dataclass
class Contact:
    """One ground-truth incidental contact: onset and end in sample seconds, and the first
    sample times at which the model and eq. (1) reported it (None: not yet)."""

    onset: float
    end: float | None = None
    model_at: float | None = None
    threshold_at: float | None = None


def delays(path: Path, model, shape, thresholds: list[float], stride: int) -> dict:
    """One recording through the edge's contact path: its incidental contacts, and how many
    windows said incidental outside them."""
    import numpy as np

    from edge.metrics import EdgeMetrics
    from edge.pipeline.contact import ContactMonitor
    from edge.twin.recording import Label, RecordingReader
    from shared.keys import parse_key
    from shared.wire import decode_joints

    metrics = EdgeMetrics()
    monitor = ContactMonitor(
        model,
        mean=shape.mean,
        std=shape.std,
        thresholds=thresholds,
        window=shape.window,
        stride=stride,
        capacity=2 * shape.window,
        max_age_s=1e9,
        metrics=metrics,
    )
    reader = RecordingReader(path)
    contacts: dict[float, Contact] = {}
    current: Contact | None = None
    false_windows = windows = 0
    slide = shape.window / 200.0  # seconds a sample stays in the window at 200 Hz
    for item in reader.items():
        if isinstance(item, Label):
            label = item.contact.value if item.contact is not None else None
            if label in _INCIDENTAL and item.contact_onset is not None:
                current = contacts.setdefault(item.contact_onset, Contact(item.contact_onset))
            elif current is not None and current.end is None:
                current.end, current = item.t, None
            continue
        stream = parse_key(item.key)
        if not item.key.endswith("/joints"):
            continue
        batch = decode_joints(item.data)
        monitor.on_samples(stream.cell, stream.node, batch)
        if not monitor.run_due():
            continue
        result = monitor.result(stream.cell, stream.node)
        if result is None:
            continue
        windows += 1
        said = result.estimate is not None and result.estimate.label.value in _INCIDENTAL
        t = float(np.asarray(batch.t)[-1])
        open_ = [
            c for c in contacts.values() if c.onset <= t and (c.end is None or t <= c.end + slide)
        ]
        if said and not open_:
            false_windows += 1
        for c in open_:
            if said and c.model_at is None:
                c.model_at = t
            if result.threshold and c.threshold_at is None:
                c.threshold_at = t
    run_s = metrics.registry.get_sample_value(
        "hrc_edge_inference_seconds_sum", {"model": "contact"}
    )
    return {
        "contacts": list(contacts.values()),
        "windows": windows,
        "false_windows": false_windows,
        "run_s": run_s or 0.0,
    }


def main(argv: list[str]) -> int:
    from edge.inference.models import OnnxModel
    from edge.inference.repository import Repository
    from edge.inference.shapes import ContactShape
    from edge.settings import DEFAULT_CONTACT_THRESHOLDS

    p = argparse.ArgumentParser(prog="hrc bench detection", description=__doc__.split("\n\n")[0])
    p.add_argument("--models", type=Path, required=True, help="a model repository")
    p.add_argument("--index", type=Path, default=Path("/work/data/small-heldout/index.json"))
    p.add_argument("--stride", type=int, default=10, help="samples between contact runs")
    p.add_argument("--json", action="store_true")
    args = p.parse_args(argv)
    manifest, onnx_path = Repository.open(args.models).model("contact")
    model = OnnxModel(manifest, onnx_path, threads=1)
    shape = ContactShape.of(manifest)
    index = json.loads(args.index.read_text())
    files = [
        args.index.parent / r["file"] for r in index["recordings"] if r.get("scenario") == "contact"
    ]
    contacts: list[Contact] = []
    windows = false_windows = 0
    run_s = 0.0
    for f in files:
        got = delays(f, model, shape, list(DEFAULT_CONTACT_THRESHOLDS), args.stride)
        contacts += got["contacts"]
        windows += got["windows"]
        false_windows += got["false_windows"]
        run_s += got["run_s"]
    model_d = [c.model_at - c.onset for c in contacts if c.model_at is not None]
    eq1_d = [c.threshold_at - c.onset for c in contacts if c.threshold_at is not None]
    report = {
        "machine": common.machine(),
        "model": f"contact {manifest.variant} ({'trained' if manifest.trained else 'untrained'})",
        "recordings": len(files),
        "stride": args.stride,
        "window": shape.window,
        "incidental_contacts": len(contacts),
        "detected": len(model_d),
        "model_delay_ms": common.summary_ms(model_d),
        "threshold_detected": len(eq1_d),
        "threshold_delay_ms": common.summary_ms(eq1_d),
        "windows": windows,
        "incidental_outside_contacts": false_windows,
        # this box's wall time per contact run (batch 1), which adds to the delay live
        "run_ms_mean": round(1000 * run_s / windows, 2) if windows else None,
    }
    if args.json:
        print(json.dumps(report, indent=2))
    else:
        m = report["model_delay_ms"]
        print(
            f"hrc bench detection: {report['model']}, {len(files)} recordings, stride "
            f"{args.stride}, W {shape.window}: {len(model_d)}/{len(contacts)} incidental "
            f"contacts detected, delay p50 {m['p50']} ms, p99 {m['p99']} ms, max "
            f"{m['max']} ms; {false_windows}/{windows} windows said incidental outside "
            "a contact"
        )
        print(common.machine_line(report["machine"]))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
