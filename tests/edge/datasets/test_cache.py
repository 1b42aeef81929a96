"""Samples are extracted once per recording and input shape, and read back as memory maps."""

from __future__ import annotations

import numpy as np

from edge.datasets.cache import ensure, ensure_all
from edge.datasets.extract import extract
from edge.datasets.index import DatasetIndex


def test_a_cached_part_holds_the_extracted_samples_and_is_not_rebuilt(dataset, models):
    entry = DatasetIndex.load(dataset).entries[0]
    shards = ensure(entry, models.shapes, ("fusion", "contact"))
    got = extract(entry.path, models.shapes, safety=False)
    np.testing.assert_array_equal(shards["fusion"].arrays["rgb"], np.stack(got.fusion_rgb))
    np.testing.assert_array_equal(shards["contact"].arrays["rows"], np.stack(got.contact_rows))
    assert isinstance(shards["fusion"].arrays["rgb"], np.memmap)
    assert [m["action"] for m in shards["fusion"].meta] == [m["action"] for m in got.fusion_meta]
    stamp = (shards["fusion"].path / "meta.json").stat().st_mtime_ns
    again = ensure(entry, models.shapes, ("fusion",))
    assert again["fusion"].path == shards["fusion"].path
    assert (again["fusion"].path / "meta.json").stat().st_mtime_ns == stamp


def test_another_tick_stride_is_another_part(dataset, models):
    entry = DatasetIndex.load(dataset).entries[1]
    default = ensure(entry, models.shapes, ("fusion",))["fusion"]
    dense = ensure(entry, models.shapes, ("fusion",), stride=2)["fusion"]
    assert dense.path != default.path
    assert len(dense) > 1.5 * len(default)


def test_parallel_workers_build_every_recording(dataset, models):
    entries = list(DatasetIndex.load(dataset).entries[2:5])
    shards = ensure_all(entries, models.shapes, ("contact",), negative_every=3, workers=2)
    assert [s["contact"].recording.name for s in shards] == [e.name for e in entries]
    assert all(len(s["contact"]) > 0 for s in shards)
