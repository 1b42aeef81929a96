"""shared.robot_client against a real server: long-poll, and failing safe to a local stop."""

from __future__ import annotations

import os
import subprocess
import sys
import threading
import time
from datetime import UTC, datetime, timedelta
from pathlib import Path

import httpx
import pytest

from cloud.serve import bind
from shared.errors import RobotClientError
from shared.messages import Command, Pose2D
from shared.robot_client import RobotClient, local_stop
from shared.vocab import CommandKind, Reason
from tests.cloud.api.test_instructions import _waiters
from tests.cloud.conftest import EDGE, ROBOT_1, post, prediction
from tests.polling import wait_until

REPO = Path(__file__).resolve().parents[2]


def _plan(edge, cell="cell-1"):
    return post(
        edge,
        prediction(cell, action="part_picking", safety="passing"),
        prediction(cell, action="robot_leaving", safety="passing"),
    ).json()["instructions"][0]


def test_next_returns_each_newer_instruction_as_it_is_issued(make_server):
    live = make_server()
    with live.client(EDGE) as edge, RobotClient(live.url, ROBOT_1, "cell-1", wait=10) as robot:
        first = _plan(edge)
        got = robot.next()
        assert got.seq == first["seq"] and got.command.kind is CommandKind.MOVE
        assert not robot.last_was_local
        t = threading.Thread(
            target=lambda: (
                wait_until(lambda: _waiters(live) >= 1),
                post(edge, prediction("cell-1", safety="dangerous_observation")),
            )
        )
        t.start()
        nxt = robot.next()  # blocks in the long-poll until the post above
        t.join(10)
    assert nxt.seq == first["seq"] + 1
    assert nxt.command.kind is CommandKind.STOP and nxt.basis.reason is Reason.DANGER


def test_a_cell_going_stale_stops_the_robot_and_the_clouds_stop_follows(make_server):
    live = make_server(stale_after=1.0)
    with live.client(EDGE) as edge, RobotClient(live.url, ROBOT_1, "cell-1", wait=1) as robot:
        plan = _plan(edge)
        assert robot.next().command.kind is CommandKind.MOVE
        # The client never waits past valid_until: at that moment it stops on its own (or
        # already has the cloud's stale stop); the cloud's stop follows, renewed while the
        # cell stays stale, so from then on the client keeps the cloud's stop, not its own.
        got = []
        for _ in range(3):
            inst = robot.next()
            got.append((inst.command.kind, inst.basis.reason, robot.last_was_local, inst.seq))
    assert all(kind is CommandKind.STOP for kind, *_ in got)
    assert got[-1][1:3] == (Reason.STALE, False) and got[-1][3] > plan["seq"] + 1


def test_an_instruction_that_expired_while_the_caller_was_busy_gives_a_local_stop(make_server):
    live = make_server()
    mono = [time.monotonic()]
    with (
        live.client(EDGE) as edge,
        RobotClient(live.url, ROBOT_1, "cell-1", monotonic=lambda: mono[0]) as robot,
    ):
        _plan(edge)
        assert robot.next().command.kind is CommandKind.MOVE
        assert robot.time_left() > 0
        mono[0] += 60  # the robot's own clock: a minute passed in the caller's loop
        assert robot.time_left() == 0
        inst = robot.next()
    assert robot.last_was_local and inst.command.kind is CommandKind.STOP
    assert inst.basis.reason is Reason.STALE


def test_the_cloud_says_how_long_an_answer_stays_valid(make_server):
    live = make_server(stale_after=5.0)
    with live.client(EDGE) as edge, live.client(ROBOT_1) as robot:
        _plan(edge)
        r = robot.get("/v1/cells/cell-1/instruction")
    assert 0 < float(r.headers["hrc-valid-for"]) <= 5.0


