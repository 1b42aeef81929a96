"""Reading instructions: no_data, camera fusion via the API, staleness on time, long-poll, SSE."""

from __future__ import annotations

import json
import threading
import time
from datetime import datetime

import httpx

from tests.cloud.conftest import ADMIN, EDGE, ROBOT_1, auth, new_cell, post, prediction
from tests.polling import wait_until


def test_a_cell_that_never_reported_reads_as_a_no_data_stop_with_seq_0(server):
    with server.client() as c:
        r = c.get(f"/v1/cells/{new_cell()}/instruction")
    assert r.status_code == 200
    inst = r.json()
    assert inst["seq"] == 0
    assert inst["command"] == {"kind": "stop", "target": None, "speed_scale": 0.0,
                               "follow_distance": None}  # fmt: skip
    assert inst["basis"]["reason"] == "no_data"
    assert inst["safety_level"] == "danger"


def test_second_camera_takes_over_when_the_first_fails(server):
    cell = new_cell()
    with server.client(EDGE) as c:
        r = post(
            c,
            prediction(cell, "cam-1", safety="fail"),
            prediction(cell, "cam-2", safety="passing"),
        )
    inst = r.json()["instructions"][0]
    assert inst["basis"]["safety_state"] == "passing"
    assert inst["safety_level"] == "safe"
    assert set(inst["basis"]["cameras"]) == {"cam-1", "cam-2"}
    assert inst["basis"]["cameras"]["cam-1"]["state"] == "fail"


def test_most_dangerous_fresh_camera_counts(server):
    cell = new_cell()
    with server.client(EDGE) as c:
        r = post(
            c,
            prediction(cell, "cam-1", safety="passing"),
            prediction(cell, "cam-2", safety="dangerous_observation"),
        )
    inst = r.json()["instructions"][0]
    assert inst["basis"]["safety_state"] == "dangerous_observation"
    assert inst["command"]["kind"] == "stop" and inst["basis"]["reason"] == "danger"


def test_seq_increases_on_every_change_and_valid_until_follows_the_last_prediction(server):
    cell = new_cell()
    with server.client(EDGE) as c:
        seqs, untils = [], []
        for _ in range(3):
            inst = post(c, prediction(cell, safety="passing")).json()["instructions"][0]
            seqs.append(inst["seq"])
            untils.append(datetime.fromisoformat(inst["valid_until"]))
    assert seqs == [1, 2, 3]
    assert untils == sorted(untils) and len(set(untils)) == 3


def test_staleness_is_pushed_to_a_waiting_long_poll_without_any_new_input(make_server):
    live = make_server(stale_after=0.4)
    with live.client(EDGE) as edge, live.client(ROBOT_1) as robot:
        first = post(edge, prediction("cell-1", action="part_picking", safety="passing"))
        seq = first.json()["instructions"][0]["seq"]
        # the long-poll waits up to 10 s, but the stale stop wakes it at ~0.4 s
        r = robot.get("/v1/cells/cell-1/instruction", params={"after": seq, "wait": 10})
    inst = r.json()
    assert inst["seq"] == seq + 1
    assert inst["basis"]["reason"] == "stale"
    assert inst["command"]["kind"] == "stop"
    issued = datetime.fromisoformat(inst["issued_at"])
    basis_until = datetime.fromisoformat(first.json()["instructions"][0]["valid_until"])
    assert issued >= basis_until  # not before the deadline


def test_a_plain_read_after_the_deadline_is_a_stale_stop(make_server):
    live = make_server(stale_after=0.3)
    cell = new_cell()
    with live.client(EDGE) as edge, live.client() as c:
        post(edge, prediction(cell, safety="passing"))
        inst = wait_until(
            lambda: (
                (i := c.get(f"/v1/cells/{cell}/instruction").json())["basis"]["reason"] == "stale"
                and i
            )
        )
    assert inst["command"]["kind"] == "stop"
    assert inst["seq"] == 2


def test_long_poll_answers_when_a_newer_instruction_arrives(server):
    cell = new_cell()
    with server.client(EDGE) as edge:
        seq = post(edge, prediction(cell, safety="passing")).json()["instructions"][0]["seq"]
        result = {}

        def waiter():
            with httpx.Client(base_url=server.url, headers=auth(ADMIN), timeout=20) as c:
                result["r"] = c.get(
                    f"/v1/cells/{cell}/instruction", params={"after": seq, "wait": 15}
                ).json()

        t = threading.Thread(target=waiter)
        t.start()
        wait_until(lambda: _waiters(server) >= 1)
        post(edge, prediction(cell, safety="observation"))
        t.join(10)
    assert result["r"]["seq"] == seq + 1
    assert result["r"]["basis"]["safety_state"] == "observation"


def _waiters(server) -> float:
    with server.client() as c:
        for line in c.get("/metrics").text.splitlines():
            if line.startswith("hrc_cloud_instruction_waiters "):
                return float(line.split()[1])
    return 0.0


