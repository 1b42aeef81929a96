"""P2's safety human-action-recognition 3D-CNN (P2 section 2.4.1, DESIGN.md section 7).

Input ``frames`` uint8 [B, 3, T=3, 180, 320] (RGB channels 0..255, three consecutive frames
with the skeleton drawn on them, height, width); the graph normalises them with the config's
mean/std (``edge.nets.pixels``); output ``probs`` [B, 5] in ``shared.vocab.SafetyState``
order. ``ARCHITECTURE_VERSION`` is ``edge.model_contract``'s.

Layers as P2 lists them: 4 x (Conv3d + ReLU + MaxPool3d), then FC 2048 -> 1024 -> 512, each
with ReLU and dropout, then the softmax classifier. Where P2 leaves strides, padding and the
widths of convs 2-4 open, the ``full`` variant's choices are written down in docs/models.md.
Every variant differs by config only.
"""

from __future__ import annotations

from typing import Any

import torch
from pydantic import BaseModel, ConfigDict, Field, model_validator
from torch import nn

from edge.model_contract import (
    ARCHITECTURE_VERSIONS,
    IMAGENET_MEAN,
    IMAGENET_STD,
    PIXEL_SCALE,
    SAFETY_FRAMES,
    SAFETY_HEIGHT,
    SAFETY_WIDTH,
)
from edge.nets.pixels import PixelNormalise
from shared.vocab import SafetyState

__all__ = [
    "ARCHITECTURE_VERSION",
    "INPUT_NAMES",
    "OUTPUT_NAMES",
    "VARIANTS",
    "SafetyConfig",
    "SafetyHAR",
    "build",
    "example_inputs",
    "preprocessing",
]

ARCHITECTURE_VERSION = ARCHITECTURE_VERSIONS["safety"]
INPUT_NAMES = ("frames",)
OUTPUT_NAMES = ("probs",)

Triple = tuple[int, int, int]


def _out(size: int, kernel: int, stride: int, pad: int) -> int:
    return (size + 2 * pad - kernel) // stride + 1


