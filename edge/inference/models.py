"""The edge's three models behind one of two inference backends, checked against what the edge
feeds.

A model repository (``edge.inference.repository``) holds ``<name>/<variant>/model.onnx`` and
its manifest ``model.json`` (written by ``hrc export``; ``edge.inference.manifest``) for
fusion, safety and contact, and ``repository.json`` naming the variant of each that loads by
default (``variants`` picks others). Loading:

1. each manifest is read, its ONNX file's sha256 verified and its name and variant checked
   against its folder;
2. the model-shaped parameters (N, N_s, M, crop size, safety frames, W) are taken from the
   manifests (``edge.inference.shapes.ModelShapes``); settings that name one must agree
   (``ConfigError`` otherwise);
3. ``Manifest.check_matches`` compares each manifest with what this edge will feed
   (``expected_specs``: input shapes and dtypes, labels in ``shared.vocab`` order, the
   architecture version, the preprocessing the feeder relies on) and raises
   ``ManifestError`` on any difference;
4. the ONNX file is opened by the chosen backend (``edge.inference.backends``: ``onnxruntime``, the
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
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pydantic import ValidationError

from edge.errors import ConfigError, ManifestError, ModelError
from edge.inference.backends import open_session
from edge.inference.manifest import Manifest
from edge.inference.repository import Repository, parse_variants
from edge.inference.shapes import ModelShapes, check_overrides, expected_specs
from shared.messages import SHA256_PREFIX, ModelRef
from shared.model_specs import MODEL_NAMES

__all__ = ["MODEL_NAMES", "ModelSet", "OnnxModel", "int8_files", "model_ref"]

log = logging.getLogger(__name__)


def int8_files(directory: Path, variants: Mapping[str, str] | list[str] | None = None) -> bool:
    """Whether every model's chosen variant in ``directory`` has an int8 manifest (False
    where the repository cannot be read: loading it says why)."""
    try:
        repository = Repository.open(Path(directory))
        chosen = parse_variants(variants)
        return all(repository.has(n, "int8", chosen.get(n)) for n in MODEL_NAMES)
    except (ConfigError, ManifestError, OSError):
        return False


def model_ref(manifest: Manifest) -> ModelRef:
    """What a prediction names this model by (provenance): its name, the build its manifest
    states (variant-v{architecture version}-precision) and the first hex digits of the sha256
    the manifest records for its ONNX file, which ``load_manifest`` checked against the file
    (an int8 manifest names its own file, so int8 and fp32 differ)."""
    try:
        return ModelRef(
            name=manifest.name,
            version=f"{manifest.variant}-v{manifest.architecture_version}-{manifest.precision}",
            sha256=manifest.onnx_sha256[:SHA256_PREFIX],
        )
    except ValidationError as exc:
        raise ManifestError(
            f"{manifest.name}/{manifest.variant}: cannot name this model on the wire "
            f"(variant, onnx_sha256): {exc}"
        ) from exc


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
        #: The model's provenance in every prediction it contributes to (once, at load).
        self.ref = model_ref(manifest)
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
    """The three loaded models and the model-shaped parameters their manifests state."""

    fusion: OnnxModel
    safety: OnnxModel
    contact: OnnxModel
    shapes: ModelShapes

    @property
    def untrained(self) -> list[str]:
        """Names of the models whose manifests say the weights are random."""
        return [m.name for m in (self.fusion, self.safety, self.contact) if not m.manifest.trained]

    @property
    def refs(self) -> list[ModelRef]:
        """The provenance of the three loaded models (fusion, safety, contact)."""
        return [m.ref for m in (self.fusion, self.safety, self.contact)]

    def describe(self) -> dict[str, str]:
        return {
            m.name: f"{m.manifest.variant} arch v{m.manifest.architecture_version} "
            f"{m.manifest.precision} on {m.backend}" + ("" if m.manifest.trained else " UNTRAINED")
            for m in (self.fusion, self.safety, self.contact)
        }

    @classmethod
    def load(
        cls,
        directory: Path,
        *,
        variants: Mapping[str, str] | list[str] | None = None,
        frames: int | None = None,
        skeleton_frames: int | None = None,
        max_bodies: int | None = None,
        contact_window: int | None = None,
        sample_rate_hz: float = 200.0,
        threads: int = 2,
        contact_threads: int = 1,
        precision: str = "fp32",
        backend: str = "onnxruntime",
        ov_hint: str = "fp32",
        require_trained: bool = False,
    ) -> ModelSet:
        """Load and check all three models of the repository ``directory`` (the default
        variants of its ``repository.json``, or those ``variants`` names) on ``backend``
        (``onnxruntime`` or ``openvino`` with precision hint ``ov_hint``). The model-shaped
        parameters come from the manifests; ``frames``, ``skeleton_frames``, ``max_bodies``
        and ``contact_window`` are optional overrides that must agree (``ConfigError`` in
        one line otherwise). ``ManifestError``/``ConfigError``/``ModelError`` say which file
        is wrong and how. The manifests are checked before any backend is touched, so both
        backends refuse the same directories with the same errors. ``require_trained`` (the
        edge process, unless ``--allow-untrained``) refuses manifests with ``training:
        null``: random weights would put confident-looking labels on the wire."""
        directory = Path(directory)
        repository = Repository.open(directory)
        chosen = parse_variants(variants)
        manifests: dict[str, Manifest] = {}
        paths: dict[str, Path] = {}
        for name in MODEL_NAMES:
            paths[name] = repository.manifest_path(name, precision, chosen.get(name))
            manifests[name] = repository.manifest(name, precision, chosen.get(name))
            if manifests[name].precision != precision:
                raise ManifestError(
                    f"{paths[name]}: precision is {manifests[name].precision}, expected {precision}"
                )
        untrained = [n for n, m in manifests.items() if not m.trained]
        if require_trained and untrained:
            raise ConfigError(
                f"model directory {directory}: {', '.join(untrained)} untrained (manifest "
                "training: null, random weights); use trained models (hrc train, the "
                "repository's models/) or pass --allow-untrained (tests and smoke runs only)"
            )
        shapes = ModelShapes.of(manifests)
        check_overrides(
            shapes,
            {
                "frames": frames,
                "skeleton_frames": skeleton_frames,
                "max_bodies": max_bodies,
                "contact_window": contact_window,
            },
        )
        for name, spec in expected_specs(shapes, sample_rate_hz=sample_rate_hz).items():
            manifests[name].check_matches(
                name=spec.name,
                labels=spec.labels,
                inputs=spec.inputs,
                dtypes=spec.dtypes,
                architecture_version=spec.architecture_version,
                preprocessing=spec.preprocessing,
            )
        models = {
            name: OnnxModel(
                manifests[name],
                paths[name].parent / manifests[name].onnx_file,
                threads=contact_threads if name == "contact" else threads,
                backend=backend,
                ov_hint=ov_hint,
            )
            for name in MODEL_NAMES
        }
        loaded = cls(models["fusion"], models["safety"], models["contact"], shapes)
        for name, text in loaded.describe().items():
            log.info("model %s: %s", name, text)
        return loaded
