"""uint8 pixels -> normalised float inside the graph (``edge.model_contract``).

The image inputs of the fusion and safety networks are uint8 ``[B, 3, T, H, W]`` RGB. The
first op of each graph turns them into ``(pixel * scale - mean) / std`` per channel, folded
into one multiply-add: ``pixel * (scale / std) - mean / std``. The constants are buffers that
are not saved in state dicts (they come from the config, not from training), so a change to
them never breaks saved weights; it changes the architecture version instead.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import nn

from edge.errors import NetError
from edge.model_contract import PIXEL_SCALE

__all__ = ["PixelNormalise"]


class PixelNormalise(nn.Module):
    """uint8 ``[B, 3, ...]`` -> float32 ``(x * scale - mean) / std`` per channel (axis 1)."""

    def __init__(
        self, mean: Sequence[float], std: Sequence[float], scale: float = PIXEL_SCALE
    ) -> None:
        super().__init__()
        if len(mean) != 3 or len(std) != 3 or min(std) <= 0:
            raise NetError(f"expected 3 means and 3 positive stds, got {mean} and {std}")
        m = torch.tensor(mean, dtype=torch.float32)
        s = torch.tensor(std, dtype=torch.float32)
        shape = (1, 3, 1, 1, 1)
        self.register_buffer("gain", (scale / s).reshape(shape), persistent=False)
        self.register_buffer("offset", (-m / s).reshape(shape), persistent=False)

    def forward(self, pixels: torch.Tensor) -> torch.Tensor:
        if pixels.dtype != torch.uint8:
            raise NetError(f"pixels: got {pixels.dtype}, expected uint8 (0..255 RGB)")
        return pixels.to(torch.float32) * self.gain + self.offset
