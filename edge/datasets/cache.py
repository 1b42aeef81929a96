"""The preprocessed-sample cache: each recording's samples, extracted once, as ``.npy`` shards.

Decoding JPEGs, cropping and drawing cost far more than a training step of the small
networks, so ``ensure`` runs ``edge.datasets.extract`` once per recording and input shape
and writes the result under the dataset directory::

    DATASET/cache/<recording>/<part>-<key>/   part: fusion | safety | contact
        rgb.npy skeleton.npy  |  frames.npy  |  rows.npy      one row per sample
        meta.json                                           labels and provenance per sample

``key`` is a digest of everything the samples depend on (the recording's sha256, the
model-shaped parameters, the tick stride, the no-contact subsampling and ``CACHE_VERSION``),
so a changed input contract never reads stale samples. A part is written to a temporary
directory and renamed when complete: an interrupted build leaves nothing half-written, and
several processes may build different recordings at once (``ensure_all``'s ``workers``).
``Shard`` opens the arrays as read-only memory maps: epochs read pages, not JPEGs, and
DataLoader workers share the page cache.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import shutil
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from multiprocessing import get_context
from pathlib import Path
from typing import Any

import numpy as np

from edge.datasets.extract import Extracted, extract
from edge.datasets.index import IndexEntry
from edge.datasets.recording import RecordingError
from edge.inference.shapes import ModelShapes
from edge.model_contract import CONTACT_FEATURES
from shared.model_specs import MODEL_NAMES
from shared.skeleton import NUM_JOINTS

__all__ = ["CACHE_VERSION", "PARTS", "Shard", "ensure", "ensure_all", "part_key"]

log = logging.getLogger(__name__)

#: Bump when what a cached sample holds changes without a change of the parameters below.
CACHE_VERSION = 1
PARTS = MODEL_NAMES


def _shape_params(shapes: ModelShapes, part: str, stride: int | None, negative_every: int):
    f, s = shapes.fusion, shapes.safety
    camera = {
        "fusion": [f.frames, f.skeleton_frames, f.persons, f.height, f.width],
        "safety": [s.frames, s.height, s.width],
        "stride": stride or f.frames,
    }
    if part == "contact":
        return {"window": shapes.contact.window, "negative_every": negative_every}
    return camera


def part_key(
    entry: IndexEntry, shapes: ModelShapes, part: str, stride: int | None, negative_every: int
) -> str:
    """The digest naming one part's samples of one recording (module doc)."""
    blob = json.dumps(
        {
            "version": CACHE_VERSION,
            "recording": entry.sha256,
            "part": part,
            "params": _shape_params(shapes, part, stride, negative_every),
        },
        sort_keys=True,
    )
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


@dataclass(frozen=True)
class Shard:
    """One part of one recording: its arrays (read-only memory maps) and per-sample meta."""

    path: Path
    arrays: dict[str, np.ndarray]
    meta: list[dict[str, Any]]
    recording: IndexEntry

    def __len__(self) -> int:
        return len(self.meta)

    @classmethod
    def open(cls, path: Path, entry: IndexEntry) -> Shard:
        meta = json.loads((path / "meta.json").read_text())
        arrays = {p.stem: np.load(p, mmap_mode="r") for p in sorted(path.glob("*.npy"))}
        return cls(path, arrays, meta["samples"], entry)


def _empty(part: str, shapes: ModelShapes) -> dict[str, np.ndarray]:
    f, s = shapes.fusion, shapes.safety
    if part == "fusion":
        return {
            "rgb": np.zeros((0, 3, f.frames, f.height, f.width), np.uint8),
            "skeleton": np.zeros((0, 3, f.skeleton_frames, NUM_JOINTS, f.persons), np.float32),
        }
    if part == "safety":
        return {"frames": np.zeros((0, 3, s.frames, s.height, s.width), np.uint8)}
    return {"rows": np.zeros((0, shapes.contact.window, len(CONTACT_FEATURES)), np.float32)}


