"""Multi-kernel Gaussian MMD^2, the standard unbiased estimator (Gretton et al., JMLR 2012).

P1's eq. (8) is malformed (DESIGN.md section 12); this is the estimator it stands for. For
samples ``x`` (m rows) and ``y`` (n rows) and the kernel ``k(a, b) = sum_u exp(-|a - b|^2 /
(2 sigma_u^2))``::

    MMD^2_u = 1/(m(m-1)) sum_{i != j} k(x_i, x_j) + 1/(n(n-1)) sum_{i != j} k(y_i, y_j)
              - 2/(mn) sum_{i, j} k(x_i, y_j)

Unbiased, so it can be slightly negative when the two distributions are equal. The
bandwidths are ``base * factor`` for ``factors`` (default 1/4 ... 4, five kernels) with
``base`` the median squared distance of the pooled samples (the median heuristic),
detached so the features cannot shrink the kernel instead of moving.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import nn

__all__ = ["FACTORS", "MmdHead", "mmd2_unbiased"]

FACTORS: tuple[float, ...] = (0.25, 0.5, 1.0, 2.0, 4.0)


def mmd2_unbiased(
    x: torch.Tensor, y: torch.Tensor, factors: Sequence[float] = FACTORS
) -> torch.Tensor:
    """The unbiased multi-kernel MMD^2 of ``x`` [m, d] and ``y`` [n, d] (m, n >= 2)."""
    m, n = x.shape[0], y.shape[0]
    if m < 2 or n < 2:
        raise ValueError(f"MMD^2 needs at least 2 samples on each side, got {m} and {n}")
    x, y = x.float(), y.float()
    pooled = torch.cat([x, y])
    d2 = torch.cdist(pooled, pooled).pow(2)
    off = ~torch.eye(m + n, dtype=torch.bool)
    base = d2[off].median().detach().clamp_min(1e-6)
    kernel = sum(torch.exp(-d2 / (2 * base * f)) for f in factors)
    kxx, kyy, kxy = kernel[:m, :m], kernel[m:, m:], kernel[:m, m:]
    sum_xx = kxx.sum() - kxx.diagonal().sum()
    sum_yy = kyy.sum() - kyy.diagonal().sum()
    return sum_xx / (m * (m - 1)) + sum_yy / (n * (n - 1)) - 2 * kxy.mean()


class MmdHead(nn.Module):
    """P1's domain-adaptation module theta_m for one stream: a fully connected layer on the
    extractor's pooled features, in whose output source and target are compared."""

    def __init__(self, features: int, width: int = 64) -> None:
        super().__init__()
        self.fc = nn.Linear(features, width)

    def forward(self, source: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
        return mmd2_unbiased(self.fc(source), self.fc(target))
