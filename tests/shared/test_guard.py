"""The guard message and the robot's GuardClient: deadline, seq, other cell, garbage rules."""

from __future__ import annotations

import ast
import contextlib
import json
import socket
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path

import pytest
import zenoh
from hypothesis import given, settings
from hypothesis import strategies as st

from shared.errors import GuardError
from shared.guard import (
    MAX_GUARD_BYTES,
    Closest,
    GuardClient,
    GuardMessage,
    min_speed,
)
from shared.keys import guard_key
from tests.polling import wait_until

CELL = "cell-1"


class Clock:
    """The robot's monotonic clock, moved by hand."""

    def __init__(self) -> None:
        self.now = 1000.0

    def __call__(self) -> float:
        return self.now


def message(seq: int = 1, **changes) -> GuardMessage:
    base = GuardMessage(
        cell_id=CELL, edge_id="e1", seq=seq, captured_at=1.7e9, sent_at=1.7e9 + 0.01,
        level="caution", speed_scale=0.5, separation_m=0.9, protective_m=0.6,
        closest=Closest("head", "panda_link5"), reason="separation", valid_for_s=0.2,
    )  # fmt: skip
    return replace(base, **changes)


def payload(**changes) -> bytes:
    return message(**changes).encode()


def raw(**changes) -> bytes:
    obj = message().to_dict()
    obj.update(changes)
    return json.dumps(obj).encode()


def offline(clock: Clock, **kwargs) -> GuardClient:
    return GuardClient(None, CELL, clock=clock, **kwargs)


# --- the message --------------------------------------------------------------------------


def test_the_message_round_trips_as_the_documented_json_object() -> None:
    m = message()
    obj = json.loads(m.encode())
    assert list(obj) == [
        "v", "cell_id", "edge_id", "seq", "captured_at", "sent_at", "level", "speed_scale",
        "separation_m", "protective_m", "closest", "reason", "valid_for_s",
    ]  # fmt: skip
    assert obj["closest"] == {"human_part": "head", "robot_link": "panda_link5"}
    assert GuardMessage.decode(m.encode()) == m
    none = message(captured_at=None, separation_m=None, protective_m=None, closest=None,
                   level="danger", speed_scale=0.0, reason="no_robot_calibration")  # fmt: skip
    assert GuardMessage.decode(none.encode()) == none


@pytest.mark.parametrize(
    ("data", "reason"),
    [
        pytest.param(b"\xff\xfe", "undecodable", id="not-utf8"),
        pytest.param(b"{", "undecodable", id="truncated"),
        pytest.param(b"x" * (MAX_GUARD_BYTES + 1), "undecodable", id="too-large"),
        pytest.param(raw(speed_scale=float("nan")), "undecodable", id="nan"),
        pytest.param(b"[1, 2]", "invalid", id="array"),
        pytest.param(raw(extra=1), "invalid", id="unknown-field"),
        pytest.param(raw(v=2), "invalid", id="v2"),
        pytest.param(raw(speed_scale=1.5), "invalid", id="speed-above-1"),
        pytest.param(raw(speed_scale=-0.1), "invalid", id="speed-below-0"),
        pytest.param(raw(speed_scale=True), "invalid", id="bool-speed"),
        pytest.param(raw(level="danger", speed_scale=0.3), "invalid", id="moving-danger"),
        pytest.param(raw(level="fast"), "invalid", id="level"),
        pytest.param(raw(seq=-1), "invalid", id="negative-seq"),
        pytest.param(raw(seq=1.5), "invalid", id="float-seq"),
        pytest.param(raw(valid_for_s=0), "invalid", id="valid-for-0"),
        pytest.param(raw(valid_for_s=60), "invalid", id="valid-for-60"),
        pytest.param(raw(closest={"human_part": "head"}), "invalid", id="closest"),
        pytest.param(raw(cell_id="a/b"), "invalid", id="cell-id"),
        pytest.param(raw(reason="Not A Code"), "invalid", id="reason"),
    ],
)
def test_bad_payloads_are_refused_with_a_reason(data: bytes, reason: str) -> None:
    with pytest.raises(GuardError) as caught:
        GuardMessage.decode(data)
    assert caught.value.reason == reason
    client = offline(Clock())
    assert not client.receive(data)
    assert client.rejected == {reason: 1}


def test_the_encoder_refuses_nan_before_it_reaches_the_wire() -> None:
    with pytest.raises(GuardError, match="finite"):
        message(separation_m=float("nan"))


@settings(max_examples=200, deadline=None)
@given(st.binary(max_size=300))
def test_arbitrary_bytes_raise_only_guard_errors(data: bytes) -> None:
    with contextlib.suppress(GuardError):
        GuardMessage.decode(data)


# --- the client's rules (offline: payloads offered directly, the clock by hand) ---------------


def test_nothing_yet_is_a_stop() -> None:
    command = offline(Clock()).current()
    assert (command.level, command.speed_scale, command.reason) == ("danger", 0.0, "no_guard_yet")
    assert command.stopped and command.local