def _arrays(part: str, got: Extracted, shapes: ModelShapes) -> tuple[dict, list]:
    lists = {
        "fusion": ({"rgb": got.fusion_rgb, "skeleton": got.fusion_skeleton}, got.fusion_meta),
        "safety": ({"frames": got.safety_frames}, got.safety_meta),
        "contact": ({"rows": got.contact_rows}, got.contact_meta),
    }[part]
    arrays, meta = lists
    if not meta:
        return _empty(part, shapes), meta
    return {k: np.stack(v) for k, v in arrays.items()}, meta


def _write(final: Path, arrays: dict[str, np.ndarray], meta: list, counts: dict) -> None:
    tmp = final.with_name(f".{final.name}.{os.getpid()}.partial")
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir(parents=True)
    for name, array in arrays.items():
        np.save(tmp / f"{name}.npy", array)
    (tmp / "meta.json").write_text(json.dumps({"samples": meta, "counts": counts}))
    try:
        os.replace(tmp, final)
    except OSError:  # another process finished the same part first: theirs is as good
        shutil.rmtree(tmp, ignore_errors=True)


def ensure(
    entry: IndexEntry,
    shapes: ModelShapes,
    parts: tuple[str, ...],
    *,
    stride: int | None = None,
    negative_every: int = 1,
) -> dict[str, Shard]:
    """The shards of ``parts`` for one recording, extracting (in one pass) those missing."""
    bad = [p for p in parts if p not in PARTS]
    if bad:
        raise RecordingError(f"cache parts {bad}: expected some of {PARTS}")
    root = entry.path.parent / "cache" / entry.name
    dirs = {p: root / f"{p}-{part_key(entry, shapes, p, stride, negative_every)}" for p in parts}
    missing = [p for p, d in dirs.items() if not (d / "meta.json").is_file()]
    if missing:
        if not entry.path.is_file():
            raise RecordingError(f"recording {entry.path} is missing")
        with entry.path.open("rb") as handle:
            actual = hashlib.file_digest(handle, "sha256").hexdigest()
        if actual != entry.sha256:  # samples are cached under the index's digest
            raise RecordingError(f"{entry.path}: sha256 {actual}, the index says {entry.sha256}")
        got = extract(
            entry.path,
            shapes,
            fusion="fusion" in missing,
            safety="safety" in missing,
            contact="contact" in missing,
            stride=stride,
            negative_every=negative_every,
        )
        for part in missing:
            arrays, meta = _arrays(part, got, shapes)
            _write(dirs[part], arrays, meta, dict(got.counts))
        log.info("cached %s: %s (%s)", entry.name, missing, dict(got.counts))
    return {p: Shard.open(d, entry) for p, d in dirs.items()}


def _ensure_one(args: tuple) -> str:
    entry, shapes, parts, stride, negative_every = args
    ensure(entry, shapes, parts, stride=stride, negative_every=negative_every)
    return entry.name


def ensure_all(
    entries: list[IndexEntry],
    shapes: ModelShapes,
    parts: tuple[str, ...],
    *,
    stride: int | None = None,
    negative_every: int = 1,
    workers: int = 1,
    progress: Callable[[str], None] = lambda name: None,
) -> list[dict[str, Shard]]:
    """``ensure`` for every recording, ``workers`` processes in parallel (spawned: the
    caller may hold torch threads); returns the shards in ``entries`` order."""
    jobs = [(e, shapes, parts, stride, negative_every) for e in entries]
    if workers > 1 and len(entries) > 1:
        with ProcessPoolExecutor(min(workers, len(jobs)), mp_context=get_context("spawn")) as pool:
            for name in pool.map(_ensure_one, jobs):
                progress(name)
    else:
        for job in jobs:
            progress(_ensure_one(job))
    return [ensure(*job[:3], stride=stride, negative_every=negative_every) for job in jobs]
