"""The recording format: MCAP written and read back by ``edge.twin.recording`` (no mujoco)."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from edge.errors import RecordingError
from edge.twin.recording import Label, RecordingReader, RecordingWriter, WireMessage
from shared.vocab import ContactType, DailyAction, SafetyState
from shared.wire import JointSamples, decode_joints, encode_joints

JOINTS = "hrc/c1/robot/panda/joints"
FRAME = "hrc/c1/camera/cam0/frame"


def _batch(seq: int, t0: float) -> bytes:
    t = t0 + np.arange(10) / 200
    rows = np.arange(70, dtype=np.float32).reshape(10, 7) * (seq + 1)
    return encode_joints(JointSamples(seq, t, rows, -rows, rows / 100, rows / 10))


def test_messages_and_labels_come_back_byte_for_byte_in_the_order_written(tmp_path):
    path = tmp_path / "r.mcap"
    written = []
    with RecordingWriter(path, cell="c1", metadata={"seed": "7"}) as writer:
        for seq in range(5):
            payload = _batch(seq, seq * 0.05)
            t = seq * 0.05 + 9 / 200
            writer.write_wire(JOINTS, t, payload)
            label = Label(JOINTS, seq, t, subject="S00007", action=DailyAction.WAVE.value,
                          action_id=0, contact=ContactType.INCIDENTAL_LINK6,
                          contact_onset=0.01)  # fmt: skip
            writer.write_label(label)
            written += [(JOINTS, payload), label]
    with RecordingReader(path) as reader:
        items = list(reader.items())
        assert reader.info["seed"] == "7"
        assert reader.counts == {JOINTS: 5, "hrc/c1/labels": 5}
    got = [(m.key, m.data) if isinstance(m, WireMessage) else m for m in items]
    assert got == written
    assert decode_joints(items[2].data).seq == 1


def test_a_label_keeps_its_types_through_json():
    label = Label(FRAME, 3, 0.1, "S00001", "part_picking", 2, SafetyState.INTERACTION)
    back = Label.from_json(label.to_json())
    assert back == label and back.safety is SafetyState.INTERACTION
    assert list(json.loads(label.to_json())) == [
        "key", "seq", "t", "subject", "action", "action_id", "safety", "contact",
        "contact_onset", "separation_m", "closest",
    ]  # fmt: skip
    near = Label(FRAME, 4, 0.2, separation_m=0.31, closest=("head", "link5"))
    assert Label.from_json(near.to_json()) == near


def test_a_label_of_a_recording_made_before_separation_was_recorded_still_reads():
    obj = json.loads(Label(FRAME, 0, 0.0, safety=SafetyState.PASSING).to_json())
    del obj["separation_m"], obj["closest"]
    back = Label.from_json(json.dumps(obj).encode())
    assert back.safety is SafetyState.PASSING and back.separation_m is None and back.closest is None


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"action": "dancing"}, "label action"),
        ({"safety": "asleep"}, "asleep"),
        ({"seq": True}, "label seq"),
        ({"extra": 1}, "expected the fields"),
        ({"separation_m": -0.1}, "separation_m"),
        ({"closest": ["head"]}, "closest"),
    ],
)
def test_a_malformed_label_is_refused_saying_what_is_wrong(change, message):
    obj = json.loads(Label(FRAME, 0, 0.0).to_json())
    obj.update(change)
    with pytest.raises(ValueError, match=message):
        Label.from_json(json.dumps(obj).encode())


def test_the_writer_refuses_time_going_backwards_and_keys_that_are_not_wire_keys(tmp_path):
    with RecordingWriter(tmp_path / "r.mcap", cell="c1", metadata={}) as writer:
        writer.write_wire(JOINTS, 1.0, _batch(0, 0.9))
        with pytest.raises(RecordingError, match="before the previous message"):
            writer.write_wire(JOINTS, 0.5, _batch(1, 0.4))
        with pytest.raises(RecordingError, match="key"):
            writer.write_wire("hrc/c1/labels", 2.0, b"{}")


def test_a_truncated_or_foreign_file_is_refused_naming_it(tmp_path):
    path = tmp_path / "r.mcap"
    with RecordingWriter(path, cell="c1", metadata={}) as writer:
        for seq in range(50):
            writer.write_wire(JOINTS, seq * 0.05, _batch(seq, seq * 0.05 - 0.045 + 1))
    data = path.read_bytes()
    (tmp_path / "cut.mcap").write_bytes(data[: len(data) // 2])
    (tmp_path / "text.mcap").write_text("not mcap")
    for name in ("cut.mcap", "text.mcap", "missing.mcap"):
        with pytest.raises(RecordingError, match=name):
            RecordingReader(tmp_path / name)


def test_an_unwritable_path_is_a_recording_error(tmp_path):
    with pytest.raises(RecordingError, match="cannot write"):
        RecordingWriter(tmp_path / "no" / "such" / "dir" / "r.mcap", cell="c1", metadata={})


def test_reading_recordings_needs_no_simulator():
    code = (
        "import sys, edge.twin.recording, edge.twin.info, edge.sources.mcap_replay\n"
        "assert 'mujoco' not in sys.modules, 'mujoco imported'\n"
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