def test_a_fresh_message_holds_for_its_valid_for_s_on_the_robot_clock() -> None:
    clock = Clock()
    client = offline(clock)
    # the sender's timestamps are far in the past: only the reception time counts
    assert client.receive(payload(sent_at=10.0, captured_at=9.0))
    command = client.current()
    assert (command.level, command.speed_scale, command.seq) == ("caution", 0.5, 1)
    assert command.closest == Closest("head", "panda_link5") and not command.local
    clock.now += 0.19
    assert client.current().speed_scale == 0.5
    clock.now += 0.02
    stale = client.current()
    assert (stale.level, stale.speed_scale, stale.reason) == ("danger", 0.0, "guard_stale")
    assert stale.edge_id == "e1" and stale.age_s == pytest.approx(0.21)


def test_the_client_caps_how_long_a_message_holds() -> None:
    clock = Clock()
    client = offline(clock, max_valid_for_s=0.1)
    client.receive(payload(valid_for_s=2.0))
    clock.now += 0.15
    assert client.current().reason == "guard_stale"


def test_a_clock_that_steps_back_does_not_make_a_message_fresh_forever() -> None:
    clock = Clock()
    client = offline(clock)
    client.receive(payload())
    clock.now -= 10
    assert client.current().reason == "guard_stale"


def test_a_lower_or_equal_seq_never_loosens_the_command() -> None:
    clock = Clock()
    client = offline(clock)
    assert client.receive(payload(seq=5, level="danger", speed_scale=0.0, reason="separation"))
    assert not client.receive(payload(seq=5, level="safe", speed_scale=1.0))
    assert not client.receive(payload(seq=4, level="safe", speed_scale=1.0))
    assert client.current().speed_scale == 0.0
    assert client.rejected == {"old_seq": 2}
    # a replayed old message does not refresh the deadline either
    clock.now += 0.3
    assert not client.receive(payload(seq=3))
    assert client.current().reason == "guard_stale"
    assert client.receive(payload(seq=6, level="safe", speed_scale=1.0))
    assert client.current().speed_scale == 1.0


def test_another_cells_message_or_key_is_refused() -> None:
    client = offline(Clock())
    assert not client.receive(payload(cell_id="cell-2", level="safe", speed_scale=1.0))
    assert not client.receive(payload(level="safe", speed_scale=1.0), "hrc/cell-2/guard")
    assert not client.receive(payload(), "hrc/cell-1/labels")
    assert client.rejected == {"other_cell": 2, "bad_key": 1}
    assert client.current().reason == "no_guard_yet"


def test_garbage_after_a_good_message_changes_nothing() -> None:
    clock = Clock()
    client = offline(clock)
    client.receive(payload(speed_scale=0.4))
    for junk in (b"", b"null", raw(speed_scale=2.0), raw(seq=99, level="x")):
        assert not client.receive(junk)
    assert client.current().speed_scale == 0.4
    assert client.edges() == {"e1": 1}
    clock.now += 0.25
    assert client.current().reason == "guard_stale"


def test_several_edges_the_most_restrictive_fresh_one_decides_and_each_stays_required() -> None:
    clock = Clock()
    client = offline(clock)
    client.receive(payload(edge_id="e1", seq=10, level="safe", speed_scale=1.0, reason="clear"))
    client.receive(payload(edge_id="e2", seq=3, level="caution", speed_scale=0.3))
    command = client.current()
    assert (command.edge_id, command.speed_scale, command.level) == ("e2", 0.3, "caution")
    # seqs are per edge: e2's lower numbers are not compared with e1's
    assert client.receive(payload(edge_id="e2", seq=4, level="caution", speed_scale=0.6))
    assert client.current().speed_scale == 0.6
    # e1 goes silent: its stale entry stops the robot although e2 is fresh
    clock.now += 0.15
    client.receive(payload(edge_id="e2", seq=5, level="safe", speed_scale=1.0))
    clock.now += 0.1
    stopped = client.current()
    assert (stopped.reason, stopped.edge_id, stopped.speed_scale) == ("guard_stale", "e1", 0.0)
    client.forget_edge("e1")
    assert client.current().speed_scale == 1.0


def test_the_level_is_the_most_severe_even_where_another_edge_is_slower() -> None:
    client = offline(Clock())
    client.receive(payload(edge_id="e1", seq=1, level="caution", speed_scale=0.9))
    client.receive(payload(edge_id="e2", seq=1, level="safe", speed_scale=0.5))
    command = client.current()
    assert (command.level, command.speed_scale, command.edge_id) == ("caution", 0.5, "e2")


def test_expected_edges_must_each_be_heard_and_others_are_refused() -> None:
    client = offline(Clock(), edges=["e1", "e2"])
    assert client.current().reason == "no_guard_yet"
    client.receive(payload(edge_id="e1", level="safe", speed_scale=1.0))
    missing = client.current()
    assert (missing.reason, missing.edge_id) == ("no_guard_yet", "e2")
    assert not client.receive(payload(edge_id="e9"))
    assert client.rejected == {"unknown_edge": 1}


