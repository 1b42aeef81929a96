"""The edge's three models behind one of two inference backends, checked against what the edge
feeds.

A model directory holds ``fusion.onnx``/``fusion.json``, ``safety.onnx``/``safety.json`` and
``contact.onnx``/``contact.json`` (written by ``hrc export``; ``edge.inference.manifest``). Loading:

1. each manifest is read and its ONNX file's sha256 verified;
2. ``Manifest.check_matches`` compares it with what this edge will feed (``expected_specs``:
   per-sample input shapes from the settings, labels in ``shared.vocab`` order, the
   preprocessing keys the feeder relies on) and raises ``ManifestError`` on any difference;
3. the ONNX file is opened by the chosen backend (``edge.inference.backends``: ``onnxruntime``, the
   default and the fallback, or ``openvino``) with explicit threads, and its real
   input/output names are checked against the manifest.

``OnnxModel.run`` guards its inputs (dtype, rank, per-sample shape: "got X,
expected Y", raised as ``ModelError``) whatever the backend, and each backend translates its
exceptions into ``ModelError`` with the original as ``__cause__``. The batch axis is free, so
ticks of several cameras that are due together run as one call (``edge.pipeline.predictor`` stacks
them).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from edge.errors import ConfigError, ManifestError, ModelError
from edge.inference.backends import open_session
from edge.inference.manifest import Manifest, load_manifest
from shared.skeleton import NUM_JOINTS
from shared.vocab import Action, ContactType, SafetyState, labels_of

__all__ = [
    "CONTACT_FEATURES",
    "MODEL_NAMES",
    "ModelSet",
    "ModelSpec",
    "OnnxModel",
    "expected_specs",
    "manifest_int",
    "manifest_normaliser",
    "manifest_scale",
]

log = logging.getLogger(__name__)

MODEL_NAMES = ("fusion", "safety", "contact")
#: Columns of one contact window row, in order (P2 eq. 2-6): tau_j1..7, tau_ext1..7, q, dq.
CONTACT_FEATURES: tuple[str, ...] = tuple(
    f"{signal}{j}" for signal in ("tau_j", "tau_ext", "q", "dq") for j in range(1, 8)
)
#: P2 2.4.1: the safety HAR model sees 3 frames of 320x180 RGB with the skeleton drawn on.
SAFETY_FRAMES, SAFETY_HEIGHT, SAFETY_WIDTH = 3, 180, 320


@dataclass(frozen=True)
class ModelSpec:
    """What the edge feeds one model: the argument of ``Manifest.check_matches``."""

    name: str
    labels: list[str]
    inputs: dict[str, list[int]]
    preprocessing: dict[str, Any] = field(default_factory=dict)


def manifest_int(manifest: Manifest, key: str) -> int:
    value = manifest.preprocessing.get(key)
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise ManifestError(
            f"{manifest.name}/{manifest.variant}: preprocessing[{key!r}] is {value!r}, "
            "expected a positive integer"
        )
    return value


def expected_specs(
    *,
    frames: int,
    skeleton_frames: int,
    max_bodies: int,
    contact_window: int,
    sample_rate_hz: float,
    fusion_manifest: Manifest,
) -> dict[str, ModelSpec]:
    """What this edge feeds each model. The fusion crop size (height x width) is the model's
    choice: the edge resizes its crops to what the manifest's preprocessing says."""
    height = manifest_int(fusion_manifest, "height")
    width = manifest_int(fusion_manifest, "width")
    return {
        "fusion": ModelSpec(
            name="fusion",
            labels=labels_of(Action),
            inputs={
                "rgb": [3, frames, height, width],
                "skeleton": [3, skeleton_frames, NUM_JOINTS, max_bodies],
            },
            preprocessing={
                "rgb_frames": frames,
                "skeleton_frames": skeleton_frames,
                "persons": max_bodies,
                "channel_order": "rgb",
                "crop_alpha": 2.0,
                "normalisation": "ntu_spine_mid_first_frame",
            },
        ),
        "safety": ModelSpec(
            name="safety",
            labels=labels_of(SafetyState),
            inputs={"frames": [3, SAFETY_FRAMES, SAFETY_HEIGHT, SAFETY_WIDTH]},
            preprocessing={
                "layout": "NCTHW",
                "channel_order": "rgb",
                "skeleton_overlay": True,
                "frames": SAFETY_FRAMES,
                "height": SAFETY_HEIGHT,
                "width": SAFETY_WIDTH,
            },
        ),
        "contact": ModelSpec(
            name="contact",
            labels=labels_of(ContactType),
            inputs={"window": [contact_window, len(CONTACT_FEATURES)]},
            preprocessing={
                "layout": "NWF",
                "window": contact_window,
                "features": list(CONTACT_FEATURES),
                "sample_rate_hz": sample_rate_hz,
            },
        ),
    }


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


