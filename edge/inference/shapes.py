"""The model-shaped parameters of a model directory, read from its manifests, and what the edge
therefore feeds each model.

The manifests say how many RGB frames (N) and skeleton frames (N_s) the fusion model takes,
for how many persons (M), at which crop size; the safety model's frame count and size; the
contact window W and its normalisation. The edge takes all of them from there
(``ModelShapes.of``), so ``hrc edge --models DIR`` starts on any exported variant without
flags. Settings that name one of them (``--frames``, ``--skeleton-frames``,
``HRC_MAX_BODIES``, ``HRC_CONTACT_WINDOW``) are optional overrides: they must agree with the
manifest, or start-up fails with one line naming both (``check_overrides``).

``expected_specs`` then states what the edge feeds each model (input shapes and dtypes,
labels in ``shared.vocab`` order, the architecture version of ``edge.model_contract``, the
preprocessing the feeding code relies on), which ``Manifest.check_matches`` compares.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from edge.errors import ConfigError, ManifestError
from edge.inference.manifest import Manifest
from edge.model_contract import (
    CONTACT_FEATURES,
    CROP_ALPHA,
    SAFETY_FRAMES,
    SAFETY_HEIGHT,
    SAFETY_WIDTH,
)
from shared.model_specs import MODEL_SPECS
from shared.skeleton import NUM_JOINTS
from shared.vocab import ModelName

__all__ = [
    "DEFAULT_SHAPES",
    "OVERRIDES",
    "ContactShape",
    "FeedSpec",
    "FusionShape",
    "ModelShapes",
    "SafetyShape",
    "check_overrides",
    "expected_specs",
    "manifest_int",
    "manifest_normaliser",
]


def manifest_int(manifest: Manifest, key: str) -> int:
    """``preprocessing[key]`` as a positive integer, else ``ManifestError``."""
    value = manifest.preprocessing.get(key)
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise ManifestError(
            f"{manifest.name}/{manifest.variant}: preprocessing[{key!r}] is {value!r}, "
            "expected a positive integer"
        )
    return value


def manifest_normaliser(manifest: Manifest, width: int) -> tuple[np.ndarray, np.ndarray]:
    """``mean``/``std`` of the manifest's preprocessing as float32 vectors of ``width``."""
    try:
        mean = np.asarray(manifest.preprocessing.get("mean", [0.0] * width), dtype=np.float32)
        std = np.asarray(manifest.preprocessing.get("std", [1.0] * width), dtype=np.float32)
    except (TypeError, ValueError) as exc:
        raise ManifestError(f"{manifest.name}: mean/std are not numbers: {exc}") from exc
    if mean.shape != (width,) or std.shape != (width,):
        raise ManifestError(
            f"{manifest.name}: mean/std have shapes {mean.shape}/{std.shape}, expected ({width},)"
        )
    if not (np.isfinite(mean).all() and np.isfinite(std).all() and (std > 0).all()):
        raise ManifestError(f"{manifest.name}: mean/std must be finite and std > 0")
    return mean, std


@dataclass(frozen=True)
class FusionShape:
    """P1's fusion input: N RGB crops of height x width, N_s skeleton frames of M persons."""

    frames: int
    skeleton_frames: int
    persons: int
    height: int
    width: int
    variant: str = "?"

    @classmethod
    def of(cls, manifest: Manifest) -> FusionShape:
        return cls(
            frames=manifest_int(manifest, "rgb_frames"),
            skeleton_frames=manifest_int(manifest, "skeleton_frames"),
            persons=manifest_int(manifest, "persons"),
            height=manifest_int(manifest, "height"),
            width=manifest_int(manifest, "width"),
            variant=manifest.variant,
        )


@dataclass(frozen=True)
class SafetyShape:
    """P2's safety input: the newest ``frames`` frames, drawn on, at height x width."""

    frames: int
    height: int
    width: int
    variant: str = "?"

    @classmethod
    def of(cls, manifest: Manifest) -> SafetyShape:
        return cls(
            frames=manifest_int(manifest, "frames"),
            height=manifest_int(manifest, "height"),
            width=manifest_int(manifest, "width"),
            variant=manifest.variant,
        )


@dataclass(frozen=True)
class ContactShape:
    """P2's contact input: the last W samples of 28 features, standardised by mean/std."""

    window: int
    mean: np.ndarray = field(repr=False)
    std: np.ndarray = field(repr=False)
    variant: str = "?"

    @classmethod
    def of(cls, manifest: Manifest) -> ContactShape:
        mean, std = manifest_normaliser(manifest, len(CONTACT_FEATURES))
        return cls(manifest_int(manifest, "window"), mean, std, manifest.variant)


@dataclass(frozen=True)
class ModelShapes:
    """Every model-shaped parameter of one model directory."""

    fusion: FusionShape
    safety: SafetyShape
    contact: ContactShape

    @classmethod
    def of(
        cls, manifests: Mapping[str, Manifest], defaults: ModelShapes | None = None
    ) -> ModelShapes:
        """The shapes the manifests state; a model without a manifest takes its part of
        ``defaults`` (``KeyError`` without them)."""

        def part(name: str, shape: Any) -> Any:
            if name in manifests or defaults is None:
                return shape.of(manifests[name])
            return getattr(defaults, name)

        return cls(
            fusion=part("fusion", FusionShape),
            safety=part("safety", SafetyShape),
            contact=part("contact", ContactShape),
        )


