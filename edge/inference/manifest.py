"""Model manifests: what an exported ONNX file expects and produces (DESIGN.md section 7).

Written by ``hrc export`` beside ``model.onnx`` as ``model.json`` (in a model repository's
``NAME/VARIANT/``, ``edge.inference.repository``); read by the edge runtime,
which refuses a model whose manifest does not match what it feeds (``check_matches``).
Torch-free: both the exporter and the runtime import it.
"""

from __future__ import annotations

import hashlib
import json
from datetime import datetime
from pathlib import Path
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError

from edge.errors import ManifestError

__all__ = [
    "MANIFEST_VERSION",
    "Manifest",
    "TensorSpec",
    "TrainingInfo",
    "load_manifest",
    "sha256_file",
]

#: 2: ``architecture_version`` (an int, ``edge.model_contract``) replaced the string ``version``.
MANIFEST_VERSION = 2
ModelName = Literal["fusion", "safety", "contact"]


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class TensorSpec(_Strict):
    """One input or output. ``shape`` uses the string ``"B"`` for the dynamic batch axis."""

    name: str
    shape: list[int | Literal["B"]]
    dtype: Literal["float32", "int64", "uint8"] = "float32"


class TrainingInfo(_Strict):
    """How the weights were made (``hrc train``). ``metrics`` are on the dataset's own test
    split, read once after training (validation chose the epoch); ``dataset`` names the
    index (path, sha256), the split kind and the seed ranges of each split; ``command`` is
    the command line that reproduces the run."""

    data: str = Field(description="What the model was trained on (dataset, split, generator).")
    metrics: dict[str, float] = Field(default_factory=dict)
    epochs: int | None = None
    dataset: dict[str, Any] | None = None
    command: str | None = None
    seed: int | None = None


class Manifest(_Strict):
    manifest_version: int = MANIFEST_VERSION
    name: ModelName
    variant: str
    architecture_version: int = Field(
        ge=1,
        description="The network's architecture version (edge.model_contract): bumped when a "
        "change breaks saved weights or the input contract.",
    )
    inputs: list[TensorSpec]
    outputs: list[TensorSpec]
    labels: list[str] = Field(description="Output classes in order (a shared.vocab enum).")
    preprocessing: dict[str, Any] = Field(
        description="What the feeder must do to the input (frames, sizes, mean/std, ...)."
    )
    onnx_file: str
    onnx_sha256: str
    opset: int
    precision: Literal["fp32", "int8"] = "fp32"
    quantization: dict[str, Any] | None = None
    training: TrainingInfo | None = Field(
        default=None, description="null: the weights are untrained (random initialisation)."
    )
    created_at: datetime

    @property
    def trained(self) -> bool:
        return self.training is not None

    def input(self, name: str) -> TensorSpec:
        for spec in self.inputs:
            if spec.name == name:
                return spec
        raise ManifestError(
            f"{self.name}: no input named {name!r}; the manifest has "
            f"{[s.name for s in self.inputs]}"
        )

    def check_matches(
        self,
        *,
        name: str,
        labels: list[str],
        inputs: dict[str, list[int]],
        dtypes: dict[str, str] | None = None,
        architecture_version: int | None = None,
        preprocessing: dict[str, Any] | None = None,
    ) -> None:
        """Raise ``ManifestError`` unless this manifest is what the caller will feed.

        ``inputs`` maps each input name to the per-sample shape the caller produces (no batch
        axis), ``dtypes`` to its dtype; ``architecture_version`` is the version of the
        network the caller's code feeds; ``preprocessing`` lists the keys whose values the
        caller relies on.
        """
        problems: list[str] = []
        if self.name != name:
            problems.append(f"model name is {self.name!r}, expected {name!r}")
        if architecture_version is not None and self.architecture_version != architecture_version:
            problems.append(
                f"architecture version is {self.architecture_version}, this code feeds version "
                f"{architecture_version} (re-export the model with this version's hrc export)"
            )
        if self.labels != labels:
            problems.append(f"labels are {self.labels}, expected {labels}")
        have = {s.name: s for s in self.inputs}
        if set(have) != set(inputs):
            problems.append(f"inputs are {sorted(have)}, expected {sorted(inputs)}")
        for input_name, shape in inputs.items():
            spec = have.get(input_name)
            if spec is None:
                continue
            if spec.shape[:1] != ["B"] or list(spec.shape[1:]) != list(shape):
                problems.append(
                    f"input {input_name!r} has shape {spec.shape}, expected ['B', *{shape}]"
                )
            want = (dtypes or {}).get(input_name)
            if want is not None and spec.dtype != want:
                problems.append(f"input {input_name!r} is {spec.dtype}, expected {want}")
        for key, value in (preprocessing or {}).items():
            if self.preprocessing.get(key) != value:
                problems.append(
                    f"preprocessing[{key!r}] is {self.preprocessing.get(key)!r}, expected {value!r}"
                )
        if problems:
            raise ManifestError(f"{self.name}/{self.variant}: " + "; ".join(problems))


def sha256_file(path: Path) -> str:
    digest = hashlib.sha256()
    with path.open("rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            digest.update(chunk)
    return digest.hexdigest()


def load_manifest(path: Path, *, verify_sha: bool = True) -> Manifest:
    """Read ``model.json``; with ``verify_sha`` also check the ONNX file beside it. A manifest
    of another ``manifest_version`` is refused before its fields are read."""
    try:
        raw = path.read_bytes()
        version = json.loads(raw).get("manifest_version")
    except OSError as exc:
        raise ManifestError(f"cannot read manifest {path}: {exc}") from exc
    except (ValueError, AttributeError) as exc:
        raise ManifestError(f"invalid manifest {path}: not a JSON object ({exc})") from exc
    if version != MANIFEST_VERSION:
        raise ManifestError(
            f"{path}: manifest version {version!r}, this edge reads version {MANIFEST_VERSION}; "
            "re-export the model with this version's hrc export"
        )
    try:
        manifest = Manifest.model_validate_json(raw)
    except ValidationError as exc:
        raise ManifestError(f"invalid manifest {path}: {exc}") from exc
    if verify_sha:
        onnx_path = path.parent / manifest.onnx_file
        if not onnx_path.is_file():
            raise ManifestError(f"{path}: model file {onnx_path} is missing")
        actual = sha256_file(onnx_path)
        if actual != manifest.onnx_sha256:
            raise ManifestError(
                f"{onnx_path}: sha256 is {actual}, the manifest says {manifest.onnx_sha256}"
            )
    return manifest
