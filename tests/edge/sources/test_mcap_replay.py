"""``RecordingReplay``: a twin recording published on a real zenoh session, message for
message, with times shifted to the replay clock and the labels left out."""

from __future__ import annotations

import math

import numpy as np
import pytest

import edge.twin  # noqa: F401  (headless GL before mujoco)
from edge.errors import SourceError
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


def test_the_recording_carries_the_robots_true_base_pose_every_second(recording):
    from edge.twin.scene import ROBOT_BASE, ROBOT_YAW, world_from_robot_base
    from shared.wire import decode_robot_calibration

    with RecordingReader(recording) as reader:
        messages = list(reader.messages())
    robot = [m for m in messages if m.key == "hrc/cell-1/robot/panda/calibration"]
    # at the start and every second after (a 1 s recording: its last batch at 1.0 s)
    assert [m.log_time_ns for m in robot] == [0, 1_000_000_000]
    calibration = decode_robot_calibration(robot[0].data)
    assert (calibration.robot_id, calibration.model) == ("panda", "panda")
    m = calibration.world_from_robot_base_array()
    np.testing.assert_allclose(m, np.array(world_from_robot_base()))
    np.testing.assert_allclose(m[:3, 3], ROBOT_BASE)
    # the base's x axis points along the yaw (world -y for the twin's cell)
    np.testing.assert_allclose(m[:3, 0], [math.cos(ROBOT_YAW), math.sin(ROBOT_YAW), 0], atol=1e-12)
    # and the replay hands it on decoded, at its place in the log
    scheduled = [s for s in RecordingReplay(recording).schedule() if s.key == robot[0].key]
    assert [s.message for s in scheduled] == [calibration, calibration]


def test_a_robot_calibration_file_is_a_periodic_source(tmp_path):
    import json

    from edge.sources.robot_calibration import RobotCalibrationSource
    from shared.calibration import IDENTITY_4X4

    path = tmp_path / "panda.json"
    path.write_text(json.dumps({"robot_id": "arm1", "model": "panda", "calibration_id": "b1",
                                "world_from_robot_base": IDENTITY_4X4}))  # fmt: skip
    source = RobotCalibrationSource(path, cell="c1", every_s=0.5, times=3)
    assert source.keys() == ["hrc/c1/robot/arm1/calibration"]
    assert [s.at for s in source.schedule()] == [0.0, 0.5, 1.0]
    with pytest.raises(SourceError, match="robot_id is 'arm1'"):
        RobotCalibrationSource(path, cell="c1", robot="arm2")
    (tmp_path / "bad.json").write_text("{}")
    with pytest.raises(SourceError, match=r"bad\.json"):
        RobotCalibrationSource(tmp_path / "bad.json", cell="c1")