#: The shapes of the shipped variants (fusion ``edge``: N=8, N_s=50, M=2, 112x56 crops; P2's
#: safety input; W=200, unit normaliser): ``hrc eval`` shapes the parts of a directory's
#: missing models with them (only those parts, which it then skips).
DEFAULT_SHAPES = ModelShapes(
    fusion=FusionShape(8, 50, 2, 112, 56),
    safety=SafetyShape(SAFETY_FRAMES, SAFETY_HEIGHT, SAFETY_WIDTH),
    contact=ContactShape(
        200,
        np.zeros(len(CONTACT_FEATURES), np.float32),
        np.ones(len(CONTACT_FEATURES), np.float32),
    ),
)


#: Setting -> (model, its manifest's preprocessing key, the ``ModelShapes`` attribute path).
OVERRIDES: dict[str, tuple[str, str, str]] = {
    "frames": ("fusion", "rgb_frames", "fusion.frames"),
    "skeleton_frames": ("fusion", "skeleton_frames", "fusion.skeleton_frames"),
    "max_bodies": ("fusion", "persons", "fusion.persons"),
    "contact_window": ("contact", "window", "contact.window"),
}


def check_overrides(shapes: ModelShapes, overrides: Mapping[str, int | None]) -> None:
    """``ConfigError`` (one line, every disagreement named) when a given setting differs from
    what the manifests say; ``None`` values are not given and always agree."""
    problems = []
    for setting, value in overrides.items():
        if value is None:
            continue
        if setting not in OVERRIDES:
            raise ConfigError(f"{setting!r} is not a model-shaped setting: {sorted(OVERRIDES)}")
        model, key, path = OVERRIDES[setting]
        part, attribute = path.split(".")
        have = getattr(getattr(shapes, part), attribute)
        variant = getattr(shapes, part).variant
        if value != have:
            problems.append(
                f"{setting} {value} (--{setting.replace('_', '-')} or HRC_{setting.upper()}) "
                f"disagrees with the {model} model ({variant}): its manifest says {key} {have}"
            )
    if problems:
        raise ConfigError(
            "; ".join(problems) + "; leave the setting out (the manifests set it) or load a "
            "model directory exported for it"
        )


@dataclass(frozen=True)
class FeedSpec:
    """What the edge feeds one model: the arguments of ``Manifest.check_matches``."""

    name: str
    labels: list[str]
    inputs: dict[str, list[int]]
    dtypes: dict[str, str]
    architecture_version: int
    preprocessing: dict[str, Any] = field(default_factory=dict)

    @classmethod
    def of(
        cls,
        name: ModelName,
        inputs: dict[str, list[int]],
        dtypes: dict[str, str],
        preprocessing: dict[str, Any],
    ) -> FeedSpec:
        """The feed of ``name`` with its labels and architecture version from
        ``shared.model_specs``."""
        spec = MODEL_SPECS[name]
        if list(inputs) != list(spec.inputs):
            raise AssertionError(f"{name}: feeds {list(inputs)}, the spec says {spec.inputs}")
        return cls(
            name=name.value,
            labels=spec.labels,
            inputs=inputs,
            dtypes=dtypes,
            architecture_version=spec.architecture_version,
            preprocessing=preprocessing,
        )


def expected_specs(shapes: ModelShapes, *, sample_rate_hz: float) -> dict[str, FeedSpec]:
    """What this edge feeds each model of a directory with these shapes: images uint8 with
    the normalisation in the graph, skeleton and contact window float32 (their
    normalisation is the edge's: NTU skeleton normalisation, the manifest's mean/std)."""
    f, s, c = shapes.fusion, shapes.safety, shapes.contact
    feeds = (
        FeedSpec.of(
            ModelName.FUSION,
            inputs={
                "rgb": [3, f.frames, f.height, f.width],
                "skeleton": [3, f.skeleton_frames, NUM_JOINTS, f.persons],
            },
            dtypes={"rgb": "uint8", "skeleton": "float32"},
            preprocessing={
                "channel_order": "rgb",
                "rgb_normalisation": "in_graph",
                "crop_alpha": CROP_ALPHA,
                "skeleton_normalisation": "ntu_spine_mid_first_frame",
            },
        ),
        FeedSpec.of(
            ModelName.SAFETY,
            inputs={"frames": [3, s.frames, s.height, s.width]},
            dtypes={"frames": "uint8"},
            preprocessing={
                "layout": "NCTHW",
                "channel_order": "rgb",
                "skeleton_overlay": True,
                "normalisation": "in_graph",
            },
        ),
        FeedSpec.of(
            ModelName.CONTACT,
            inputs={"window": [c.window, len(CONTACT_FEATURES)]},
            dtypes={"window": "float32"},
            preprocessing={
                "layout": "NWF",
                "features": list(CONTACT_FEATURES),
                "normalisation": "per_feature_mean_std",
                "sample_rate_hz": sample_rate_hz,
            },
        ),
    )
    return {feed.name: feed for feed in feeds}