def test_long_poll_with_nothing_new_returns_the_current_one_at_the_timeout(server):
    cell = new_cell()
    with server.client(EDGE) as edge, server.client() as c:
        seq = post(edge, prediction(cell, safety="passing")).json()["instructions"][0]["seq"]
        started = time.monotonic()
        r = c.get(f"/v1/cells/{cell}/instruction", params={"after": seq, "wait": 0.3})
        elapsed = time.monotonic() - started
    assert r.json()["seq"] == seq
    assert elapsed >= 0.29  # it waited for the timeout, it did not answer at once


def test_long_poll_refuses_a_wait_over_30_seconds(server):
    with server.client() as c:
        r = c.get("/v1/cells/cell-1/instruction", params={"after": 0, "wait": 31})
    assert r.status_code == 422
    assert r.json()["detail"][0]["loc"] == ["query", "wait"]


def _read_events(url: str, token: str, n: int, headers=None, params=None) -> list[dict]:
    events, current = [], {}
    headers = {**auth(token), **(headers or {})}
    with (
        httpx.Client(base_url=url, headers=headers, timeout=20) as c,
        c.stream("GET", "/v1/cells/cell-1/instructions/stream", params=params) as r,
    ):
        assert r.status_code == 200
        assert r.headers["content-type"].startswith("text/event-stream")
        for line in r.iter_lines():
            if not line:
                if current:
                    events.append(current)
                    current = {}
                if len(events) >= n:
                    break
                continue
            if line.startswith(":"):
                continue
            key, _, value = line.partition(":")
            current[key] = value.lstrip(" ")
    return events


def test_sse_stream_sends_the_current_then_every_newer_instruction(make_server):
    live = make_server()
    got: list[dict] = []
    with live.client(EDGE) as edge:
        seq = post(edge, prediction("cell-1", safety="passing")).json()["instructions"][0]["seq"]
        t = threading.Thread(target=lambda: got.extend(_read_events(live.url, ROBOT_1, 3)))
        t.start()
        wait_until(lambda: _waiters(live) >= 1)
        post(edge, prediction("cell-1", safety="observation"))
        wait_until(lambda: _waiters(live) >= 1)
        post(edge, prediction("cell-1", safety="interaction"))
        t.join(10)
    assert [e["event"] for e in got] == ["instruction"] * 3
    assert [int(e["id"]) for e in got] == [seq, seq + 1, seq + 2]
    states = [json.loads(e["data"])["basis"]["safety_state"] for e in got]
    assert states == ["passing", "observation", "interaction"]


def test_sse_stream_resumes_after_last_event_id(make_server):
    live = make_server()
    with live.client(EDGE) as edge:
        for s in ("passing", "observation"):
            post(edge, prediction("cell-1", safety=s))
        got: list[dict] = []
        t = threading.Thread(
            target=lambda: got.extend(
                _read_events(live.url, ROBOT_1, 1, headers={"Last-Event-ID": "2"})
            )
        )
        t.start()
        wait_until(lambda: _waiters(live) >= 1)  # seq 2 is not resent: it waits
        post(edge, prediction("cell-1", safety="interaction"))
        t.join(10)
    assert [int(e["id"]) for e in got] == [3]


def test_sse_stream_pushes_the_stale_stop(make_server):
    live = make_server(stale_after=0.4, stream_max_seconds=20)
    got: list[dict] = []
    reader = threading.Thread(target=lambda: got.extend(_read_events(live.url, ROBOT_1, 3)))
    reader.start()
    wait_until(lambda: _waiters(live) >= 1)  # the stream is open (it sent no_data first)
    with live.client(EDGE) as edge:
        post(edge, prediction("cell-1", safety="passing"))
    reader.join(20)
    reasons = [json.loads(e["data"])["basis"]["reason"] for e in got]
    assert reasons == ["no_data", "no_plan", "stale"]


def test_an_sse_stream_ends_after_its_maximum_duration(make_server):
    live = make_server(stream_max_seconds=0.3)
    with httpx.Client(base_url=live.url, headers=auth(ROBOT_1), timeout=10) as c:
        r = c.get("/v1/cells/cell-1/instructions/stream")  # returns only when the stream ends
    assert r.status_code == 200
    assert r.text.count("event: instruction") == 1  # the current (no_data) instruction


def test_shutdown_answers_waiting_long_polls_instead_of_waiting_for_them(make_server):
    live = make_server()
    result = {}

    def waiter():
        with httpx.Client(base_url=live.url, headers=auth(ROBOT_1), timeout=30) as c:
            result["r"] = c.get("/v1/cells/cell-1/instruction", params={"after": 0, "wait": 30})

    t = threading.Thread(target=waiter)
    t.start()
    wait_until(lambda: _waiters(live) >= 1)
    live.stop()  # joins the server thread (15 s at most)
    t.join(5)
    assert not live.thread.is_alive()
    assert result["r"].status_code == 200
    assert result["r"].json()["seq"] == 0


