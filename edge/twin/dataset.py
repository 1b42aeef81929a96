"""``hrc twin dataset``: the recordings training uses, regenerated from seed ranges.

A dataset is a directory of recordings plus ``index.json``. The plan is fixed by the
arguments: for every subject seed, one recording per scenario of ``PLAN`` (durations and
cameras there), each from one camera rig (view) chosen by rotation over the views. Splits:

- cross-subject: the subject seeds in order, the first 70 % ``train``, the next 15 %
  ``validation``, the rest ``test`` (contiguous seed ranges);
- cross-view: the views in order, the last one ``test``, the one before ``validation``, the
  others ``train`` (with fewer than three views: all ``train``).

Seeds >= ``HELD_OUT_SEEDS`` (90000) are the product's held-out evaluation set: a training
dataset refuses them, and ``held_out=True`` makes an evaluation set from them only (every
split ``held_out``).

Sharding and resuming: subject ``k`` of the plan (all its recordings) belongs to shard
``k mod n``; each recording is
written to a temporary name and renamed when complete, then described by a sidecar
``<name>.json`` (sha256, seed, subject, views, scenario, split). A shard skips recordings
whose sidecar exists and whose file still has that sha256, so an interrupted shard resumes
where it stopped, and n processes (or machines sharing the directory) build it in parallel.
Each run rewrites ``index.json`` from the sidecars present.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from edge.errors import TwinError
from edge.twin.run import HELD_OUT_SEEDS, TwinConfig

__all__ = ["PLAN", "DatasetEntry", "parse_range", "parse_shard", "plan", "write_dataset"]

#: Per subject: (scenario, seconds, cameras). Sized so that 40 subjects exceed the papers'
#: sets (docs/twin.md): P1 AAD 939 action samples, P2 ~9,000 safety frames and 1,114
#: contact windows, and a daily-action source set of ~100 samples per class.
PLAN: tuple[tuple[str, float, int], ...] = (
    ("production", 60.0, 2),
    ("daily", 60.0, 2),
    ("safety", 20.0, 2),
    ("contact", 300.0, 0),
)
#: What every dataset recording shares (depth off: no model reads it; Kinect-like noise).
RECORDING = {"depth": False, "joint_noise": 0.01}


def parse_range(text: str, what: str) -> list[int]:
    """``"0-39"``, ``"5"`` or ``"0-9,20-29"`` as a sorted list of distinct integers >= 0."""
    out: set[int] = set()
    for part in str(text).split(","):
        match = re.fullmatch(r"\s*(\d+)\s*(?:-\s*(\d+)\s*)?", part)
        if not match:
            raise TwinError(f"{what}: expected ranges like 0-39 or 0-9,20-29, got {text!r}")
        low, high = int(match[1]), int(match[2] or match[1])
        if high < low:
            raise TwinError(f"{what}: range {part.strip()!r} ends before it starts")
        if high - low > 100_000:
            raise TwinError(f"{what}: range {part.strip()!r} is too large")
        out.update(range(low, high + 1))
    return sorted(out)


def parse_shard(text: str) -> tuple[int, int]:
    """``"i/n"`` with 0 <= i < n."""
    match = re.fullmatch(r"(\d+)/(\d+)", str(text).strip())
    if not match or not 0 <= int(match[1]) < int(match[2]):
        raise TwinError(f"shard: expected i/n with 0 <= i < n, got {text!r}")
    return int(match[1]), int(match[2])


def _split(items: list[int], item: int, kind: str) -> str:
    if kind == "subject":
        k = items.index(item)
        train = round(0.7 * len(items))
        validation = train + max(round(0.15 * len(items)), 1 if len(items) > 2 else 0)
        return "train" if k < train else ("validation" if k < validation else "test")
    if len(items) < 3:
        return "train"
    return {items[-1]: "test", items[-2]: "validation"}.get(item, "train")


@dataclass(frozen=True)
class DatasetEntry:
    """One recording of the plan."""

    name: str
    config: TwinConfig
    split: dict[str, str]


def plan(
    subjects: list[int],
    views: list[int],
    *,
    held_out: bool = False,
    size: tuple[int, int] = (640, 360),
    scale: float = 1.0,
    scenarios: tuple[str, ...] | None = None,
) -> list[DatasetEntry]:
    """Every recording of the dataset, in a fixed order (``scale`` shortens durations,
    for tests and timing runs; ``scenarios`` keeps only those rows of ``PLAN``, each on the
    view it has in the whole plan, so a partial set names the same recordings)."""
    if not subjects or not views:
        raise TwinError("dataset: give at least one subject seed and one view")
    known = [s for s, _, _ in PLAN]
    if scenarios is not None:
        unknown = [s for s in scenarios if s not in known]
        if unknown or not scenarios:
            raise TwinError(f"scenarios: expected some of {known}, got {list(scenarios)}")
    reserved = [s for s in subjects if s >= HELD_OUT_SEEDS]
    if held_out and len(reserved) != len(subjects):
        raise TwinError(f"held-out: subject seeds must be >= {HELD_OUT_SEEDS}")
    if not held_out and reserved:
        raise TwinError(
            f"subjects: seeds >= {HELD_OUT_SEEDS} are reserved for held-out evaluation "
            f"(got {reserved[0]}); use --held-out for an evaluation set"
        )
    entries = []
    for s_index, seed in enumerate(subjects):
        for p_index, (scenario, seconds, cameras) in enumerate(PLAN):
            if scenarios is not None and scenario not in scenarios:
                continue
            # Each scenario walks through every view as subjects go by (subject + row, not
            # subject x rows + row: with 4 rows and 8 views that gave each scenario 2 views).
            view = views[(s_index + p_index) % len(views)]
            config = TwinConfig(
                seed=seed,
                view=view,
                scenario=scenario,
                duration=seconds * scale,
                cameras=cameras,
                width=size[0],
                height=size[1],
                **RECORDING,
            )
            split = (
                {"cross_subject": "held_out", "cross_view": "held_out"}
                if held_out
                else {
                    "cross_subject": _split(subjects, seed, "subject"),
                    "cross_view": _split(views, view, "view") if cameras else "any",
                }
            )
            entries.append(DatasetEntry(f"s{seed:05d}_{scenario}_v{view}", config, split))
    return entries


def _sha256(path: Path) -> str:
    with path.open("rb") as handle:
        return hashlib.file_digest(handle, "sha256").hexdigest()


def _done(out: Path, entry: DatasetEntry) -> bool:
    sidecar, recording = out / f"{entry.name}.json", out / f"{entry.name}.mcap"
    if not (sidecar.is_file() and recording.is_file()):
        return False
    try:
        return json.loads(sidecar.read_text())["sha256"] == _sha256(recording)
    except (OSError, ValueError, KeyError):
        return False


def write_dataset(
    out: str | Path,
    entries: list[DatasetEntry],
    *,
    shard: tuple[int, int] = (0, 1),
    progress: Callable[[str], None] = lambda line: None,
    record_fn=None,
) -> dict:
    """Write this shard's recordings of ``entries`` into ``out`` (skipping complete ones) and
    rewrite ``out/index.json``; returns the index."""
    from edge.twin.run import record

    record_fn = record_fn or record
    out = Path(out)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise TwinError(f"{out}: cannot create the dataset directory: {exc}") from exc
    i, n = shard
    # Whole subjects per shard (the plan is subject-major), so shards cost about the same.
    seeds = list(dict.fromkeys(e.config.seed for e in entries))
    mine = [e for e in entries if seeds.index(e.config.seed) % n == i]
    for k, entry in enumerate(mine):
        if _done(out, entry):
            progress(f"[{k + 1}/{len(mine)}] {entry.name}: done already")
            continue
        began = time.perf_counter()
        partial = out / f".{entry.name}.mcap.partial"
        result = record_fn(entry.config, partial)
        final = out / f"{entry.name}.mcap"
        partial.replace(final)
        c = entry.config
        sidecar = {
            "file": final.name,
            "sha256": _sha256(final),
            "bytes": final.stat().st_size,
            "seed": c.seed,
            "subject": result.subject,
            "view": c.view_id,
            "cameras": [f"{c.camera_prefix}{j}" for j in range(c.cameras)],
            "scenario": c.scenario,
            "duration": c.duration,
            "split": entry.split,
            "frames": result.frames,
            "batches": result.batches,
            "contacts": len(result.contacts),
            "seconds_to_make": round(time.perf_counter() - began, 1),
        }
        (out / f"{entry.name}.json").write_text(json.dumps(sidecar, indent=1) + "\n")
        progress(f"[{k + 1}/{len(mine)}] {entry.name}: {sidecar['seconds_to_make']} s")
    return write_index(out, entries)


def write_index(out: Path, entries: list[DatasetEntry]) -> dict:
    """``index.json`` from the sidecars present (``missing`` lists what is still to make)."""
    recordings, missing = [], []
    for entry in entries:
        sidecar = out / f"{entry.name}.json"
        if sidecar.is_file():
            recordings.append(json.loads(sidecar.read_text()))
        else:
            missing.append(entry.name)
    index = {
        "format": 1,
        "plan": [
            {"scenario": s, "seconds": d, "cameras": c}
            for s, d, c in PLAN
            if any(e.config.scenario == s for e in entries)
        ],
        "recording": RECORDING,
        "subjects": sorted({e.config.seed for e in entries}),
        "views": sorted({e.config.view_id for e in entries}),
        "splits": "cross_subject: subject seeds in order 70/15/15 % train/validation/test; "
        "cross_view: last view test, the one before validation, the rest train",
        "complete": not missing,
        "missing": missing,
        "recordings": recordings,
    }
    # Shards running in parallel each rewrite it: write aside, then rename (atomic).
    partial = out / f".index.{os.getpid()}.json"
    partial.write_text(json.dumps(index, indent=1) + "\n")
    partial.replace(out / "index.json")
    return index