def manifest_scale(manifest: Manifest, key: str) -> float:
    value = manifest.preprocessing.get(key, 1.0 / 255.0)
    if isinstance(value, bool) or not isinstance(value, int | float) or not 0 < value < 1e6:
        raise ManifestError(
            f"{manifest.name}: preprocessing[{key!r}] is {value!r}, expected a positive number"
        )
    return float(value)


class OnnxModel:
    """One model: its manifest, its backend session and the input guard."""

    def __init__(
        self,
        manifest: Manifest,
        onnx_path: Path,
        *,
        threads: int,
        backend: str = "onnxruntime",
        ov_hint: str = "fp32",
    ) -> None:
        self.manifest = manifest
        self.name = manifest.name
        self.session = open_session(
            onnx_path, name=self.name, threads=threads, backend=backend, ov_hint=ov_hint
        )
        have_in = sorted(self.session.input_names)
        want_in = sorted(s.name for s in manifest.inputs)
        have_out = self.session.output_names
        if have_in != want_in:
            raise ManifestError(
                f"{self.name}: the ONNX graph has inputs {have_in}, the manifest says {want_in}"
            )
        if "probs" not in have_out:
            raise ManifestError(f"{self.name}: the ONNX graph has outputs {have_out}, no 'probs'")
        self._specs = {s.name: s for s in manifest.inputs}
        self.labels = list(manifest.labels)

    @property
    def backend(self) -> str:
        """The backend and its precision hint, e.g. ``onnxruntime`` or ``openvino bf16``."""
        hint = self.session.hint
        return self.session.backend if hint is None else f"{self.session.backend} {hint}"

    def run(self, **inputs: np.ndarray) -> np.ndarray:
        """``probs`` [B, classes] for a batch; every input must have the same B."""
        batch = None
        for name, spec in self._specs.items():
            if name not in inputs:
                raise ModelError(f"{self.name}: input {name!r} missing, got {sorted(inputs)}")
            array = inputs[name]
            expected = ["B", *spec.shape[1:]]
            if not isinstance(array, np.ndarray) or array.dtype != np.dtype(spec.dtype):
                got = array.dtype if isinstance(array, np.ndarray) else type(array).__name__
                raise ModelError(
                    f"{self.name} input {name!r}: got dtype {got}, expected {spec.dtype}"
                )
            if array.ndim != len(spec.shape) or list(array.shape[1:]) != list(spec.shape[1:]):
                raise ModelError(
                    f"{self.name} input {name!r}: got shape {list(array.shape)}, "
                    f"expected {expected}"
                )
            if batch is None:
                batch = array.shape[0]
            elif array.shape[0] != batch:
                raise ModelError(
                    f"{self.name} input {name!r}: got batch {array.shape[0]}, other inputs "
                    f"have {batch}"
                )
        if not batch:
            raise ModelError(f"{self.name}: got an empty batch, expected at least one sample")
        extra = set(inputs) - set(self._specs)
        if extra:
            raise ModelError(f"{self.name}: unexpected inputs {sorted(extra)}")
        (probs,) = self.session.run(inputs, ["probs"])
        probs = np.asarray(probs, dtype=np.float32)
        if probs.shape != (batch, len(self.labels)):
            raise ModelError(
                f"{self.name}: output probs has shape {list(probs.shape)}, expected "
                f"[{batch}, {len(self.labels)}]"
            )
        return probs