def _metric(live, name: str) -> float:
    with live.client() as c:
        for line in c.get("/metrics").text.splitlines():
            if line.startswith(name + " "):
                return float(line.split()[1])
    return 0.0


def test_long_polls_and_streams_beyond_the_concurrency_limit_get_503(make_server):
    live = make_server(max_waiters=2)
    done = []

    def wait_long():
        with httpx.Client(base_url=live.url, headers=auth(ROBOT_1), timeout=30) as c:
            done.append(c.get("/v1/cells/cell-1/instruction", params={"after": 0, "wait": 5}))

    threads = [threading.Thread(target=wait_long) for _ in range(2)]
    for t in threads:
        t.start()
    wait_until(lambda: _waiters(live) >= 2)
    with live.client(ROBOT_1) as c:
        r = c.get("/v1/cells/cell-1/instruction", params={"after": 0, "wait": 5})
        assert r.status_code == 503 and r.headers["retry-after"] == "1"
        assert c.get("/v1/cells/cell-1/instructions/stream").status_code == 503
        assert c.get("/v1/cells/cell-1/instruction").status_code == 200  # a plain read is fine
    for t in threads:
        t.join(15)
    assert [r.status_code for r in done] == [200, 200]


def test_a_stream_whose_client_stops_reading_is_dropped_at_the_write_deadline(make_server):
    import socket
    from urllib.parse import urlsplit

    live = make_server(write_timeout=0.5)
    # 1000 cameras make every instruction about 250 kB, so a reader that stops reading
    # fills the socket buffers within a few instructions.
    cams = [f"camera-{i:04d}-" + "x" * 50 for i in range(1000)]
    with live.client(EDGE) as edge:
        post(edge, *[prediction("cell-1", cam, safety="passing", id=f"{cam}-{'y' * 60}")
                     for cam in cams])  # fmt: skip
        host, port = urlsplit(live.url).hostname, urlsplit(live.url).port
        sock = socket.socket()
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
        sock.connect((host, port))
        sock.sendall(
            f"GET /v1/cells/cell-1/instructions/stream HTTP/1.1\r\nHost: {host}\r\n"
            f"Authorization: Bearer {ROBOT_1}\r\n\r\n".encode()
        )  # and never reads
        try:
            wait_until(lambda: _waiters(live) >= 1)
            for _ in range(60):
                post(edge, prediction("cell-1", cams[0], safety="passing"))
                if _metric(live, "hrc_cloud_write_timeouts_total") >= 1:
                    break
            wait_until(lambda: _metric(live, "hrc_cloud_write_timeouts_total") >= 1,
                       what="the stalled stream dropped")  # fmt: skip
            wait_until(lambda: _waiters(live) == 0, what="its slot freed")
        finally:
            sock.close()


def test_a_backward_step_of_the_servers_wall_clock_stretches_no_instruction(
    make_server, monkeypatch
):
    live = make_server(stale_after=1.0)
    cell = new_cell()
    with live.client(EDGE) as edge, live.client() as c:
        first = post(edge, prediction(cell, safety="passing")).json()["instructions"][0]
        real = time.time
        monkeypatch.setattr(time, "time", lambda: real() - 10.0)  # the wall clock steps back
        r = c.get(f"/v1/cells/{cell}/instruction")
        assert r.json()["seq"] == first["seq"]
        assert 0 < float(r.headers["Hrc-Valid-For"]) <= 1.0
        # the stale stop comes at the perception's deadline, not 10 s after it
        r = c.get(f"/v1/cells/{cell}/instruction", params={"after": first["seq"], "wait": 3})
    assert r.json()["basis"]["reason"] == "stale"
    assert 0 < float(r.headers["Hrc-Valid-For"]) <= 1.0


def test_a_stale_cell_keeps_serving_a_stop_with_a_positive_validity(make_server):
    stale_after = 0.6
    live = make_server(stale_after=stale_after)
    with live.client(EDGE) as edge, live.client(ROBOT_1) as robot:
        seq = post(edge, prediction("cell-1", safety="passing")).json()["instructions"][0]["seq"]
        r = robot.get("/v1/cells/cell-1/instruction", params={"after": seq, "wait": 5})
        assert r.json()["basis"]["reason"] == "stale"
        answers = []
        for _ in range(8):  # a robot's long-polls, each waiting as long as its stop is valid
            seq, left = r.json()["seq"], float(r.headers["Hrc-Valid-For"])
            r = robot.get("/v1/cells/cell-1/instruction", params={"after": seq, "wait": left})
            inst = r.json()
            answers.append((inst["seq"] > seq, inst["command"]["kind"], inst["basis"]["reason"]))
            assert 0 < float(r.headers["Hrc-Valid-For"]) <= stale_after, answers
    assert answers == [(True, "stop", "stale")] * 8
