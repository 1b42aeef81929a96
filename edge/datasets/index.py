"""A dataset's ``index.json`` (written by ``hrc twin dataset``): its recordings and splits.

The index lists one entry per recording (``file`` relative to the index, ``sha256``,
``seed``, ``subject``, ``view``, ``scenario``, ``split``: ``{"cross_subject": ...,
"cross_view": ...}`` with values ``train``, ``validation``, ``test``, ``any`` (no cameras, so
no view) or ``held_out``). ``DatasetIndex.load`` reads it, ``select`` picks a split.

Seeds at or above ``HELD_OUT_SEEDS`` (90000) are the product's held-out evaluation set:
``select`` refuses them in any split but ``held_out``, so nothing trains or tunes on them.
``describe`` summarises what a model was trained on for its manifest (index sha256, the
seed ranges of each split).
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from pathlib import Path

from edge.datasets.recording import RecordingError

__all__ = [
    "HELD_OUT_SEEDS",
    "SPLIT_KINDS",
    "DatasetIndex",
    "IndexEntry",
    "seed_ranges",
]

HELD_OUT_SEEDS = 90000
SPLIT_KINDS = ("cross_subject", "cross_view")
_SPLITS = ("train", "validation", "test", "any", "held_out")


@dataclass(frozen=True)
class IndexEntry:
    """One recording of a dataset."""

    path: Path
    sha256: str
    seed: int
    subject: str
    view: int | None
    scenario: str
    split: dict[str, str]

    @property
    def name(self) -> str:
        return self.path.stem


def seed_ranges(seeds: list[int]) -> str:
    """``[0, 1, 2, 5, 7, 8]`` -> ``"0-2,5,7-8"``."""
    parts, run = [], []
    for s in sorted(set(seeds)):
        if run and s == run[-1] + 1:
            run.append(s)
            continue
        if run:
            parts.append(str(run[0]) if len(run) == 1 else f"{run[0]}-{run[-1]}")
        run = [s]
    if run:
        parts.append(str(run[0]) if len(run) == 1 else f"{run[0]}-{run[-1]}")
    return ",".join(parts)


def _sha256(path: Path) -> str:
    with path.open("rb") as handle:
        return hashlib.file_digest(handle, "sha256").hexdigest()


@dataclass(frozen=True)
class DatasetIndex:
    """A loaded ``index.json``; ``sha256`` is the index file's own digest."""

    path: Path
    sha256: str
    entries: tuple[IndexEntry, ...]

    @property
    def root(self) -> Path:
        return self.path.parent

    @classmethod
    def load(cls, path: str | Path) -> DatasetIndex:
        path = Path(path)
        if path.is_dir():
            path = path / "index.json"
        try:
            raw = path.read_bytes()
            index = json.loads(raw)
        except OSError as exc:
            raise RecordingError(f"cannot read the dataset index {path}: {exc}") from exc
        except ValueError as exc:
            raise RecordingError(f"{path}: the dataset index is not JSON: {exc}") from exc
        records = index.get("recordings") if isinstance(index, dict) else None
        if not isinstance(records, list) or not records:
            raise RecordingError(f"{path}: expected a 'recordings' list, got none")
        entries = []
        for k, rec in enumerate(records):
            try:
                split = {kind: str(rec["split"][kind]) for kind in SPLIT_KINDS}
                entry = IndexEntry(
                    path=path.parent / str(rec["file"]),
                    sha256=str(rec["sha256"]),
                    seed=int(rec["seed"]),
                    subject=str(rec["subject"]),
                    view=None if rec.get("view") is None else int(rec["view"]),
                    scenario=str(rec["scenario"]),
                    split=split,
                )
            except (KeyError, TypeError, ValueError) as exc:
                raise RecordingError(
                    f"{path}: recording {k} lacks file/sha256/seed/subject/scenario/split ({exc!r})"
                ) from exc
            bad = {v for v in split.values() if v not in _SPLITS}
            if bad:
                raise RecordingError(f"{path}: recording {k} has splits {bad}; expected {_SPLITS}")
            entries.append(entry)
        return cls(path, hashlib.sha256(raw).hexdigest(), tuple(entries))

    def select(
        self, split: str, *, kind: str = "cross_subject", scenarios: tuple[str, ...] = ()
    ) -> list[IndexEntry]:
        """The recordings of ``split`` under ``kind`` (``any``, a recording without cameras,
        takes its cross-subject split), optionally only ``scenarios``."""
        if kind not in SPLIT_KINDS:
            raise RecordingError(f"split kind {kind!r}: expected one of {SPLIT_KINDS}")
        chosen = []
        for e in self.entries:
            have = e.split[kind]
            if have == "any":  # no cameras, so no view to hold out: the subject split
                have = e.split["cross_subject"]
            if have != split or (scenarios and e.scenario not in scenarios):
                continue
            if split != "held_out" and e.seed >= HELD_OUT_SEEDS:
                raise RecordingError(
                    f"{self.path}: {e.path.name} has seed {e.seed} >= {HELD_OUT_SEEDS} in "
                    f"split {split!r}: held-out seeds are for evaluation only"
                )
            chosen.append(e)
        return chosen

    def verify(self, entries: list[IndexEntry]) -> None:
        """Check each recording's sha256 against the index (``RecordingError`` naming it)."""
        for e in entries:
            if not e.path.is_file():
                raise RecordingError(f"{self.path}: recording {e.path} is missing")
            actual = _sha256(e.path)
            if actual != e.sha256:
                raise RecordingError(f"{e.path}: sha256 {actual}, the index says {e.sha256}")

    def describe(self, splits: dict[str, list[IndexEntry]], kind: str) -> dict[str, object]:
        """What a manifest records about the data: the index, its digest, the split kind
        and the seed ranges (and recording counts) of each split used."""
        return {
            "index": str(self.path),
            "index_sha256": self.sha256,
            "split_kind": kind,
            "seeds": {name: seed_ranges([e.seed for e in es]) for name, es in splits.items()},
            "recordings": {name: len(es) for name, es in splits.items()},
        }
