"""``RecordingReplay``: a twin recording published on a real zenoh session, message for
message, with times shifted to the replay clock and the labels left out."""

from __future__ import annotations

import math

import numpy as np
import pytest

import edge.twin  # noqa: F401  (headless GL before mujoco)
from edge.sources.errors import SourceError
from edge.sources.mcap_replay import RecordingReplay
from edge.sources.publish import publish
from edge.twin.recording import RecordingReader
from edge.twin.run import TwinConfig, record
from shared.wire import decode_frame, decode_joints, encode_frame

T0 = 1_700_000_000.0


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    path = tmp_path_factory.mktemp("replay") / "r.mcap"
    record(TwinConfig(seed=6, duration=1.0, cameras=1, width=32, height=18), path)
    return path


def test_the_replay_publishes_every_wire_message_in_order_shifted_to_its_clock(
    recording, source_session, collect
):
    collector = collect("hrc/cell-1/**")
    with RecordingReader(recording) as reader:
        recorded = list(reader.messages())
    stats = publish(source_session, RecordingReplay(recording), realtime=False,
                    wait_subscribers_s=20, t0=T0, block_frames=True,
                    calibration_every_s=math.inf)  # fmt: skip
    assert stats.subscribers_matched
    collector.wait_for_count(len(recorded))
    received = collector.samples()
    # zenoh keeps each key's order (priorities may interleave keys differently)
    by_key = sorted(received, key=lambda kp: kp[0])
    assert [k for k, _ in by_key] == sorted(m.key for m in recorded)  # no labels published
    in_order = sorted(recorded, key=lambda m: m.key)  # a stable sort keeps the log order
    for (key, payload), m in zip(by_key, in_order, strict=True):
        if key.endswith("/frame"):
            frame, original = decode_frame(payload), decode_frame(m.data)
            assert frame.t == pytest.approx(original.t + T0)
            # apart from the time, the very same message
            assert encode_frame(frame) == encode_frame(
                type(original)(**{**original.__dict__, "t": frame.t})
            )
        elif key.endswith("/joints"):
            batch, original = decode_joints(payload), decode_joints(m.data)
            np.testing.assert_allclose(batch.t, original.t + T0)
            assert batch.seq == original.seq
            np.testing.assert_array_equal(batch.tau_ext, original.tau_ext)
        else:
            assert payload == m.data  # calibrations: byte for byte


def test_a_file_that_is_not_a_recording_is_a_source_error(tmp_path):
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(b"\x89MCAP0\r\n garbage")
    with pytest.raises(SourceError, match=r"bad\.mcap"):
        RecordingReplay(bad)
