"""P2's window study (3.2.2, table 3): the contact CNN trained with W = 100, 200 and 300.

Each W is a variant of one network (``w100``, ``full`` = 200, ``w300``), trained by
``edge.train.trainer`` on the same dataset and seed into ``out/w{W}/`` (resumable like any
run); the study then reads each one's test-split report and writes ``contact_window.json``
and ``contact_window.md``: per-class precision and recall per W and the accuracy, in the
layout of P2's table 3.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

from edge.inference.repository import METRICS, variant_dir
from edge.train.trainer import TrainConfig, train
from shared.vocab import ContactType

__all__ = ["WINDOWS", "study"]

#: W -> the contact variant of that window.
WINDOWS = {100: "w100", 200: "full", 300: "w300"}


def _fmt(value: float) -> str:
    return "-" if value is None or math.isnan(value) else f"{value:.2f}"


def markdown(reports: dict[int, dict[str, Any]]) -> str:
    ws = sorted(reports)
    head = (
        "| class | "
        + " | ".join(f"precision W={w}" for w in ws)
        + " | "
        + " | ".join(f"recall W={w}" for w in ws)
        + " |"
    )
    lines = [head, "|---|" + "---|" * (2 * len(ws))]
    for label in (c.value for c in ContactType):
        rows = [reports[w]["per_class"][label] for w in ws]
        lines.append(
            f"| {label} | "
            + " | ".join(_fmt(r["precision"]) for r in rows)
            + " | "
            + " | ".join(_fmt(r["recall"]) for r in rows)
            + " |"
        )
    lines.append(
        "| accuracy | "
        + " | ".join(_fmt(reports[w]["accuracy"]) for w in ws)
        + " |"
        + " |" * len(ws)
    )
    lines.append("| n | " + " | ".join(str(reports[w]["n"]) for w in ws) + " |" + " |" * len(ws))
    return "\n".join(lines) + "\n"


def study(base: TrainConfig, out: Path, windows: tuple[int, ...] = (100, 200, 300)) -> dict:
    """Train each W (``base`` gives data, epochs, seed ...; model and variant are set here)."""
    out = Path(out)
    reports: dict[int, dict[str, Any]] = {}
    for w in windows:
        run = base.model_copy(
            update={"model": "contact", "variant": WINDOWS[w], "out": out / f"w{w}"}
        )
        train(run)
        metrics = variant_dir(run.out, "contact", WINDOWS[w]) / METRICS
        reports[w] = json.loads(metrics.read_text())["test"]
    result = {"windows": list(windows), "reports": {str(w): r for w, r in reports.items()}}
    (out / "contact_window.json").write_text(json.dumps(result, indent=1) + "\n")
    (out / "contact_window.md").write_text(
        "P2 table 3 form: precision and recall per contact class on the test split.\n\n"
        + markdown(reports)
    )
    return result
