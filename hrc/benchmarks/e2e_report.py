"""What ``hrc bench e2e`` prints: the per-video budget, the goals' verdicts, the table, the
plot.

The goals, one per rate (docs/performance.md, "Goals and the loaded box"):

- rate ``30`` (the edge keeps up with its cameras): at least ``GOAL_SERVED`` of the offered
  videos/s reach the cloud and capture -> robot p99 is at most ``GOAL_P99_MS``;
- rate ``max`` (the edge keeps up with its fast models): ``ratio`` (vps / model-only vps)
  at least ``GOAL_RATIO``.

A row gets no verdict on a loaded box: when the 1-minute load average before the run, or
after it less the run's own processes (their CPU as cores kept busy), exceeds the cores by
more than one, other work shaped its numbers; the row says so instead of pass or fail.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

__all__ = ["GOAL_P99_MS", "GOAL_RATIO", "GOAL_SERVED", "budget", "plot", "table", "verdict"]

GOAL_SERVED = 0.95  # share of the offered videos/s at rate 30
GOAL_P99_MS = 300.0  # capture -> robot at rate 30
GOAL_RATIO = 0.9  # vps / model-only vps at rate max


def others_load(load: dict[str, Any]) -> float:
    """The load other work put on the box: the higher of the 1-minute load average before
    the run and after it less the run's own processes (``own``: cores they kept busy)."""
    return max(load["before"], load["after"] - load.get("own", 0.0))


def verdict(row: dict[str, Any], detail: dict[str, Any]) -> tuple[str | None, str]:
    """(``pass`` / ``fail``, the goal with the row's numbers), or (None, why not) when the
    box was loaded (``row["load"]``: ``before``, ``after``, ``own``, ``cores``)."""
    load = row["load"]
    busy = others_load(load)
    if busy > load["cores"] + 1:
        return None, f"loaded box: load {busy:.2f} on {load['cores']} cores, no verdict"
    if row["rate"] == "max":
        ok = row["ratio"] >= GOAL_RATIO
        goal = f"ratio {row['ratio']:.2f} >= {GOAL_RATIO}"
    else:
        offered = detail["offered_vps"]
        p99 = row["latency_ms"]["p99"]
        ok = row["vps"] >= GOAL_SERVED * offered and p99 <= GOAL_P99_MS
        goal = (
            f"vps {row['vps']:.2f} >= {GOAL_SERVED} x {offered:.2f} offered, "
            f"p99 {p99:.0f} <= {GOAL_P99_MS:.0f} ms"
        )
    return ("pass" if ok else "fail"), goal


def budget(
    cpu: dict[str, float], timers: dict[str, float], videos: int, seconds: float
) -> dict[str, float | None]:
    """Per video: each process's CPU ms (``cpu_*``) and the edge's own timers, wall ms in
    its worker and uplink (``edge_*``; ``edge_tick_other``: the tick's time outside
    preprocessing and the two models, building predictions and handing them on)."""
    if not videos:
        return {}
    per = {f"cpu_{name}": pct / 100 * seconds * 1000 / videos for name, pct in cpu.items()}
    t = {k.removeprefix("timer:"): 1000 * v / videos for k, v in timers.items()}
    models = t.get("inference:fusion", 0.0) + t.get("inference:safety", 0.0)
    per.update(
        edge_preprocess=t.get("preprocess"),
        edge_fusion=t.get("inference:fusion"),
        edge_safety=t.get("inference:safety"),
        edge_contact=t.get("inference:contact"),
        edge_tick_other=t.get("tick", 0.0) - t.get("preprocess", 0.0) - models,
        edge_uplink_post=t.get("uplink_post"),
        edge_prepare_blocked=t.get("pipeline_blocked"),
    )
    return {k: None if v is None else round(v, 2) for k, v in per.items()}


def table(runs: list[dict], details: list[dict]) -> str:
    head = (
        f"{'cams':>4} {'rate':>4} {'pipe':>4} {'vps':>7} {'model':>7} {'ratio':>6} "
        f"{'p50 ms':>7} {'p99 ms':>7} {'react99':>7} {'reactmx':>7} {'edge%':>6} {'cloud%':>6} "
        f"{'src%':>5} {'rss MB':>7} {'load':>11}  drops; verdict"
    )
    lines = [head, "-" * len(head)]
    for r, d in zip(runs, details, strict=True):
        drops = " ".join(f"{k}={v}" for k, v in r["drops"].items()) or "none"
        load = r.get("load")
        span = f"{load['before']:.1f}->{load['after']:.1f}" if load else "-"
        said = r.get("verdict_reason", "")
        said = f"{r['verdict']}: {said}" if r.get("verdict") else said
        lines.append(
            f"{r['cameras']:>4} {r['rate']:>4} {r.get('pipeline_depth', 1):>4} "
            f"{r['vps']:>7.2f} {r['model_only_vps']:>7.2f} "
            f"{r['ratio']:>6.2f} {r['latency_ms']['p50']:>7.0f} {r['latency_ms']['p99']:>7.0f} "
            f"{d['reaction_ms']['p99']:>7.0f} {d['reaction_ms']['max']:>7.0f} "
            f"{r['cpu']['edge']:>6.0f} {r['cpu']['cloud']:>6.0f} {r['cpu']['sources']:>5.0f} "
            f"{r['rss_mb']:>7.0f} {span:>11}  {drops}; {said or '-'}"
        )
    return "\n".join(lines)


def plot(runs: list[dict], path: Path) -> None:
    """vps against cameras, one line per rate, with the model-only vps beside (PNG)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 3.6), dpi=110)
    for rate in dict.fromkeys(r["rate"] for r in runs):
        rows = sorted((r for r in runs if r["rate"] == rate), key=lambda r: r["cameras"])
        cams = [r["cameras"] for r in rows]
        label = "30 fps per camera" if rate == "30" else "as fast as the edge takes"
        ax.plot(cams, [r["vps"] for r in rows], marker="o", label=f"vps at the cloud, {label}")
        if rate == "max":
            ax.plot(
                cams,
                [r["model_only_vps"] for r in rows],
                ls="--",
                marker="x",
                label="model-only vps (same models, batch = cameras)",
            )
    ax.set_xlabel("cameras")
    ax.set_ylabel("videos per second")
    ax.set_xticks(sorted({r["cameras"] for r in runs}))
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    ax.set_title(f"hrc bench e2e: {runs[0]['models']}, {runs[0]['backend']}", fontsize=8)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
