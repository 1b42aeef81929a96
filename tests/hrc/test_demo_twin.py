"""The demo's twin cell: its recording's arguments, the render fallback, the replay clock and
the truth read back from a real (small) recording's labels."""

from __future__ import annotations

import json
import sys
from datetime import UTC, datetime, timedelta

import pytest

import edge.twin  # noqa: F401  (headless GL before mujoco)
from edge.twin.recording import RecordingReader
from edge.twin.run import TwinConfig, record
from hrc.demo_twin import (
    CONTACT_WINDOW_S,
    DEMO_SCRIPT,
    DEMO_TWIN,
    Agreement,
    DemoTwin,
    ReplayClock,
    Truth,
    TruthNow,
    ensure_recording,
)
from shared.messages import Basis, Command, Instruction
from shared.vocab import CommandKind, ContactType, Reason, RobotPlan, SafetyLevel


def test_the_demo_script_changes_the_plan_and_has_a_push_and_a_hit():
    assert {"robot_guiding", "robot_leaving", "push5", "hit6"} <= set(DEMO_SCRIPT)
    assert DEMO_TWIN.seed >= 90000  # a held-out operator, never trained on
    args = DEMO_TWIN.argv(tmp := DEMO_TWIN.file_name())
    assert args[:2] == ["twin", "record"] and args[-1] == tmp and "--no-depth" in args
    # Another script is another file, so a changed demo renders again.
    assert DemoTwin(script=("part_picking",)).file_name() != DEMO_TWIN.file_name()


def test_a_render_that_fails_returns_why_and_leaves_no_file(tmp_path, capsys):
    path, why = ensure_recording(tmp_path, "false", out=None)  # `false -m hrc ...`: exits 1
    assert path is None and why
    assert "rendering the demo's twin recording" in capsys.readouterr().out
    assert list((tmp_path / "twin").iterdir()) == []  # no partial file left to replay


def test_without_opengl_the_real_render_fails_and_says_why(tmp_path, monkeypatch):
    # MuJoCo refuses an unknown GL backend as it would a missing one: the demo then falls
    # back to the synthetic cell (tests/integration/test_demo.py runs the other paths).
    monkeypatch.setenv("MUJOCO_GL", "none-such")
    path, why = ensure_recording(tmp_path, sys.executable, out=None)
    assert path is None and "MUJOCO_GL" in why


def test_a_rendered_recording_is_reused(tmp_path):
    cached = tmp_path / "twin" / DEMO_TWIN.file_name()
    cached.parent.mkdir()
    cached.write_bytes(b"")
    assert ensure_recording(tmp_path, "false", out=None) == (cached, None)  # no render


def test_the_replay_clock_wraps_at_the_period():
    clock = ReplayClock(t0=1000.0, period=60.0)
    assert clock.position(1012.5) == pytest.approx(12.5)
    assert clock.position(1000.0 + 2 * 60 + 3) == pytest.approx(3.0)


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    """12 s, one tiny camera at 10 fps: a production action, a gesture, a push."""
    path = tmp_path_factory.mktemp("demo-twin") / "r.mcap"
    config = TwinConfig(seed=90102, duration=14.0, cameras=1, fps=10.0, width=96, height=54,
                        depth=False, scenario="production",
                        script=("part_picking", "robot_guiding", "push5"))  # fmt: skip
    record(config, path)
    return path


def test_the_truth_is_the_recordings_labels_at_the_replayed_time(recording):
    truth = Truth(recording)
    with RecordingReader(recording) as reader:
        start = reader.start_ns / 1e9
        frames = [lab for lab in reader.labels() if lab.key.endswith("/frame")]
        events = json.loads(reader.metadata["hrc.twin.contacts"]["events"])
    assert truth.cell == "cell-1" and truth.subject == "S90102"
    assert list(truth.tracks) == ["cam0"]
    for lab in frames[::7]:
        now = truth.at(lab.t - start)
        assert now.action == lab.action
        assert now.safety == {"cam0": lab.safety.value if lab.safety else None}
    # The plan perfect predictions give: part_picking (A1) then robot_guiding (A3) -> RP2.
    guiding = [lab.t - start for lab in frames if lab.action == "robot_guiding"]
    assert guiding, "the script's gesture is in the recording"
    assert truth.at(guiding[len(guiding) // 2]).plan is RobotPlan.RP2
    assert truth.at(0.0).plan is None  # no gesture yet: no plan
    # Contacts: shown while they last and for the contact model's window after.
    for event in events:
        onset, end = event["onset"] - start, event["end"] - start
        assert truth.at((onset + end) / 2).contact is ContactType(event["contact"])
        after = truth.at(end + CONTACT_WINDOW_S / 2)
        assert after.contact is ContactType(event["contact"])
        assert after.contact_ago == pytest.approx(CONTACT_WINDOW_S / 2)
        assert "s ago)" in after.text()
    first = min((e["onset"] - start for e in events), default=None)
    if first is not None:
        assert truth.at(first - 0.1).contact is ContactType.NO_CONTACT
    text = truth.at(guiding[0]).text()
    assert text.startswith("truth t=") and " action=robot_guiding " in text


def _instruction(level, plan, contact) -> Instruction:
    now = datetime(2026, 1, 1, tzinfo=UTC)
    return Instruction(
        cell_id="cell-1", seq=1, issued_at=now, valid_until=now + timedelta(seconds=2),
        safety_level=level, plan=plan, command=Command(kind=CommandKind.STOP, speed_scale=0.0),
        basis=Basis(reason=Reason.DANGER, contact=contact, prediction_ids=["p"]),
    )  # fmt: skip


def test_the_agreement_counts_plans_contacts_and_levels_against_the_truth():
    def truth(plan, contact):
        return TruthNow(1.0, None, plan, {}, contact, None)

    tally = Agreement()
    hit = ContactType.INCIDENTAL_LINK5
    tally.add(_instruction(SafetyLevel.DANGER, RobotPlan.RP2, hit), truth(RobotPlan.RP2, hit))
    tally.add(_instruction(SafetyLevel.SAFE, RobotPlan.RP1, ContactType.NO_CONTACT),
              truth(RobotPlan.RP3, ContactType.NO_CONTACT))  # fmt: skip
    tally.add(_instruction(SafetyLevel.CAUTION, None, None), truth(None, ContactType.NO_CONTACT))
    assert (tally.instructions, tally.plan_agreed) == (3, 2)  # no plan = no plan agrees
    assert tally.truth_plans == {"RP2": 1, "RP3": 1, "none": 1}
    assert (tally.in_contact, tally.predicted_in, tally.raised_in) == (1, 1, 1)
    # unknown contact (None) is not a predicted contact; its caution still counts as raised
    assert (tally.out_contact, tally.predicted_out, tally.raised_out) == (2, 0, 1)
    assert "plan agreed in 2 (67 %; truth: RP2 1, RP3 1, none 1)" in tally.text()
