"""Torch checkpoints that know which network they belong to, and refuse to load elsewhere.

A checkpoint is one ``torch.save`` file::

    {"architecture": {"name": "fusion", "variant": "edge", "version": 2},
     "state_dict": {...},
     "config": {...} | None,
     "training": {"data": "...", "metrics": {...}, "epochs": 30} | None}

``config`` is the network's config as trained (``model.config``): a variant's config with
trained feeder statistics (the contact window's mean/std) differs from ``VARIANTS``; an
export rebuilds the network from it (``checkpoint_spec``).

``load_checkpoint`` refuses (``NetError``, one line naming both sides) a file saved for
another network, variant or architecture version (``edge.model_contract``), and a bare
state dict, which says nothing of what it was trained as: weights of unknown architecture
are not loaded on a guess. Training code saves with ``save_checkpoint``; ``hrc export
--weights`` loads with ``load_checkpoint``.
"""

from __future__ import annotations

import dataclasses
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch

from edge.errors import NetError
from edge.nets.registry import NetSpec

__all__ = ["Checkpoint", "checkpoint_spec", "load_checkpoint", "save_checkpoint"]


@dataclass(frozen=True)
class Checkpoint:
    """What ``load_checkpoint`` found besides the weights (already in the model)."""

    name: str
    variant: str
    version: int
    training: dict[str, Any] | None


def save_checkpoint(
    path: Path, model: torch.nn.Module, spec: NetSpec, training: dict[str, Any] | None = None
) -> Path:
    """Write ``model``'s weights with ``spec``'s name, variant and architecture version and
    the model's own config (atomically: a crash leaves the old file or the new one, never
    half of one)."""
    path = Path(path)
    config = getattr(model, "config", None)
    path.parent.mkdir(parents=True, exist_ok=True)
    blob = {
        "architecture": {
            "name": spec.name,
            "variant": spec.variant,
            "version": spec.architecture_version,
        },
        "state_dict": model.state_dict(),
        "config": config.model_dump(mode="json") if config is not None else None,
        "training": training,
    }
    tmp = path.with_name(path.name + ".tmp")
    torch.save(blob, tmp)
    os.replace(tmp, path)
    return path


def _read(path: Path) -> dict[str, Any]:
    try:
        blob = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # torch.load raises many unrelated types on a corrupt file
        raise NetError(f"cannot read checkpoint {path}: {exc}") from exc
    return blob if isinstance(blob, dict) else {}


def checkpoint_spec(path: Path, spec: NetSpec) -> NetSpec:
    """``spec`` with the config the checkpoint was trained with (``spec`` itself when the
    checkpoint records none); ``NetError`` when that config is not valid for the network."""
    raw = _read(Path(path)).get("config")
    if not isinstance(raw, dict):
        return spec
    try:
        config = type(spec.config).model_validate(raw)
    except ValueError as exc:
        raise NetError(f"checkpoint {path}: its config is not a {spec.name} config: {exc}") from exc
    return dataclasses.replace(spec, config=config)


def load_checkpoint(path: Path, model: torch.nn.Module, spec: NetSpec) -> Checkpoint:
    """Load ``path`` into ``model`` (built from ``spec``); ``NetError`` when the file is not a
    checkpoint of exactly ``spec``'s network, variant and architecture version."""
    path = Path(path)
    blob = _read(path)
    arch = blob.get("architecture")
    if not isinstance(arch, dict) or "state_dict" not in blob:
        raise NetError(
            f"{path} is not a checkpoint with an architecture header (a bare state dict?); "
            f"expected one written by edge.nets.checkpoint.save_checkpoint for "
            f"{spec.name}/{spec.variant} architecture v{spec.architecture_version}"
        )
    want = (spec.name, spec.variant, spec.architecture_version)
    have = (arch.get("name"), arch.get("variant"), arch.get("version"))
    if have != want:
        raise NetError(
            f"checkpoint {path} holds {have[0]}/{have[1]} architecture v{have[2]}, this code "
            f"builds {want[0]}/{want[1]} architecture v{want[2]}: its weights do not fit "
            "(retrain, or export with the code version that trained it)"
        )
    try:
        model.load_state_dict(blob["state_dict"])
    except (RuntimeError, TypeError) as exc:
        raise NetError(f"checkpoint {path} does not fit {spec.name}/{spec.variant}: {exc}") from exc
    training = blob.get("training")
    return Checkpoint(*want, training=training if isinstance(training, dict) else None)
