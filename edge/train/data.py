"""Training samples: cached dataset shards (``edge.datasets``) as torch datasets, with cheap
augmentation, for the three networks.

A ``SampleSet`` concatenates the shards of one model part (``fusion``, ``safety``,
``contact``), keeps the samples whose label is in the model's vocabulary, and returns
``(inputs, label index)``: the exact tensors the exported model takes (uint8 images,
float32 skeleton, the contact window standardised by ``normalise_window`` with the
training set's statistics, which go into the manifest). Augmentation (``Augment``) draws
from a generator seeded by (seed, epoch, sample index), so an epoch is the same whichever
DataLoader worker or DDP rank reads a sample: crop jitter (a shift of the crop by up to
``shift`` of its size, edges repeated), colour (brightness, contrast, channel gains), joint
noise (Gaussian, metres, on present bodies only) and frame drops (a sampled frame replaced
by the one before it, as a camera that skipped a frame gives).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch
from torch.utils.data import Dataset

from edge.datasets.cache import Shard
from edge.errors import ConfigError
from edge.inference.manifest import Manifest
from edge.inference.shapes import ModelShapes
from edge.model_contract import CONTACT_FEATURES
from edge.nets.registry import NetSpec, net_spec
from edge.pipeline.contact import normalise_window
from edge.train.calibration_data import spec_manifest
from shared.model_specs import MODEL_NAMES, MODEL_SPECS, model_spec

__all__ = [
    "LABEL_FIELD",
    "Augment",
    "SampleSet",
    "contact_statistics",
    "model_shapes",
]

#: Which label of a sample's metadata each model learns (``shared.model_specs``).
LABEL_FIELD = {name.value: spec.field for name, spec in MODEL_SPECS.items()}


def model_shapes(specs: dict[str, NetSpec]) -> ModelShapes:
    """The model-shaped parameters a model directory of these specs would state (the
    manifests' preprocessing, before export). A model not given takes the variant of the
    same name as the given ones (the set a directory ships: all ``edge``, or all ``tiny``),
    else its default variant (``shared.model_specs``): the fusion model's N is the edge's
    tick stride, so it shapes every camera sample."""
    variant = next(iter(specs.values())).variant if specs else None
    manifests: dict[str, Manifest] = {}
    for name in MODEL_NAMES:
        spec = specs.get(name)
        if spec is None:
            default = model_spec(name).default_variant
            try:
                spec = net_spec(name, variant or default)
            except ConfigError:
                spec = net_spec(name, default)
        manifests[name] = spec_manifest(spec)
    return ModelShapes.of(manifests)


def contact_statistics(shards: Sequence[Shard]) -> tuple[np.ndarray, np.ndarray]:
    """Per-feature mean and std over every row of every training window (float64 sums,
    std floored at 1e-3 so a constant column does not blow up)."""
    total, squares, count = np.zeros(len(CONTACT_FEATURES)), np.zeros(len(CONTACT_FEATURES)), 0
    for shard in shards:
        rows = np.asarray(shard.arrays["rows"], dtype=np.float64).reshape(-1, len(CONTACT_FEATURES))
        total += rows.sum(axis=0)
        squares += (rows**2).sum(axis=0)
        count += len(rows)
    if count == 0:
        raise ConfigError("no contact windows in the training split: cannot standardise")
    mean = total / count
    std = np.sqrt(np.maximum(squares / count - mean**2, 0.0))
    return mean.astype(np.float32), np.maximum(std, 1e-3).astype(np.float32)


@dataclass(frozen=True)
class Augment:
    """Augmentation strengths (``none()`` for validation and test)."""

    shift: float = 0.06
    brightness: float = 0.2
    contrast: float = 0.2
    gain: float = 0.05
    joint_noise_m: float = 0.01
    frame_drop: float = 0.1
    window_noise: float = 0.05

    @classmethod
    def none(cls) -> Augment:
        return cls(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)

    @property
    def active(self) -> bool:
        return any(v > 0 for v in vars(self).values())

    def images(self, clip: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """uint8 ``[3, T, H, W]``: one shift and one colour change for the whole clip."""
        _, _, h, w = clip.shape
        out = clip
        dy, dx = (round(rng.uniform(-1, 1) * self.shift * n) for n in (h, w))
        if dy or dx:
            ys = np.clip(np.arange(h) - dy, 0, h - 1)
            xs = np.clip(np.arange(w) - dx, 0, w - 1)
            out = out[:, :, ys][:, :, :, xs]
        if self.brightness or self.contrast or self.gain:
            x = out.astype(np.float32)
            mean = x.mean()
            contrast = 1 + rng.uniform(-self.contrast, self.contrast)
            brightness = 1 + rng.uniform(-self.brightness, self.brightness)
            gains = 1 + rng.uniform(-self.gain, self.gain, size=(3, 1, 1, 1))
            x = ((x - mean) * contrast + mean) * brightness * gains
            out = np.clip(np.rint(x), 0, 255).astype(np.uint8)
        return np.ascontiguousarray(out)

    def drops(self, frames: int, rng: np.random.Generator) -> np.ndarray:
        """Frame indices with drops: frame k (k > 0) repeats k - 1 with probability p."""
        index = np.arange(frames)
        for k in range(1, frames):
            if rng.random() < self.frame_drop:
                index[k] = index[k - 1]
        return index

    def skeleton(self, clip: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """float32 ``[3, T, 25, M]``: noise on the bodies present (zero padding stays zero)."""
        if not self.joint_noise_m:
            return clip
        present = np.any(clip != 0, axis=(0, 1, 2), keepdims=True)
        noise = rng.normal(0, self.joint_noise_m, size=clip.shape).astype(np.float32)
        return (clip + noise * present).astype(np.float32)


class SampleSet(Dataset):
    """The samples of one model from cached shards (module doc)."""

    def __init__(
        self,
        shards: Sequence[Shard],
        model: str,
        labels: Sequence[str],
        *,
        augment: Augment | None = None,
        seed: int = 0,
        mean: np.ndarray | None = None,
        std: np.ndarray | None = None,
        share: float = 1.0,
    ) -> None:
        if model not in LABEL_FIELD:
            raise ConfigError(f"unknown model {model!r}; expected one of {sorted(LABEL_FIELD)}")
        self.model = model
        self.labels = list(labels)
        self.shards = list(shards)
        self.augment = augment or Augment.none()
        self.seed = seed
        self.epoch = 0
        self.mean, self.std = mean, std
        if model == "contact" and (mean is None or std is None):
            raise ConfigError("contact samples need the training set's mean and std")
        lookup = {label: i for i, label in enumerate(self.labels)}
        field = LABEL_FIELD[model]
        rows = [
            (s, r, lookup[m[field]])
            for s, shard in enumerate(self.shards)
            for r, m in enumerate(shard.meta)
            if m.get(field) in lookup
        ]
        if share < 1.0:  # a seeded share, as P1's mu of labelled target data
            keep = np.random.default_rng([seed, 11]).permutation(len(rows))
            rows = [rows[i] for i in sorted(keep[: max(1, round(share * len(rows)))])]
        self.rows = rows

    def set_epoch(self, epoch: int) -> None:
        """Augmentation of epoch ``epoch`` (call before iterating; workers get a copy)."""
        self.epoch = epoch

    def __len__(self) -> int:
        return len(self.rows)

    def targets(self) -> np.ndarray:
        return np.array([label for _, _, label in self.rows], dtype=np.int64)

    def meta(self, i: int) -> dict:
        s, r, _ = self.rows[i]
        return {**self.shards[s].meta[r], "recording": self.shards[s].recording.name}

    def inputs(self, i: int) -> tuple[np.ndarray, ...]:
        """Sample ``i``'s model inputs as numpy arrays (augmented when training)."""
        s, r, _ = self.rows[i]
        arrays = self.shards[s].arrays
        aug = self.augment
        rng = np.random.default_rng([self.seed, self.epoch, i]) if aug.active else None
        if self.model == "fusion":
            rgb, skeleton = np.array(arrays["rgb"][r]), np.array(arrays["skeleton"][r])
            if rng is not None:
                rgb = aug.images(rgb[:, aug.drops(rgb.shape[1], rng)], rng)
                skeleton = aug.skeleton(skeleton[:, aug.drops(skeleton.shape[1], rng)], rng)
            return rgb, skeleton
        if self.model == "safety":
            frames = np.array(arrays["frames"][r])
            return (aug.images(frames, rng) if rng is not None else frames,)
        assert self.mean is not None and self.std is not None
        window = normalise_window(np.asarray(arrays["rows"][r]), self.mean, self.std)
        if rng is not None and aug.window_noise:
            window = window + rng.normal(0, aug.window_noise, window.shape).astype(np.float32)
        return (np.ascontiguousarray(window, dtype=np.float32),)

    def __getitem__(self, i: int) -> tuple[tuple[torch.Tensor, ...], int]:
        return tuple(torch.from_numpy(np.ascontiguousarray(a)) for a in self.inputs(i)), int(
            self.rows[i][2]
        )