class Hanging:
    """A cloud that answers once with an instruction valid for ``ttl`` seconds, then accepts
    every request and never answers (until ``release`` is set)."""

    def __init__(self, ttl: float) -> None:
        self.ttl = ttl
        self.release = threading.Event()
        self.calls = 0

    def __call__(self, request: httpx.Request) -> httpx.Response:
        self.calls += 1
        if self.calls > 1:
            self.release.wait(30)
        now = datetime.now(UTC)
        move = Command(kind=CommandKind.MOVE, target=Pose2D(x=1, y=0), speed_scale=1.0)
        until = now + timedelta(seconds=self.ttl)
        body = local_stop("cell-1", self.calls, now).model_copy(
            update={"valid_until": until, "command": move}
        )
        return httpx.Response(
            200, content=body.model_dump_json(), headers={"Hrc-Valid-For": str(self.ttl)}
        )


@pytest.mark.parametrize("wall_clock_error", [timedelta(0), timedelta(hours=-1)])
def test_a_cloud_that_accepts_and_never_answers_cannot_hold_the_robot_past_the_deadline(
    wall_clock_error,
):
    # The probe: a server that accepts and never answers held next() for 12 s, 11 s after the
    # instruction expired. The deadline is the robot's own monotonic clock from the time to
    # live at receipt, so a robot whose wall clock is an hour behind stops in time as well.
    cloud = Hanging(ttl=0.5)
    robot = RobotClient(
        "http://cloud", "t", "cell-1", wait=10, transport=httpx.MockTransport(cloud),
        clock=lambda: datetime.now(UTC) + wall_clock_error,
    )  # fmt: skip
    try:
        assert robot.next().command.kind is CommandKind.MOVE
        inst = robot.next()  # the cloud never answers this one
        still_hanging = not cloud.release.is_set()
    finally:
        cloud.release.set()
        robot.close()
    assert still_hanging  # next() came back on its own deadline, not the server's
    assert robot.last_was_local and inst.command.kind is CommandKind.STOP


def test_an_unreachable_cloud_gives_a_local_stop_not_an_exception():
    sock = bind("127.0.0.1", 0)
    port = sock.getsockname()[1]
    sock.close()  # nothing listens there now
    with RobotClient(f"http://127.0.0.1:{port}", "t", "cell-1", retry_interval=0.01) as robot:
        for _ in range(2):
            inst = robot.next()
            assert robot.last_was_local
            assert inst.command.kind is CommandKind.STOP and inst.command.speed_scale == 0.0


def test_a_server_error_gives_a_local_stop():
    transport = httpx.MockTransport(lambda request: httpx.Response(503, json={"detail": "busy"}))
    with RobotClient("http://cloud", "t", "cell-1", transport=transport) as robot:
        assert robot.next().command.kind is CommandKind.STOP
        assert robot.last_was_local


def test_a_refused_token_raises(server):
    with RobotClient(server.url, ROBOT_1, "cell-2") as robot, pytest.raises(RobotClientError):
        robot.next()


def test_the_docs_example_runs_against_a_real_server(make_server):
    live = make_server()
    with live.client(EDGE) as edge:
        _plan(edge)
        env = {**os.environ, "PYTHONPATH": str(REPO), "HRC_ROBOT_TOKEN": ROBOT_1}
        proc = subprocess.Popen(
            [sys.executable, str(REPO / "docs/examples/robot_controller.py"),
             "--url", live.url, "--cell", "cell-1", "--count", "2", "--wait", "10"],
            env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        )  # fmt: skip
        first = proc.stdout.readline()
        post(edge, prediction("cell-1", safety="dangerous_observation"))
        out, err = proc.communicate(timeout=30)
    assert proc.returncode == 0, err
    lines = [first.strip(), *out.strip().splitlines()]
    assert "cloud level=safe reason=plan -> move to (0.00, 0.00, 0.00) at 100% speed" in lines[0]
    assert "cloud level=danger reason=danger -> stop: no motion" in lines[1]
