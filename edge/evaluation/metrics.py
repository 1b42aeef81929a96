"""Classification metrics with their sample counts, and Wilson intervals for rates.

``classification_report``: accuracy, macro-F1 (mean over the classes present in the truth:
a class the split does not hold has no recall to average), per-class precision, recall, F1
and support, the confusion matrix (rows true, columns predicted, in vocabulary order).
``wilson``: the Wilson score interval of a proportion (95 % by default), which stays inside
[0, 1] and is honest for small n and rates near 0 or 1, unlike the normal approximation.
``average_precision``: the area under one class's precision-recall curve from scores (P1
table IV's per-class figures and their mean, mAP). Torch-free, numpy only.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

__all__ = ["average_precision", "classification_report", "confusion", "rate", "wilson"]

_Z95 = 1.959963984540054


def confusion(truth: np.ndarray, predicted: np.ndarray, classes: int) -> np.ndarray:
    """[classes, classes] counts, rows the true class, columns the predicted one."""
    matrix = np.zeros((classes, classes), dtype=np.int64)
    np.add.at(matrix, (np.asarray(truth, int), np.asarray(predicted, int)), 1)
    return matrix


def wilson(successes: int, n: int, z: float = _Z95) -> tuple[float, float]:
    """The Wilson score interval of ``successes / n`` (NaNs for n = 0)."""
    if n == 0:
        return math.nan, math.nan
    p = successes / n
    denom = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    return max(0.0, centre - half), min(1.0, centre + half)


def rate(successes: int, n: int) -> dict[str, Any]:
    """A proportion with its count and Wilson 95 % interval, as the reports carry it."""
    low, high = wilson(successes, n)
    return {
        "rate": successes / n if n else math.nan,
        "successes": int(successes),
        "n": int(n),
        "ci95": [low, high],
    }


def classification_report(
    truth: np.ndarray, predicted: np.ndarray, labels: Sequence[str]
) -> dict[str, Any]:
    """Accuracy, macro-F1, per-class precision/recall/F1/support, confusion matrix, n."""
    truth, predicted = np.asarray(truth, int), np.asarray(predicted, int)
    k = len(labels)
    matrix = confusion(truth, predicted, k)
    n = int(matrix.sum())
    per_class, f1s = {}, []
    for i, label in enumerate(labels):
        tp = int(matrix[i, i])
        support, predicted_i = int(matrix[i].sum()), int(matrix[:, i].sum())
        precision = tp / predicted_i if predicted_i else math.nan
        recall = tp / support if support else math.nan
        if support:
            p = 0.0 if math.isnan(precision) else precision
            f1 = 2 * p * recall / (p + recall) if p + recall > 0 else 0.0
            f1s.append(f1)
        else:
            f1 = math.nan
        per_class[label] = {
            "precision": precision,
            "recall": recall,
            "f1": f1,
            "support": support,
            "predicted": predicted_i,
        }
    return {
        "n": n,
        "accuracy": float(np.trace(matrix) / n) if n else math.nan,
        "macro_f1": float(np.mean(f1s)) if f1s else math.nan,
        "per_class": per_class,
        "labels": list(labels),
        "confusion": matrix.tolist(),
    }


def average_precision(scores: np.ndarray, positive: np.ndarray) -> float:
    """Area under the precision-recall curve, as the sum over positives of the precision at
    each positive's rank (ties broken by order); NaN without positives."""
    positive = np.asarray(positive, bool)
    if not positive.any():
        return math.nan
    order = np.argsort(-np.asarray(scores, float), kind="stable")
    hits = positive[order]
    precision_at = np.cumsum(hits) / np.arange(1, len(hits) + 1)
    return float(precision_at[hits].sum() / hits.sum())
