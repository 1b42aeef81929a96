"""An evaluation written out: ``results.json`` (everything) and ``results.md`` (the tables)."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

__all__ = ["markdown", "write"]


def _pct(x: float | None) -> str:
    return "-" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{100 * x:.1f}%"


def _rate(r: dict[str, Any]) -> str:
    low, high = r["ci95"]
    if not r["n"]:
        return "- (n=0)"
    return f"{_pct(r['rate'])} [{_pct(low)}, {_pct(high)}] (n={r['n']})"


def markdown(result: dict[str, Any], command: str) -> str:
    """The tables of one ``evaluate_directory`` result, with the command that made it."""
    lines = [f"Made by: `{command}`", ""]
    lines += ["| model | variant | sha256 | trained |", "|---|---|---|---|"]
    for name, m in result["models"].items():
        lines.append(f"| {name} | {m['variant']} | {m['sha256']} | {m['trained']} |")
    for set_name, models in result["sets"].items():
        lines += ["", f"## {set_name}", ""]
        lines += ["| model | accuracy | macro-F1 | n |", "|---|---|---|---|"]
        for name, r in models.items():
            lines.append(f"| {name} | {_pct(r['accuracy'])} | {_pct(r['macro_f1'])} | {r['n']} |")
        for name, r in models.items():
            lines += ["", f"### {name}: per class ({r['confusion_png']})", ""]
            lines += ["| class | precision | recall | support |", "|---|---|---|---|"]
            for label, c in r["per_class"].items():
                lines.append(
                    f"| {label} | {_pct(c['precision'])} | {_pct(c['recall'])} | {c['support']} |"
                )
            if r["safety_engineer"]:
                lines += ["", "| safety question | rate [Wilson 95 %] (n) |", "|---|---|"]
                for q, answer in r["safety_engineer"].items():
                    lines.append(f"| {q} | {_rate(answer)} |")
            if "early_prediction" in r:
                lines += ["", "| observed share | accuracy | n |", "|---|---|---|"]
                for p in r["early_prediction"]:
                    lines.append(f"| <= {p['observed']:.0%} | {_pct(p['accuracy'])} | {p['n']} |")
            if "int8" in r:
                q = r["int8"]
                lines += [
                    "",
                    f"int8 vs fp32: top-1 agreement {_rate(q['top1_agreement'])}, accuracy "
                    f"fp32 {_pct(q['fp32_accuracy'])}, int8 {_pct(q['int8_accuracy'])}",
                ]
            if "ablation" in r:
                a = r["ablation"]
                lines += ["", "| stream (torch, fp32) | accuracy | n |", "|---|---|---|"]
                for stream in ("fusion", "rgb", "skeleton"):
                    lines.append(f"| {stream} | {_pct(a[stream])} | {a['n']} |")
    for set_name, sep in result.get("separation", {}).items():
        lines += ["", f"## Separation monitor on {set_name} (truth: the simulator's geometry)", ""]
        lines += [
            "| recording | danger recall (dangerous_observation) | false stops (passing, "
            "observation) | distance error p50 / p95 m (n) |",
            "|---|---|---|---|",
        ]
        for name, r in [("all", sep["all"]), *sep["recordings"].items()]:
            e = r["distance_error_m"]
            err = "-" if e["p50"] is None else f"{e['p50']:.3f} / {e['p95']:.3f} ({e['n']})"
            lines.append(
                f"| {name} | {_rate(r['danger_recall'])} | {_rate(r['false_stop_rate'])} | {err} |"
            )
    if "sanity" in result:
        lines += ["", "## Real recordings: the source-domain skeleton model's top 3", ""]
        lines += ["| recording | truth | top 3 (probability) |", "|---|---|---|"]
        for row in result["sanity"]:
            top = ", ".join(f"{label} ({p:.2f})" for label, p in row["top3"])
            lines.append(f"| {row['recording']} | {row['truth']} | {top} |")
    return "\n".join(lines) + "\n"


def write(result: dict[str, Any], out: Path, command: str) -> tuple[Path, Path]:
    out.mkdir(parents=True, exist_ok=True)
    j = out / "results.json"
    j.write_text(json.dumps({**result, "command": command}, indent=1, default=str) + "\n")
    md = out / "results.md"
    md.write_text(markdown(result, command))
    return j, md
