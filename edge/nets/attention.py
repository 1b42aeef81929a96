"""P1's intermediate attention (III.A.3, fig. 2, eq. 5-7) for n modalities.

Each modality's feature map ``[B, C_i, *rest_i]`` is split into ``|S_i| = ceil(C_i / C_s)``
channel blocks of ``C_s = min_i(C_i) // 2`` channels, the last one zero-padded
(segmentation). The blocks of one modality are summed element-wise into ``D_i`` and
globally average-pooled (eq. 5); the modalities' pooled vectors are summed and a 1x1 conv
(+ ReLU) gives the shared representation ``G`` (connection). One linear layer maps ``G`` to
one score per block of every modality and a softmax over ALL of them gives ``W`` (eq. 6);
each block is rescaled by ``lambda + (1 - lambda) W`` (eq. 7) and the blocks are
concatenated back to ``C_i`` channels (activation).

Pooling and the block sum are both linear, so the module pools first and sums the pooled
blocks: the same ``P_i`` as eq. (5) on ``D_i``, without materialising ``D_i``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import torch
import torch.nn.functional as F
from torch import nn

from edge.errors import NetError

__all__ = ["IntermediateAttention"]


class IntermediateAttention(nn.Module):
    """Rescales n feature maps by block weights learnt from all of them together.

    ``forward(*features)`` takes one tensor per modality, channels on axis 1, any number of
    further axes (pooled over), and returns the rescaled tensors in the same shapes.
    """

    def __init__(self, channels: Sequence[int], lam: float = 0.5) -> None:
        super().__init__()
        if len(channels) < 1 or min(channels) < 2:
            raise NetError(f"attention needs modalities of >= 2 channels, got {list(channels)}")
        if not 0.0 <= lam <= 1.0:
            raise NetError(f"attention lambda must lie in [0, 1], got {lam}")
        self.channels = tuple(int(c) for c in channels)
        self.lam = float(lam)
        self.block_channels = min(self.channels) // 2
        self.blocks = tuple(math.ceil(c / self.block_channels) for c in self.channels)
        cs = self.block_channels
        self.conv = nn.Conv1d(cs, cs, kernel_size=1)
        self.relu = nn.ReLU(inplace=True)
        self.linear = nn.Linear(cs, sum(self.blocks))

    def _check(self, features: Sequence[torch.Tensor]) -> None:
        got = [tuple(f.shape) for f in features]
        if len(features) != len(self.channels) or any(
            f.ndim < 2 or f.shape[1] != c for f, c in zip(features, self.channels, strict=False)
        ):
            raise NetError(
                f"attention expects {len(self.channels)} maps with channels {self.channels} "
                f"on axis 1, got shapes {got}"
            )

    def weights(self, *features: torch.Tensor) -> torch.Tensor:
        """Eq. (5)-(6): ``W`` [B, sum_i |S_i|], modality-major, summing to 1 per sample."""
        self._check(features)
        cs = self.block_channels
        shared = None
        for f, c, n in zip(features, self.channels, self.blocks, strict=True):
            pooled = f.flatten(2).mean(dim=2) if f.ndim > 2 else f  # [B, C_i]
            if n * cs != c:  # zero-pad the last partial block
                pooled = F.pad(pooled, (0, n * cs - c))
            d = pooled.reshape(-1, n, cs).sum(dim=1)  # block sum, pooled: P_i [B, C_s]
            shared = d if shared is None else shared + d
        g = self.relu(self.conv(shared.unsqueeze(-1))).squeeze(-1)  # G [B, C_s]
        return torch.softmax(self.linear(g), dim=1)

    def forward(self, *features: torch.Tensor) -> tuple[torch.Tensor, ...]:
        w = self.weights(*features)
        cs = self.block_channels
        out = []
        start = 0
        for f, c, n in zip(features, self.channels, self.blocks, strict=True):
            scale = self.lam + (1.0 - self.lam) * w[:, start : start + n]  # eq. (7)
            start += n
            # One factor per block -> per channel, dropping the padded tail.
            scale = scale.unsqueeze(-1).expand(-1, n, cs).reshape(-1, n * cs)[:, :c]
            out.append(f * scale.reshape(-1, c, *([1] * (f.ndim - 2))))
        return tuple(out)
