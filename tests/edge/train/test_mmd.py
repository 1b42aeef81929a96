"""The unbiased multi-kernel MMD^2 estimator."""

from __future__ import annotations

import math

import pytest
import torch

from edge.train.mmd import mmd2_unbiased


def _by_hand(x, y, factors):
    pooled = x.tolist() + y.tolist()
    d2 = [[sum((a - b) ** 2 for a, b in zip(p, q, strict=True)) for q in pooled] for p in pooled]
    off = sorted(d2[i][j] for i in range(len(pooled)) for j in range(len(pooled)) if i != j)
    base = off[(len(off) - 1) // 2]  # torch.median: the lower of the two middle values

    def k(i, j):
        return sum(math.exp(-d2[i][j] / (2 * base * f)) for f in factors)

    m, n = len(x), len(y)
    xx = sum(k(i, j) for i in range(m) for j in range(m) if i != j) / (m * (m - 1))
    yy = sum(k(m + i, m + j) for i in range(n) for j in range(n) if i != j) / (n * (n - 1))
    xy = sum(k(i, m + j) for i in range(m) for j in range(n)) / (m * n)
    return xx + yy - 2 * xy


def test_the_estimate_is_the_formula_computed_term_by_term():
    gen = torch.Generator().manual_seed(0)
    x, y = torch.randn(4, 3, generator=gen), torch.randn(5, 3, generator=gen) + 0.7
    factors = (0.5, 1.0, 2.0)
    assert mmd2_unbiased(x, y, factors).item() == pytest.approx(_by_hand(x, y, factors), rel=1e-5)


def test_it_is_near_zero_for_one_distribution_and_grows_with_the_shift():
    gen = torch.Generator().manual_seed(1)
    x = torch.randn(200, 8, generator=gen)
    same = mmd2_unbiased(x, torch.randn(200, 8, generator=gen)).item()
    shifted = [mmd2_unbiased(x, torch.randn(200, 8, generator=gen) + s).item() for s in (0.5, 1.5)]
    assert abs(same) < 0.02 < shifted[0] < shifted[1]


def test_its_gradient_moves_the_target_toward_the_source():
    gen = torch.Generator().manual_seed(2)
    x = torch.randn(64, 4, generator=gen)
    y = (torch.randn(64, 4, generator=gen) + 2.0).requires_grad_(True)
    before = mmd2_unbiased(x, y)
    before.backward()
    with torch.no_grad():
        moved = y - 5.0 * y.grad
    assert mmd2_unbiased(x, moved).item() < before.item()


def test_fewer_than_two_samples_are_refused():
    with pytest.raises(ValueError, match="at least 2"):
        mmd2_unbiased(torch.zeros(1, 3), torch.zeros(4, 3))
