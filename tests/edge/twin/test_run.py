"""``record``: deterministic by seed, and the recording is what the wire carries."""

from __future__ import annotations

import numpy as np
import pytest

from edge.errors import TwinError
from edge.images import decode_rgb
from edge.twin.recording import RecordingReader
from edge.twin.run import TwinConfig, record
from shared.keys import Stream, parse_key
from shared.wire import decode_frame


def _read(path):
    with RecordingReader(path) as reader:
        return list(reader.items())


def test_the_same_seed_gives_byte_identical_labels_telemetry_and_bodies(tmp_path):
    config = TwinConfig(seed=4, duration=2.0, cameras=1, scenario="mixed", width=64, height=36)
    a, b = (
        _read(record(config, tmp_path / "a.mcap").path),
        _read(record(config, tmp_path / "b.mcap").path),
    )
    assert len(a) == len(b)
    for x, y in zip(a, b, strict=True):
        if hasattr(x, "data") and parse_key(x.key).stream is Stream.FRAME:
            fx, fy = decode_frame(x.data), decode_frame(y.data)
            assert (fx.seq, fx.t) == (fy.seq, fy.t)
            for bx, by in zip(fx.bodies, fy.bodies, strict=True):
                assert bx.joints.tobytes() == by.joints.tobytes()
                assert bx.pixels.tobytes() == by.pixels.tobytes()
            # images: equal up to the renderer (docs/twin.md states the measured difference)
            diff = np.abs(decode_rgb(fx.rgb).astype(int) - decode_rgb(fy.rgb).astype(int))
            assert diff.mean() < 1.0
        else:
            assert x == y  # telemetry and calibration bytes, labels


def test_another_seed_is_another_subject_and_other_telemetry(tmp_path):
    a = record(TwinConfig(seed=4, duration=0.5, cameras=0), tmp_path / "a.mcap")
    b = record(TwinConfig(seed=5, duration=0.5, cameras=0), tmp_path / "b.mcap")
    assert (a.subject, b.subject) == ("S00004", "S00005")
    ta = [m.data for m in _read(a.path) if hasattr(m, "data")]
    tb = [m.data for m in _read(b.path) if hasattr(m, "data")]
    assert ta != tb


def test_recorded_times_start_at_the_given_epoch(tmp_path):
    result = record(TwinConfig(seed=1, duration=0.2, cameras=1, width=32, height=18,
                               start=1_700_000_000.0), tmp_path / "r.mcap")  # fmt: skip
    times = [m.t for m in _read(result.path) if hasattr(m, "data")]
    assert min(times) == pytest.approx(1_700_000_000.0)
    assert max(times) <= 1_700_000_000.0 + 0.2 + 1e-6


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"scenario": "ballet"}, "scenario"),
        ({"cameras": -1}, "cameras"),
        ({"cameras": 5}, "cameras"),
        ({"duration": 0}, "duration"),
        ({"width": 8}, "size"),
        ({"script": ("moonwalk",)}, "unknown behaviour"),
    ],
)
def test_bad_arguments_are_refused_before_anything_is_written(tmp_path, change, message):
    out = tmp_path / "r.mcap"
    with pytest.raises(TwinError, match=message):
        record(TwinConfig(**{"seed": 1, "duration": 1.0, **change}), out)
    assert not out.exists()
