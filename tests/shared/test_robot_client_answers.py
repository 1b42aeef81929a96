"""shared.robot_client against a real loopback HTTP server that answers badly: every answer it
cannot trust ends in a local stop (or the instruction it already had), never an exception,
and never a time left beyond the instruction's own span or the client's ``stale_after``."""

from __future__ import annotations

import math
import socket
import threading
from datetime import datetime, timedelta, timezone
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from urllib.parse import parse_qs, urlsplit

import httpx
import pytest

from shared.messages import Command, Instruction, Pose2D
from shared.robot_client import RobotClient
from shared.vocab import CommandKind, Reason, SafetyLevel

CELL = "cell-1"
_UTC = timezone.utc  # noqa: UP017 (this file runs on Python 3.10 too)

Answer = tuple[int, dict[str, str], bytes]


def instruction(
    seq: int, kind: CommandKind = CommandKind.MOVE, *, span: float = 1.0, cell: str = CELL
) -> Instruction:
    now = datetime.now(_UTC)
    stop = Instruction.stop(
        cell, seq=seq, issued_at=now, valid_until=now + timedelta(seconds=span), reason=Reason.STALE
    )
    if kind is CommandKind.STOP:
        return stop
    command = Command(kind=kind, target=Pose2D(x=1, y=0), speed_scale=1.0)
    if kind is CommandKind.HOLD:
        command = Command(kind=kind, speed_scale=0.0)
    return stop.model_copy(
        update={"command": command, "safety_level": SafetyLevel.SAFE, "plan": None}
    ).model_copy(update={"basis": stop.basis.model_copy(update={"reason": Reason.PLAN})})


def answer(inst: Instruction, valid_for: str | None = "1.000") -> Answer:
    headers = {"Content-Type": "application/json"}
    if valid_for is not None:
        headers["Hrc-Valid-For"] = valid_for
    return 200, headers, inst.model_dump_json().encode()


class Scripted:
    """A real HTTP server on loopback answering each request with the next scripted answer (the
    last one repeats); it records every request's query."""

    def __init__(self, *answers: Answer) -> None:
        self.answers = list(answers)
        self.queries: list[dict[str, str]] = []
        scripted = self

        class Handler(BaseHTTPRequestHandler):
            def do_GET(self) -> None:
                query = parse_qs(urlsplit(self.path).query)
                scripted.queries.append({k: v[-1] for k, v in query.items()})
                n = len(scripted.queries) - 1
                status, headers, body = scripted.answers[min(n, len(scripted.answers) - 1)]
                self.send_response(status)
                for name, value in {**headers, "Content-Length": str(len(body))}.items():
                    self.send_header(name, value)
                self.end_headers()
                self.wfile.write(body)

            def log_message(self, *args: object) -> None:
                pass

        self.httpd = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self.url = f"http://127.0.0.1:{self.httpd.server_address[1]}"
        self._thread = threading.Thread(target=self.httpd.serve_forever, daemon=True)

    def __enter__(self) -> Scripted:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.httpd.shutdown()
        self.httpd.server_close()


def client(url: str, **options: object) -> RobotClient:
    return RobotClient(url, "t", CELL, wait=1.0, retry_interval=0.01, **options)  # type: ignore[arg-type]


def assert_local_stop(robot: RobotClient, got: Instruction, reason: str) -> None:
    assert got.command.kind is CommandKind.STOP and got.command.speed_scale == 0.0
    assert robot.last_was_local and robot.time_left() == 0.0
    assert robot.local_reason == reason
    assert robot.local_stops.get(reason, 0) >= 1


# --- the time to live -------------------------------------------------------------------------


@pytest.mark.parametrize("header", ["inf", "Infinity", "-inf", "nan", "-1", "soon", ""])
def test_a_valid_for_that_is_not_a_finite_non_negative_number_gives_a_local_stop(header):
    with Scripted(answer(instruction(1), valid_for=header)) as cloud, client(cloud.url) as robot:
        got = robot.next()
    assert_local_stop(robot, got, "bad_valid_for")
    assert robot.rejected == {"bad_valid_for": 1}


@pytest.mark.parametrize(
    ("span", "stale_after", "cap"), [(1.0, 2.0, 1.0), (10.0, 2.0, 2.0), (10.0, 0.5, 0.5)]
)
def test_a_huge_valid_for_is_capped_by_the_instructions_span_and_stale_after(
    span, stale_after, cap
):
    mono = 1000.0  # the robot's clock stands still: time_left() is the whole time to live
    with (
        Scripted(answer(instruction(1, span=span), valid_for="1e9")) as cloud,
        client(cloud.url, stale_after=stale_after, monotonic=lambda: mono) as robot,
    ):
        got = robot.next()
    assert got.command.kind is CommandKind.MOVE and not robot.last_was_local
    assert robot.time_left() == pytest.approx(cap)


def test_stale_after_is_the_clouds_default_and_must_be_a_positive_number():
    assert RobotClient("http://cloud", "t", CELL).stale_after == 2.0
    for bad in (0.0, -1.0, math.inf, math.nan):
        with pytest.raises(ValueError, match="stale_after"):
            RobotClient("http://cloud", "t", CELL, stale_after=bad)


# --- seq ----------------------------------------------------------------------------------------


def test_a_lower_seq_move_after_a_stop_is_ignored_and_the_stop_kept():
    stop, old_move = instruction(10, CommandKind.STOP), instruction(5)
    with Scripted(answer(stop), answer(old_move)) as cloud, client(cloud.url) as robot:
        assert robot.next().seq == 10
        left = robot.time_left()
        got = robot.next()
        queries = cloud.queries
    assert got.seq == 10 and got.command.kind is CommandKind.STOP
    assert 0 < robot.time_left() <= left  # the kept stop's own deadline, not renewed
    assert robot.rejected == {"old_seq": 1}
    assert queries[1]["after"] == "10"