@dataclass
class ModelSet:
    """The three loaded models plus the normalisation constants their manifests state."""

    fusion: OnnxModel
    safety: OnnxModel
    contact: OnnxModel
    fusion_size: tuple[int, int]  # (height, width) of the fusion crop
    fusion_scale: float
    fusion_mean: np.ndarray
    fusion_std: np.ndarray
    safety_scale: float
    safety_mean: np.ndarray
    safety_std: np.ndarray
    contact_mean: np.ndarray
    contact_std: np.ndarray

    @property
    def untrained(self) -> list[str]:
        """Names of the models whose manifests say the weights are random."""
        return [m.name for m in (self.fusion, self.safety, self.contact) if not m.manifest.trained]

    def describe(self) -> dict[str, str]:
        return {
            m.name: f"{m.manifest.variant} v{m.manifest.version} {m.manifest.precision} "
            f"on {m.backend}" + ("" if m.manifest.trained else " UNTRAINED")
            for m in (self.fusion, self.safety, self.contact)
        }

    @classmethod
    def load(
        cls,
        directory: Path,
        *,
        frames: int,
        skeleton_frames: int,
        max_bodies: int,
        contact_window: int,
        sample_rate_hz: float = 200.0,
        threads: int = 2,
        contact_threads: int = 1,
        precision: str = "fp32",
        backend: str = "onnxruntime",
        ov_hint: str = "fp32",
    ) -> ModelSet:
        """Load and check all three models on ``backend`` (``onnxruntime`` or ``openvino``
        with precision hint ``ov_hint``); ``ManifestError``/``ConfigError``/``ModelError``
        say which file is wrong and how. The manifests are checked before any backend is
        touched, so both backends refuse the same directories with the same errors."""
        directory = Path(directory)
        if not directory.is_dir():
            raise ConfigError(f"model directory {directory} does not exist")
        manifests: dict[str, Manifest] = {}
        suffix = ".json" if precision == "fp32" else f".{precision}.json"
        for name in MODEL_NAMES:
            path = directory / f"{name}{suffix}"
            if not path.is_file():
                raise ConfigError(
                    f"model directory {directory} has no {path.name}; expected "
                    f"{', '.join(n + suffix for n in MODEL_NAMES)} with their ONNX files "
                    "(run hrc export)"
                )
            manifests[name] = load_manifest(path)
            if manifests[name].precision != precision:
                raise ManifestError(
                    f"{path}: precision is {manifests[name].precision}, expected {precision}"
                )
        specs = expected_specs(
            frames=frames,
            skeleton_frames=skeleton_frames,
            max_bodies=max_bodies,
            contact_window=contact_window,
            sample_rate_hz=sample_rate_hz,
            fusion_manifest=manifests["fusion"],
        )
        for name, spec in specs.items():
            manifests[name].check_matches(
                name=spec.name,
                labels=spec.labels,
                inputs=spec.inputs,
                preprocessing=spec.preprocessing,
            )
        models = {
            name: OnnxModel(
                manifests[name],
                directory / manifests[name].onnx_file,
                threads=contact_threads if name == "contact" else threads,
                backend=backend,
                ov_hint=ov_hint,
            )
            for name in MODEL_NAMES
        }
        fusion_mean, fusion_std = manifest_normaliser(manifests["fusion"], 3)
        safety_mean, safety_std = manifest_normaliser(manifests["safety"], 3)
        contact_mean, contact_std = manifest_normaliser(manifests["contact"], len(CONTACT_FEATURES))
        loaded = cls(
            fusion=models["fusion"],
            safety=models["safety"],
            contact=models["contact"],
            fusion_size=(
                manifest_int(manifests["fusion"], "height"),
                manifest_int(manifests["fusion"], "width"),
            ),
            fusion_scale=manifest_scale(manifests["fusion"], "pixel_scale"),
            fusion_mean=fusion_mean,
            fusion_std=fusion_std,
            safety_scale=manifest_scale(manifests["safety"], "scale"),
            safety_mean=safety_mean,
            safety_std=safety_std,
            contact_mean=contact_mean,
            contact_std=contact_std,
        )
        for name, text in loaded.describe().items():
            log.info("model %s: %s", name, text)
        return loaded
