"""P1's multimodal fusion network (fig. 1): inflated ResNet50 + ST-GCN + intermediate
attention + late fusion, with its variants as typed configs.

The export interface (``hrc export`` relies on it): ``VARIANTS``, ``build``,
``example_inputs``, ``INPUT_NAMES`` / ``OUTPUT_NAMES`` and ``preprocessing``. The module
built by ``build`` maps ``rgb`` uint8 [B, 3, N, H, W] (RGB 0..255; the graph normalises it
with the config's mean/std, ``edge.nets.pixels``) and ``skeleton`` float32
[B, 3, N_s, 25, M] (NTU-normalised by the feeder) to ``(logits [B, 5], probs [B, 5])`` in
``shared.vocab.Action`` order. ``ARCHITECTURE_VERSION`` is ``edge.model_contract``'s.
docs/fusion-network.md describes the architecture as built and the choices P1 leaves open.
"""

from __future__ import annotations

from typing import Any

import torch
from pydantic import BaseModel, ConfigDict, Field, PositiveInt, model_validator
from torch import nn

from edge.errors import NetError
from edge.model_contract import (
    ARCHITECTURE_VERSIONS,
    CROP_ALPHA,
    IMAGENET_MEAN,
    IMAGENET_STD,
    PIXEL_SCALE,
)
from edge.nets.attention import IntermediateAttention
from edge.nets.pixels import PixelNormalise
from edge.nets.resnet3d import ResNet
from edge.nets.stgcn import UNITS, SkeletonStream
from shared.skeleton import NUM_JOINTS
from shared.vocab import Action

__all__ = [
    "ARCHITECTURE_VERSION",
    "INPUT_NAMES",
    "OUTPUT_NAMES",
    "VARIANTS",
    "FusionConfig",
    "FusionNet",
    "build",
    "example_inputs",
    "preprocessing",
]

ARCHITECTURE_VERSION = ARCHITECTURE_VERSIONS["fusion"]
INPUT_NAMES = ("rgb", "skeleton")
OUTPUT_NAMES = ("logits", "probs")

_Widths9 = tuple[PositiveInt, ...]