class SafetyConfig(BaseModel):
    """Architecture of one variant. Per-layer tuples are (time, height, width)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    frames: int = Field(SAFETY_FRAMES, ge=1, description="Consecutive frames per clip (P2: 3).")
    height: int = Field(SAFETY_HEIGHT, ge=1)
    width: int = Field(SAFETY_WIDTH, ge=1)
    conv_channels: tuple[int, int, int, int] = (96, 256, 384, 256)
    conv_kernels: tuple[Triple, Triple, Triple, Triple] = (
        (7, 7, 7),
        (5, 5, 5),
        (3, 3, 3),
        (3, 3, 3),
    )
    # Padding is always "same" (kernel // 2): P2 says zero padding.
    conv_strides: tuple[Triple, Triple, Triple, Triple] = (
        (1, 2, 2),
        (1, 1, 1),
        (1, 1, 1),
        (1, 1, 1),
    )
    # Pool stride = pool size (P2: "size and stride of 3", "2^3 with stride of 2"). After the
    # first pool only one frame is left, so later pools use a temporal size of 1.
    pool_kernels: tuple[Triple, Triple, Triple, Triple] = (
        (3, 3, 3),
        (1, 2, 2),
        (1, 2, 2),
        (1, 2, 2),
    )
    fc: tuple[int, int, int] = (2048, 1024, 512)
    dropout: float = Field(0.5, ge=0.0, lt=1.0)
    mean: tuple[float, float, float] = IMAGENET_MEAN
    std: tuple[float, float, float] = IMAGENET_STD

    @property
    def num_classes(self) -> int:
        return len(SafetyState)

    def feature_shapes(self) -> list[tuple[int, int, int, int]]:
        """(channels, T, H, W) after each conv+pool block; raises ValueError when one is empty."""
        t, h, w = self.frames, self.height, self.width
        shapes = []
        for i in range(4):
            (kt, kh, kw), (st, sh, sw) = self.conv_kernels[i], self.conv_strides[i]
            t, h, w = (
                _out(t, kt, st, kt // 2),
                _out(h, kh, sh, kh // 2),
                _out(w, kw, sw, kw // 2),
            )
            pt, ph, pw = self.pool_kernels[i]
            t, h, w = _out(t, pt, pt, 0), _out(h, ph, ph, 0), _out(w, pw, pw, 0)
            if min(t, h, w) < 1:
                raise ValueError(
                    f"block {i + 1} leaves an empty feature map (T, H, W) = ({t}, {h}, {w}) for "
                    f"input {self.frames}x{self.height}x{self.width}; expected every size >= 1"
                )
            shapes.append((self.conv_channels[i], t, h, w))
        return shapes

    @property
    def flat_features(self) -> int:
        c, t, h, w = self.feature_shapes()[-1]
        return c * t * h * w

    @model_validator(mode="after")
    def _shapes_fit(self) -> SafetyConfig:
        self.feature_shapes()
        return self


class SafetyHAR(nn.Module):
    """``forward(frames) -> probs``; ``logits(frames)`` for training."""

    def __init__(self, config: SafetyConfig) -> None:
        super().__init__()
        self.config = config
        self.pixels = PixelNormalise(config.mean, config.std)
        blocks: list[nn.Module] = []
        in_ch = 3
        for i in range(4):
            kernel = config.conv_kernels[i]
            blocks += [
                nn.Conv3d(
                    in_ch,
                    config.conv_channels[i],
                    kernel_size=kernel,
                    stride=config.conv_strides[i],
                    padding=tuple(k // 2 for k in kernel),
                ),
                nn.ReLU(inplace=True),
                nn.MaxPool3d(config.pool_kernels[i], stride=config.pool_kernels[i]),
            ]
            in_ch = config.conv_channels[i]
        self.features = nn.Sequential(*blocks)
        head: list[nn.Module] = [nn.Flatten(1)]
        width = config.flat_features
        for units in config.fc:
            head += [nn.Linear(width, units), nn.ReLU(inplace=True), nn.Dropout(config.dropout)]
            width = units
        head.append(nn.Linear(width, config.num_classes))
        self.head = nn.Sequential(*head)

    def logits(self, frames: torch.Tensor) -> torch.Tensor:
        return self.head(self.features(self.pixels(frames)))

    def forward(self, frames: torch.Tensor) -> torch.Tensor:
        return torch.softmax(self.logits(frames), dim=1)


VARIANTS: dict[str, SafetyConfig] = {
    # P2 as written, with the open choices of docs/models.md (about 20.5 M parameters).
    "full": SafetyConfig(),
    # Half the widths; after the first pool only one frame is left, so convs 2-4 drop their
    # temporal taps (they would only multiply the zero padding): same function class, less work.
    "edge": SafetyConfig(
        conv_channels=(48, 128, 192, 128),
        conv_kernels=((7, 7, 7), (1, 5, 5), (1, 3, 3), (1, 3, 3)),
        fc=(1024, 512, 256),
    ),
    # For tests: milliseconds per clip, same input contract.
    "tiny": SafetyConfig(
        conv_channels=(8, 16, 16, 16),
        conv_kernels=((3, 7, 7), (1, 3, 3), (1, 3, 3), (1, 3, 3)),
        conv_strides=((1, 4, 4), (1, 1, 1), (1, 1, 1), (1, 1, 1)),
        fc=(32, 32, 16),
    ),
}


def build(config: SafetyConfig) -> SafetyHAR:
    """A randomly initialised network in eval mode."""
    return SafetyHAR(config).eval()


def example_inputs(config: SafetyConfig, batch: int = 1) -> dict[str, torch.Tensor]:
    """Seeded random uint8 pixels of the input's shape."""
    gen = torch.Generator().manual_seed(0)
    shape = (batch, 3, config.frames, config.height, config.width)
    return {"frames": torch.randint(0, 256, shape, generator=gen, dtype=torch.uint8)}


def preprocessing(config: SafetyConfig) -> dict[str, Any]:
    """What the feeder does before ``frames`` (DESIGN.md section 6; P2 2.4.1, 2.6.1)."""
    return {
        "layout": "NCTHW",
        "frames": config.frames,
        "height": config.height,
        "width": config.width,
        "channel_order": "rgb",
        "skeleton_overlay": True,
        "resize": "whole colour frame to width x height (P2: 1920x1080 -> 320x180)",
        "dtype": "uint8",
        # Applied by the graph (edge.nets.pixels), recorded here: (x * scale - mean) / std.
        "normalisation": "in_graph",
        "scale": PIXEL_SCALE,
        "mean": list(config.mean),
        "std": list(config.std),
        "frame_rate_hz": 22.0,
    }
