"""PNG figures of an evaluation (matplotlib with the Agg backend: no display needed)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # files only; must precede pyplot
import matplotlib.pyplot as plt
import numpy as np

__all__ = ["confusion_png", "curve_png"]


def confusion_png(
    matrix: Sequence[Sequence[int]], labels: Sequence[str], title: str, path: Path
) -> Path:
    """Counts with row-normalised shading (rows: true class, columns: predicted)."""
    m = np.asarray(matrix, dtype=float)
    rows = m.sum(axis=1, keepdims=True)
    shade = np.divide(m, rows, out=np.zeros_like(m), where=rows > 0)
    size = 1.2 + 0.75 * len(labels)
    fig, ax = plt.subplots(figsize=(size + 1.5, size))
    im = ax.imshow(shade, cmap="Blues", vmin=0, vmax=1)
    ax.set_xticks(range(len(labels)), labels, rotation=40, ha="right", fontsize=8)
    ax.set_yticks(range(len(labels)), labels, fontsize=8)
    ax.set_xlabel("predicted")
    ax.set_ylabel("true")
    for i in range(len(labels)):
        for j in range(len(labels)):
            colour = "white" if shade[i, j] > 0.6 else "black"
            ax.text(j, i, f"{int(m[i, j])}", ha="center", va="center", color=colour, fontsize=8)
    ax.set_title(title, fontsize=9)
    fig.colorbar(im, ax=ax, fraction=0.046, label="share of the true class")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def curve_png(
    series: dict[str, list[tuple[float, float, float, float]]],
    title: str,
    path: Path,
    *,
    xlabel: str = "observed share of the action",
) -> Path:
    """Lines of (x, y, ci_low, ci_high) per series name, with their 95 % bands."""
    fig, ax = plt.subplots(figsize=(6, 4))
    for name, points in series.items():
        pts = [p for p in points if np.isfinite(p[1])]
        if not pts:
            continue
        x, y, lo, hi = (np.array(v) for v in zip(*pts, strict=True))
        ax.plot(x, y, marker="o", label=name)
        ax.fill_between(x, lo, hi, alpha=0.15)
    ax.set_xlabel(xlabel)
    ax.set_ylabel("accuracy")
    ax.set_ylim(0, 1.02)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(title, fontsize=9)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
