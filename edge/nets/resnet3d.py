"""P1's visual stream, table I: a per-frame 2D stem, then inflated 3D bottleneck stages.

``ResNet(ndim=3)`` is the stream: input ``[B, 3, T, H, W]`` is reshaped to ``B * T`` images
for the 7x7/2 conv (64) + BN + ReLU + 3x3/2 max pool (Video2Img), back to a video
(Img2Video), then four bottleneck stages (Res2..Res5) whose middle convs are
``kt x 3 x 3`` (kt = 3 in P1) with temporal stride 1, global average pooling and a dense
layer. ``ResNet(ndim=2)`` is its 2D twin (same widths, same parameter names): the source of
weights that ``edge.nets.inflate`` inflates into the 3D stream.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Literal

import torch
from torch import nn

from edge.errors import NetError

__all__ = ["STAGE_NAMES", "Bottleneck", "ResNet"]

STAGE_NAMES = ("res2", "res3", "res4", "res5")
# Spatial stride of each stage's first block: Res2 keeps the stem's resolution.
_STAGE_STRIDES = (1, 2, 2, 2)


def _conv(ndim: int, c_in: int, c_out: int, kernel: int, stride: int, kt: int) -> nn.Module:
    """A bias-free conv: 2D ``kernel x kernel`` or 3D ``kt x kernel x kernel``, spatial stride
    ``stride``, temporal stride 1, 'same' padding."""
    if ndim == 2:
        return nn.Conv2d(c_in, c_out, kernel, stride, kernel // 2, bias=False)
    return nn.Conv3d(
        c_in,
        c_out,
        (kt, kernel, kernel),
        (1, stride, stride),
        (kt // 2, kernel // 2, kernel // 2),
        bias=False,
    )


def _bn(ndim: int, channels: int) -> nn.Module:
    return nn.BatchNorm2d(channels) if ndim == 2 else nn.BatchNorm3d(channels)


class Bottleneck(nn.Module):
    """1x1(x1) -> kt x 3 x 3 (stride on the middle conv) -> 1x1(x1), BN each, shortcut."""

    def __init__(
        self, ndim: int, c_in: int, mid: int, c_out: int, stride: int, temporal_kernel: int
    ) -> None:
        super().__init__()
        self.conv1 = _conv(ndim, c_in, mid, 1, 1, 1)
        self.bn1 = _bn(ndim, mid)
        self.conv2 = _conv(ndim, mid, mid, 3, stride, temporal_kernel)
        self.bn2 = _bn(ndim, mid)
        self.conv3 = _conv(ndim, mid, c_out, 1, 1, 1)
        self.bn3 = _bn(ndim, c_out)
        self.relu = nn.ReLU(inplace=True)
        self.downsample: nn.Module | None = None
        if stride != 1 or c_in != c_out:
            self.downsample = nn.Sequential(
                _conv(ndim, c_in, c_out, 1, stride, 1), _bn(ndim, c_out)
            )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        shortcut = x if self.downsample is None else self.downsample(x)
        y = self.relu(self.bn1(self.conv1(x)))
        y = self.relu(self.bn2(self.conv2(y)))
        y = self.bn3(self.conv3(y))
        return self.relu(y + shortcut)


class Stem(nn.Module):
    """The per-frame 2D part of table I: 7x7/2 conv, BN, ReLU, 3x3/2 max pool."""

    def __init__(self, width: int) -> None:
        super().__init__()
        self.conv = nn.Conv2d(3, width, 7, 2, 3, bias=False)
        self.bn = nn.BatchNorm2d(width)
        self.relu = nn.ReLU(inplace=True)
        self.pool = nn.MaxPool2d(3, 2, 1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.pool(self.relu(self.bn(self.conv(x))))


class ResNet(nn.Module):
    """Bottleneck ResNet; ``ndim=3`` is P1's inflated visual stream, ``ndim=2`` its twin."""

    def __init__(
        self,
        *,
        ndim: Literal[2, 3],
        stem_width: int,
        depths: Sequence[int],
        widths: Sequence[int],
        expansion: int,
        temporal_kernel: int,
        num_classes: int,
        dropout: float,
    ) -> None:
        super().__init__()
        if len(depths) != len(STAGE_NAMES) or len(widths) != len(STAGE_NAMES):
            raise NetError(
                f"ResNet needs {len(STAGE_NAMES)} depths and widths, got {list(depths)} "
                f"and {list(widths)}"
            )
        self.ndim = ndim
        self.stem = Stem(stem_width)
        c_in = stem_width
        for name, depth, c_out, stride in zip(
            STAGE_NAMES, depths, widths, _STAGE_STRIDES, strict=True
        ):
            if c_out % expansion:
                raise NetError(f"{name} width {c_out} is not a multiple of {expansion}")
            blocks = []
            for b in range(depth):
                blocks.append(
                    Bottleneck(
                        ndim,
                        c_in,
                        c_out // expansion,
                        c_out,
                        stride if b == 0 else 1,
                        temporal_kernel,
                    )
                )
                c_in = c_out
            self.add_module(name, nn.Sequential(*blocks))
        self.dropout = nn.Dropout(dropout)
        self.fc = nn.Linear(widths[-1], num_classes)

    def stage(self, name: str) -> nn.Module:
        return self.get_submodule(name)

    def embed(self, x: torch.Tensor) -> torch.Tensor:
        """The stem; for ``ndim=3`` with Video2Img / Img2Video around it (``[B, 3, T, H, W]``
        in, ``[B, C, T, H/4, W/4]`` out)."""
        if self.ndim == 2:
            return self.stem(x)
        t = x.shape[2]
        frames = x.transpose(1, 2).reshape(-1, x.shape[1], x.shape[3], x.shape[4])
        y = self.stem(frames)
        return y.reshape(-1, t, y.shape[1], y.shape[2], y.shape[3]).transpose(1, 2)

    def features(self, x: torch.Tensor) -> torch.Tensor:
        """Stem and all four stages: the map before pooling."""
        x = self.embed(x)
        for name in STAGE_NAMES:
            x = self.stage(name)(x)
        return x

    def classify(self, x: torch.Tensor) -> torch.Tensor:
        """Global average pooling over all non-channel axes, dropout, dense layer."""
        return self.fc(self.dropout(x.flatten(2).mean(dim=2)))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.classify(self.features(x))
