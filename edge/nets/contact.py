"""P2's contact-type 1D-CNN (P2 section 2.4.2 and fig. 2, DESIGN.md section 7).

Input ``window`` float32 [B, W, 28]: W consecutive 200 Hz samples, oldest first, each row
``tau_j (7), tau_ext (7), q (7), dq (7)`` for joints 1..7 (P2 eq. 2-6), standardised as
``preprocessing(config)`` says (by the feeder: ``edge.pipeline.contact.normalise_window``);
output ``probs`` [B, 5] in ``shared.vocab.ContactType`` order.

The eleven layers (P2 fixes layer 1, layer 2, the pool size and the activation; the rest is
our reading of fig. 2, see docs/models.md):

 1 Conv1d 28 -> 160, kernel 5        2 BatchNorm1d + ReLU       3 MaxPool 2
 4 Conv1d + ReLU                     5 MaxPool 2
 6 Conv1d + ReLU                     7 MaxPool 2
 8 Conv1d + ReLU                     9 MaxPool 2
10 Dense + ReLU (on the flattened features)                      11 Dense + softmax

Convolutions are unpadded ("valid"), so no output depends on zeros appended after the newest
sample, which is the one contact detection cares about most; pools round up (``ceil_mode``)
so that a trailing odd sample, again the newest, is pooled rather than dropped.
"""

from __future__ import annotations

from typing import Any

import torch
from pydantic import BaseModel, ConfigDict, Field, model_validator
from torch import nn

from edge.model_contract import ARCHITECTURE_VERSIONS, CONTACT_FEATURES
from shared.vocab import ContactType

__all__ = [
    "ARCHITECTURE_VERSION",
    "FEATURES",
    "INPUT_NAMES",
    "OUTPUT_NAMES",
    "VARIANTS",
    "ContactCNN",
    "ContactConfig",
    "build",
    "example_inputs",
    "preprocessing",
]

ARCHITECTURE_VERSION = ARCHITECTURE_VERSIONS["contact"]
INPUT_NAMES = ("window",)
OUTPUT_NAMES = ("probs",)
#: Column names of one window row, in order (P2 eq. 2-6).
FEATURES = CONTACT_FEATURES


class ContactConfig(BaseModel):
    """Architecture of one variant."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    window: int = Field(200, ge=1, description="Samples per window W (P2: 100, 200 or 300).")
    conv_channels: tuple[int, int, int, int] = (160, 64, 64, 64)
    kernel: int = Field(5, ge=1, description="Kernel size of every conv (P2 fixes the first).")
    pool: int = Field(2, ge=1)
    dense: int = Field(64, ge=1)
    sample_rate_hz: float = 200.0
    # Per-feature standardisation the feeder applies; identity until a trained model sets it.
    mean: tuple[float, ...] = (0.0,) * len(FEATURES)
    std: tuple[float, ...] = (1.0,) * len(FEATURES)

    @property
    def num_classes(self) -> int:
        return len(ContactType)

    def lengths(self) -> list[int]:
        """Sequence length after each conv+pool block; raises ValueError when one is empty."""
        length, out = self.window, []
        for i in range(len(self.conv_channels)):
            length = -(-(length - self.kernel + 1) // self.pool)
            if length < 1:
                raise ValueError(
                    f"window {self.window} is too short: block {i + 1} of {self.conv_channels} "
                    f"with kernel {self.kernel} and pool {self.pool} leaves no samples"
                )
            out.append(length)
        return out

    @model_validator(mode="after")
    def _fits(self) -> ContactConfig:
        if len(self.mean) != len(FEATURES) or len(self.std) != len(FEATURES):
            raise ValueError(
                f"mean and std need {len(FEATURES)} values each, got {len(self.mean)} "
                f"and {len(self.std)}"
            )
        if min(self.std) <= 0:
            raise ValueError(f"std must be positive, got {self.std}")
        self.lengths()
        return self


class ContactCNN(nn.Module):
    """``forward(window [B, W, 28]) -> probs``; ``logits(window)`` for training."""

    def __init__(self, config: ContactConfig) -> None:
        super().__init__()
        self.config = config
        layers: list[nn.Module] = []
        in_ch = len(FEATURES)
        for i, out_ch in enumerate(config.conv_channels):
            layers.append(nn.Conv1d(in_ch, out_ch, config.kernel))
            if i == 0:
                layers.append(nn.BatchNorm1d(out_ch))
            layers += [nn.ReLU(inplace=True), nn.MaxPool1d(config.pool, ceil_mode=True)]
            in_ch = out_ch
        self.features = nn.Sequential(*layers)
        flat = config.conv_channels[-1] * config.lengths()[-1]
        self.head = nn.Sequential(
            nn.Flatten(1),
            nn.Linear(flat, config.dense),
            nn.ReLU(inplace=True),
            nn.Linear(config.dense, config.num_classes),
        )

    def logits(self, window: torch.Tensor) -> torch.Tensor:
        # [B, W, 28] (time-major rows, as the robot streams them) -> [B, 28, W] for Conv1d.
        return self.head(self.features(window.transpose(1, 2)))

    def forward(self, window: torch.Tensor) -> torch.Tensor:
        return torch.softmax(self.logits(window), dim=1)


VARIANTS: dict[str, ContactConfig] = {
    "full": ContactConfig(window=200),
    # The same network: full already runs far above the speed goal on 2 cores. It exists so
    # that one variant name ("edge") serves all three models (docker's MODEL_VARIANT).
    "edge": ContactConfig(window=200),
    "w100": ContactConfig(window=100),
    "w300": ContactConfig(window=300),
    "tiny": ContactConfig(window=200, conv_channels=(16, 16, 16, 16), dense=16),
}


def build(config: ContactConfig) -> ContactCNN:
    """A randomly initialised network in eval mode."""
    return ContactCNN(config).eval()


def example_inputs(config: ContactConfig, batch: int = 1) -> dict[str, torch.Tensor]:
    """Seeded standard normal windows (already standardised, as the feeder gives them)."""
    gen = torch.Generator().manual_seed(0)
    return {"window": torch.randn(batch, config.window, len(FEATURES), generator=gen)}


def preprocessing(config: ContactConfig) -> dict[str, Any]:
    """What the feeder does before ``window``: stack, then ``(x - mean) / std`` per column."""
    return {
        "layout": "NWF",
        "window": config.window,
        "sample_rate_hz": config.sample_rate_hz,
        "order": "oldest first, newest last",
        "features": list(FEATURES),
        "units": {"tau_j": "N m", "tau_ext": "N m", "q": "rad", "dq": "rad/s"},
        "dtype": "float32",
        # Applied by the feeder before the graph: (x - mean) / std per column.
        "normalisation": "per_feature_mean_std",
        "mean": list(config.mean),
        "std": list(config.std),
    }