def test_a_lagging_replicas_older_move_neither_renews_the_current_one_nor_restarts_motion():
    # Round-robin replicas: one that lags answers a timed-out long-poll with an older move.
    mono = [1000.0]
    with (
        Scripted(answer(instruction(10, span=5), "5.000"), answer(instruction(7, span=5), "5.000"))
        as cloud,
        client(cloud.url, monotonic=lambda: mono[0]) as robot,
    ):  # fmt: skip
        assert robot.next().seq == 10
        mono[0] += 1.0
        kept = robot.next()
        assert kept.seq == 10 and kept.command.kind is CommandKind.MOVE
        assert robot.time_left() == pytest.approx(1.0)  # 2.0 of stale_after, 1.0 gone
        mono[0] += 1.5
        assert_local_stop(robot, robot.next(), "expired")  # its own deadline passed
        after = robot.next()  # the lagging replica answers again: still no motion
        queries = cloud.queries
    assert_local_stop(robot, after, "old_seq")
    assert robot.rejected == {"old_seq": 2}
    assert all(q.get("after") == "10" for q in queries[1:])


def test_a_lower_seq_stop_is_accepted_but_moves_below_the_highest_seq_seen_are_not():
    with (
        Scripted(
            answer(instruction(10)),
            answer(instruction(0, CommandKind.STOP)),  # e.g. a replica that lost the cell
            answer(instruction(8)),
            answer(instruction(9, CommandKind.HOLD)),
        ) as cloud,
        client(cloud.url) as robot,
    ):
        assert robot.next().seq == 10
        stop = robot.next()
        assert stop.seq == 0 and stop.command.kind is CommandKind.STOP
        assert not robot.last_was_local
        later = [robot.next(), robot.next()]
        queries = cloud.queries
    assert all(g.seq == 0 and g.command.kind is CommandKind.STOP for g in later)
    assert robot.rejected == {"old_seq": 2}
    assert [q.get("after") for q in queries] == [None, "10", "10", "10"]


def test_the_same_seq_again_renews_the_instruction():
    mono = [1000.0]
    with (
        Scripted(answer(instruction(3)), answer(instruction(3))) as cloud,
        client(cloud.url, monotonic=lambda: mono[0]) as robot,
    ):
        robot.next()
        mono[0] += 0.5
        got = robot.next()
    assert got.seq == 3 and not robot.last_was_local and robot.rejected == {}
    assert robot.time_left() == pytest.approx(1.0)


# --- whose instruction ------------------------------------------------------------------------


def test_another_cells_instruction_is_refused_with_a_local_stop():
    with (
        Scripted(answer(instruction(1)), answer(instruction(2, cell="cell-2"))) as cloud,
        client(cloud.url) as robot,
    ):
        assert robot.next().command.kind is CommandKind.MOVE
        got = robot.next()
    assert_local_stop(robot, got, "other_cell")
    assert got.cell_id == CELL and got.seq == 1
    assert robot.rejected == {"other_cell": 1}


# --- answers that are not an instruction ------------------------------------------------------

BAD_ANSWERS = {
    "undecodable": (200, {"Content-Encoding": "gzip", "Content-Type": "application/json"}, b"no"),
    "html": (200, {"Content-Type": "text/html"}, b"<html><body>Welcome to nginx</body></html>"),
    "truncated": (200, {"Content-Type": "application/json"}, b'{"cell_id": "cell-1", "se'),
    "schema": (200, {"Content-Type": "application/json"}, b'{"cell_id": "cell-1", "seq": 2}'),
    "server_error": (500, {"Content-Type": "text/plain"}, b"Internal Server Error"),
    "bad_gateway": (502, {"Content-Type": "text/html"}, b"<html>502 Bad Gateway</html>"),
}
REASONS = {"undecodable": "undecodable", "server_error": "http_error", "bad_gateway": "http_error"}


@pytest.mark.parametrize("name", sorted(BAD_ANSWERS))
def test_an_answer_that_is_not_an_instruction_gives_a_local_stop_right_after_a_move(name):
    with (
        Scripted(answer(instruction(1)), BAD_ANSWERS[name], answer(instruction(2))) as cloud,
        client(cloud.url) as robot,
    ):
        assert robot.next().command.kind is CommandKind.MOVE
        got = robot.next()
        reason = REASONS.get(name, "invalid")
        assert_local_stop(robot, got, reason)
        assert got.seq == 1 and robot.rejected == {reason: 1} and robot.last_error
        recovered = robot.next()  # and the next good answer is taken again
    assert recovered.seq == 2 and not robot.last_was_local and robot.local_reason is None


def test_an_unreachable_cloud_records_why_it_stopped():
    sock = socket.create_server(("127.0.0.1", 0))
    port = sock.getsockname()[1]
    sock.close()  # nothing listens there now
    with client(f"http://127.0.0.1:{port}") as robot:
        got = robot.next()
    assert_local_stop(robot, got, "unreachable")
    assert "Connect" in (robot.last_error or "")


def test_any_other_error_under_the_request_gives_a_local_stop():
    def broken(request: httpx.Request) -> httpx.Response:
        raise RuntimeError("a bug below the client")

    with RobotClient("http://cloud", "t", CELL, transport=httpx.MockTransport(broken)) as robot:
        got = robot.next()
    assert_local_stop(robot, got, "error")
    assert "a bug below the client" in (robot.last_error or "")