def test_min_speed_is_the_smaller_of_the_instruction_and_the_guard() -> None:
    client = offline(Clock())
    assert min_speed(1.0, client.current()) == 0.0
    client.receive(payload(speed_scale=0.4))
    guard = client.current()
    assert min_speed(1.0, guard) == 0.4
    assert min_speed(0.2, guard) == 0.2
    assert min_speed(float("nan"), guard) == 0.0
    assert min_speed(-1.0, guard) == 0.0


# --- over a real zenoh session ---------------------------------------------------------------


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _config(*, listen: str | None = None, connect: str | None = None) -> zenoh.Config:
    config = zenoh.Config()
    config.insert_json5("scouting/multicast/enabled", "false")
    if listen:
        config.insert_json5("listen/endpoints", json.dumps([listen]))
    if connect:
        config.insert_json5("connect/endpoints", json.dumps([connect]))
    return config


@pytest.fixture
def sessions():
    endpoint = f"tcp/127.0.0.1:{_free_port()}"
    publisher_side = zenoh.open(_config(listen=endpoint))
    try:
        yield publisher_side, endpoint
    finally:
        publisher_side.close()


def test_over_zenoh_the_client_follows_the_edge_and_refuses_garbage(sessions) -> None:
    publisher_side, endpoint = sessions
    with GuardClient(_config(connect=endpoint), CELL) as client:
        pub = publisher_side.declare_publisher(guard_key(CELL))
        other = publisher_side.declare_publisher(guard_key("cell-2"))
        wait_until(lambda: pub.matching_status.matching, what="the client's subscriber")
        other.put(payload(cell_id="cell-2", level="safe", speed_scale=1.0))
        pub.put(b"\x00garbage")
        pub.put(payload(seq=7, level="safe", speed_scale=1.0, reason="clear"))
        wait_until(lambda: client.accepted == 1, what="the good message")
        assert client.current().speed_scale == 1.0
        pub.put(payload(seq=6, level="safe", speed_scale=1.0))
        wait_until(lambda: sum(client.rejected.values()) == 2, what="the old seq")
        assert client.rejected == {"undecodable": 1, "old_seq": 1}  # cell-2 is not subscribed
        # silence: a stop within valid_for_s (behaviour, not timing precision)
        wait_until(lambda: client.current().reason == "guard_stale", timeout=5, what="a stop")


def test_a_shared_session_is_left_open_on_close(sessions) -> None:
    _, endpoint = sessions
    session = zenoh.open(_config(connect=endpoint))
    try:
        client = GuardClient(session, CELL, clock=time.monotonic)
        client.close()
        assert not session.is_closed()
    finally:
        session.close()


# --- what a robot program needs --------------------------------------------------------------


def test_the_module_parses_as_python_3_10() -> None:
    source = Path(sys.modules[GuardClient.__module__].__file__).read_text()
    ast.parse(source, feature_version=(3, 10))
    assert "StrEnum" not in source and "datetime" not in source


def test_importing_the_guard_pulls_no_numpy_torch_edge_or_zenoh() -> None:
    code = (
        "import sys, shared.guard\n"
        "bad = sorted(m for m in sys.modules if m.split('.')[0] in "
        "('numpy', 'torch', 'edge', 'cloud', 'zenoh', 'msgpack'))\n"
        "print(bad)\n"
        "sys.exit(1 if bad else 0)\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stdout + done.stderr


def _example():
    import importlib.util

    path = Path(__file__).resolve().parents[2] / "docs" / "examples" / "robot_controller.py"
    spec = importlib.util.spec_from_file_location("robot_controller_example", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_example_loop_moves_at_the_minimum_of_the_cloud_and_the_guard(capsys) -> None:
    from datetime import datetime, timedelta, timezone
    from types import SimpleNamespace

    from shared.messages import Basis, Command, Instruction, Pose2D
    from shared.vocab import CommandKind, Reason, SafetyLevel

    now = datetime.now(timezone.utc)  # noqa: UP017 (this file runs on Python 3.10 too)
    move = Instruction(
        cell_id=CELL, seq=3, issued_at=now, valid_until=now + timedelta(seconds=5),
        safety_level=SafetyLevel.SAFE, plan=None,
        command=Command(kind=CommandKind.MOVE, target=Pose2D(x=1, y=2), speed_scale=0.8),
        basis=Basis(reason=Reason.PLAN),
    )  # fmt: skip

    class Cloud:
        def instructions(self):
            yield move
            time.sleep(10)

        def time_left(self) -> float:
            return 5.0

    example = _example()
    robot = example.PretendRobot()
    clock = Clock()
    guard = offline(clock)
    assert robot.step(move, guard.current()) == "stop: no motion (guard no_guard_yet)"
    guard.receive(payload(speed_scale=0.5))
    assert robot.step(move, guard.current()) == "move at 50% speed (cloud 80%, guard 50%)"
    guard.receive(payload(seq=2, level="safe", speed_scale=1.0))
    assert robot.step(move, guard.current()) == "move at 80% speed (cloud 80%, guard 100%)"
    args = SimpleNamespace(cell=CELL, rate=200.0, count=40)
    assert example.guarded_loop(Cloud(), guard, robot, args) == 0
    out = capsys.readouterr().out
    assert "-> move at 80% speed" in out or "-> stop" in out
