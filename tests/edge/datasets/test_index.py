"""A dataset index: splits by seed, held-out seeds refused, what a manifest records."""

from __future__ import annotations

import json

import pytest

from edge.datasets.index import DatasetIndex, seed_ranges
from edge.datasets.recording import RecordingError


def test_splits_are_contiguous_seed_ranges(dataset):
    index = DatasetIndex.load(dataset)
    seeds = {s: [e.seed for e in index.select(s)] for s in ("train", "validation", "test")}
    assert seeds == {"train": [0, 1, 2, 3, 4], "validation": [5], "test": [6]}
    described = index.describe({k: index.select(k) for k in seeds}, "cross_subject")
    assert described["seeds"] == {"train": "0-4", "validation": "5", "test": "6"}
    assert len(described["index_sha256"]) == 64


def test_seed_ranges_are_compact():
    assert seed_ranges([7, 0, 1, 2, 5, 8]) == "0-2,5,7-8"


def test_a_held_out_seed_in_a_training_split_is_refused(dataset, tmp_path):
    index = json.loads(dataset.read_text())
    index["recordings"][0]["seed"] = 90001
    (tmp_path / "index.json").write_text(json.dumps(index))
    with pytest.raises(RecordingError, match="90001 >= 90000"):
        DatasetIndex.load(tmp_path).select("train")


def test_a_recording_whose_digest_changed_is_refused(dataset, tmp_path):
    index = json.loads(dataset.read_text())
    index["recordings"][0]["sha256"] = "0" * 64
    (tmp_path / "index.json").write_text(json.dumps(index))
    for rec in index["recordings"]:
        (tmp_path / rec["file"]).symlink_to(dataset.parent / rec["file"])
    loaded = DatasetIndex.load(tmp_path)
    with pytest.raises(RecordingError, match="the index says 0000"):
        loaded.verify(loaded.select("train"))
