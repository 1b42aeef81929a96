"""Classification metrics, Wilson intervals and average precision against hand-worked values."""

from __future__ import annotations

import math

import numpy as np
import pytest

from edge.evaluation.metrics import average_precision, classification_report, rate, wilson


def test_the_report_of_a_small_confusion():
    truth = np.array([0, 0, 0, 1, 1, 2])
    predicted = np.array([0, 0, 1, 1, 0, 2])
    report = classification_report(truth, predicted, ["a", "b", "c", "d"])
    assert report["confusion"] == [[2, 1, 0, 0], [1, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 0]]
    assert report["accuracy"] == pytest.approx(4 / 6) and report["n"] == 6
    a, b, c = (report["per_class"][k] for k in "abc")
    assert (a["precision"], a["recall"]) == (pytest.approx(2 / 3), pytest.approx(2 / 3))
    assert (b["precision"], b["recall"]) == (0.5, 0.5)
    assert (c["precision"], c["recall"], c["f1"]) == (1.0, 1.0, 1.0)
    # Macro-F1 over the classes the truth holds (d has no support: no recall to average).
    assert report["macro_f1"] == pytest.approx((2 / 3 + 0.5 + 1.0) / 3)
    assert math.isnan(report["per_class"]["d"]["recall"])


def test_wilson_matches_the_textbook_values():
    # 8 of 10: Wilson 95 % interval [0.490, 0.943] (Newcombe 1998, method 3).
    low, high = wilson(8, 10)
    assert (round(low, 3), round(high, 3)) == (0.49, 0.943)
    # 0 of 20 still has an upper bound above zero, unlike the normal approximation.
    assert wilson(0, 20)[0] == 0.0 and wilson(0, 20)[1] == pytest.approx(0.161, abs=1e-3)
    assert all(math.isnan(x) for x in wilson(0, 0))
    assert rate(3, 4)["n"] == 4 and rate(3, 4)["rate"] == 0.75


def test_average_precision_is_the_mean_precision_at_each_positive():
    scores = np.array([0.9, 0.8, 0.7, 0.6, 0.5])
    positive = np.array([1, 0, 1, 0, 1], bool)
    assert average_precision(scores, positive) == pytest.approx((1 + 2 / 3 + 3 / 5) / 3)
    assert math.isnan(average_precision(scores, np.zeros(5, bool)))