class FusionConfig(BaseModel):
    """Every size that differs between variants. The defaults are P1's sizes (``full``)."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    # Visual stream (table I).
    rgb_frames: PositiveInt = Field(15, description="N, sampled RGB frames per clip")
    height: int = Field(224, ge=32, description="crop height in pixels (alpha x width)")
    width: int = Field(112, ge=32, description="crop width in pixels")
    stem_width: PositiveInt = 64
    stage_depths: tuple[PositiveInt, PositiveInt, PositiveInt, PositiveInt] = (3, 4, 6, 3)
    stage_widths: tuple[PositiveInt, PositiveInt, PositiveInt, PositiveInt] = (
        256,
        512,
        1024,
        2048,
    )
    bottleneck_expansion: PositiveInt = 4
    visual_temporal_kernel: PositiveInt = Field(3, description="kt of the kt x 3 x 3 convs")
    visual_dropout: float = Field(0.5, ge=0.0, lt=1.0)
    # ImageNet statistics: the visual stream is initialised by inflating 2D ImageNet weights.
    mean: tuple[float, float, float] = IMAGENET_MEAN
    std: tuple[float, float, float] = IMAGENET_STD
    # Skeleton stream (III.A.2).
    skeleton_frames: PositiveInt = Field(50, description="N_s, sampled skeleton frames")
    persons: PositiveInt = Field(2, description="M, bodies per clip (zero-padded)")
    gcn_widths: _Widths9 = (64, 64, 64, 128, 128, 128, 256, 256, 256)
    gcn_strides: _Widths9 = (1, 1, 1, 2, 1, 1, 2, 1, 1)
    gcn_temporal_kernel: PositiveInt = 9
    gcn_dropout: float = Field(0.5, ge=0.0, lt=1.0)
    edge_importance: bool = True
    # Fusion (III.A.3).
    attention_lambda: float = Field(0.5, ge=0.0, le=1.0)
    num_classes: PositiveInt = len(Action)

    @model_validator(mode="after")
    def _consistent(self) -> FusionConfig:
        problems = []
        if self.num_classes != len(Action):
            problems.append(f"num_classes is {self.num_classes}, the Action vocabulary has 5")
        if len(self.gcn_widths) != UNITS or len(self.gcn_strides) != UNITS:
            problems.append(
                f"gcn_widths and gcn_strides need {UNITS} entries (P1's nine ST-GCN layers), "
                f"got {len(self.gcn_widths)} and {len(self.gcn_strides)}"
            )
        for name in ("visual_temporal_kernel", "gcn_temporal_kernel"):
            if getattr(self, name) % 2 == 0:
                problems.append(f"{name} must be odd (centred 'same' padding), got even")
        bad = [w for w in self.stage_widths if w % self.bottleneck_expansion]
        if bad:
            problems.append(f"stage_widths {bad} are not multiples of {self.bottleneck_expansion}")
        if problems:
            raise ValueError("; ".join(problems))
        return self


VARIANTS: dict[str, FusionConfig] = {
    # P1's sizes.
    "full": FusionConfig(),
    # 2-core edge boxes: >= 100 clips/s in onnxruntime fp32 (docs/fusion-network.md).
    "edge": FusionConfig(
        rgb_frames=8,
        height=112,
        width=56,
        stem_width=32,
        stage_depths=(1, 1, 1, 1),
        stage_widths=(64, 128, 256, 512),
        skeleton_frames=50,
        gcn_widths=(16, 16, 16, 32, 32, 32, 64, 64, 64),
    ),
    # Tests: milliseconds per forward.
    "tiny": FusionConfig(
        rgb_frames=4,
        height=64,
        width=32,
        stem_width=8,
        stage_depths=(1, 1, 1, 1),
        stage_widths=(16, 32, 64, 128),
        skeleton_frames=12,
        gcn_widths=(8, 8, 8, 16, 16, 16, 32, 32, 32),
    ),
}


class FusionNet(nn.Module):
    """Fig. 1. Attention 1 joins Res4 with the person groups after ST-GCN unit 6, attention
    2 joins Res5 with unit 9; late fusion adds the two streams' logits."""

    def __init__(self, config: FusionConfig) -> None:
        super().__init__()
        self.config = config
        self.pixels = PixelNormalise(config.mean, config.std)
        self.visual = ResNet(
            ndim=3,
            stem_width=config.stem_width,
            depths=config.stage_depths,
            widths=config.stage_widths,
            expansion=config.bottleneck_expansion,
            temporal_kernel=config.visual_temporal_kernel,
            num_classes=config.num_classes,
            dropout=config.visual_dropout,
        )
        self.skeleton = SkeletonStream(
            in_channels=3,
            persons=config.persons,
            widths=config.gcn_widths,
            strides=config.gcn_strides,
            temporal_kernel=config.gcn_temporal_kernel,
            dropout=config.gcn_dropout,
            num_classes=config.num_classes,
            edge_importance=config.edge_importance,
        )
        lam = config.attention_lambda
        self.attention4 = IntermediateAttention((config.stage_widths[2], config.gcn_widths[5]), lam)
        self.attention5 = IntermediateAttention((config.stage_widths[3], config.gcn_widths[8]), lam)

    def _check_inputs(self, rgb: torch.Tensor, skeleton: torch.Tensor) -> None:
        c = self.config
        want = {
            "rgb": (3, c.rgb_frames, c.height, c.width),
            "skeleton": (3, c.skeleton_frames, NUM_JOINTS, c.persons),
        }
        dtypes = {"rgb": torch.uint8, "skeleton": torch.float32}
        for name, x in (("rgb", rgb), ("skeleton", skeleton)):
            if x.ndim != 5 or tuple(x.shape[1:]) != want[name] or x.dtype != dtypes[name]:
                raise NetError(
                    f"{name}: got {x.dtype} {list(x.shape)}, expected {dtypes[name]} "
                    f"['B', {', '.join(map(str, want[name]))}]"
                )

    def _attend_person_groups(
        self, visual: torch.Tensor, persons: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Attention 1 on ``[B * M, C, T, V]``: the person groups are one more pooled axis,
        so the block weights are per sample and shared by its persons."""
        m = self.config.persons
        c, t, v = persons.shape[1], persons.shape[2], persons.shape[3]
        grouped = persons.reshape(-1, m, c, t * v).transpose(1, 2)  # [B, C, M, T*V]
        visual, grouped = self.attention4(visual, grouped)
        return visual, grouped.transpose(1, 2).reshape(-1, c, t, v)

    def features(
        self, rgb: torch.Tensor, skeleton: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """The extractor G: each stream's globally pooled features after attention 2,
        ``([B, stage_widths[3]], [B, gcn_widths[8]])`` (what P1's MMD compares, and what the
        two heads classify)."""
        self._check_inputs(rgb, skeleton)
        v = self.visual.embed(self.pixels(rgb))
        v = self.visual.res4(self.visual.res3(self.visual.res2(v)))
        s = self.skeleton.per_person(self.skeleton.embed(skeleton))
        v, s = self._attend_person_groups(v, s)
        v = self.visual.res5(v)
        s = self.skeleton.shared(self.skeleton.person_max(s))
        v, s = self.attention5(v, s)
        return v.flatten(2).mean(dim=2), s.mean(dim=(2, 3))

    def stream_logits(
        self, visual: torch.Tensor, skeleton: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """The classifier theta_c on pooled features: each stream's logits (late fusion adds
        them; each alone is the ablation of the other stream)."""
        return self.visual.fc(self.visual.dropout(visual)), self.skeleton.fc(skeleton)

    def forward(
        self, rgb: torch.Tensor, skeleton: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        visual, skeleton_logits = self.stream_logits(*self.features(rgb, skeleton))
        logits = visual + skeleton_logits
        return logits, torch.softmax(logits, dim=1)


def build(config: FusionConfig) -> FusionNet:
    """A randomly initialised fusion network of ``config``'s sizes, in eval mode (call
    ``.train()`` to train it)."""
    return FusionNet(config).eval()


def example_inputs(config: FusionConfig, batch: int = 1) -> dict[str, torch.Tensor]:
    """Seeded random inputs of the right shapes and dtypes, keyed by the ONNX input names:
    ``rgb`` uint8 pixels, ``skeleton`` float32 standard normal."""
    if batch < 1:
        raise NetError(f"batch must be >= 1, got {batch}")
    gen = torch.Generator().manual_seed(0)
    rgb = (batch, 3, config.rgb_frames, config.height, config.width)
    skeleton = (batch, 3, config.skeleton_frames, NUM_JOINTS, config.persons)
    return {
        "rgb": torch.randint(0, 256, rgb, generator=gen, dtype=torch.uint8),
        "skeleton": torch.randn(skeleton, generator=gen),
    }


def preprocessing(config: FusionConfig) -> dict[str, Any]:
    """What the feeder must do to produce the inputs (goes into the model manifest)."""
    return {
        "rgb_frames": config.rgb_frames,
        "height": config.height,
        "width": config.width,
        "channel_order": "rgb",
        "rgb_dtype": "uint8",
        # Applied by the graph (edge.nets.pixels), recorded here: (x * scale - mean) / std.
        "rgb_normalisation": "in_graph",
        "rgb_scale": PIXEL_SCALE,
        "rgb_mean": list(config.mean),
        "rgb_std": list(config.std),
        "crop_alpha": CROP_ALPHA,
        "skeleton_frames": config.skeleton_frames,
        "persons": config.persons,
        "joints": NUM_JOINTS,
        "skeleton_layout": "xyz,frames,joints,persons",
        "skeleton_normalisation": "ntu_spine_mid_first_frame",
        "sampler": "algorithm1_design5",
    }
