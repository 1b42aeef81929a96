"""What ``hrc bench e2e`` prints: the per-video budget, the table, the plot."""

from __future__ import annotations

from pathlib import Path

__all__ = ["budget", "plot", "table"]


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
        f"{'src%':>5} {'rss MB':>7}  drops"
    )
    lines = [head, "-" * len(head)]
    for r, d in zip(runs, details, strict=True):
        drops = " ".join(f"{k}={v}" for k, v in r["drops"].items()) or "none"
        lines.append(
            f"{r['cameras']:>4} {r['rate']:>4} {r.get('pipeline_depth', 1):>4} "
            f"{r['vps']:>7.2f} {r['model_only_vps']:>7.2f} "
            f"{r['ratio']:>6.2f} {r['latency_ms']['p50']:>7.0f} {r['latency_ms']['p99']:>7.0f} "
            f"{d['reaction_ms']['p99']:>7.0f} {d['reaction_ms']['max']:>7.0f} "
            f"{r['cpu']['edge']:>6.0f} {r['cpu']['cloud']:>6.0f} {r['cpu']['sources']:>5.0f} "
            f"{r['rss_mb']:>7.0f}  {drops}"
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
