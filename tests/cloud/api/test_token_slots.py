"""One token cannot take every long-poll slot: beyond ``max_waiters_per_token`` its
long-polls and streams get 429 with Retry-After, while other tokens still get theirs."""

from __future__ import annotations

import threading

import httpx

from tests.cloud.conftest import ADMIN, ROBOT_1, ROBOT_2, auth
from tests.polling import wait_until


def _waiters(live) -> float:
    with live.client(ADMIN) as c:
        for line in c.get("/metrics").text.splitlines():
            if line.startswith("hrc_cloud_instruction_waiters "):
                return float(line.split()[1])
    raise AssertionError("no hrc_cloud_instruction_waiters")


def test_one_token_beyond_its_share_of_long_polls_gets_429_and_others_are_still_served(
    make_server,
):
    live = make_server(max_waiters=3, max_waiters_per_token=2)
    done: list[httpx.Response] = []

    def wait_long():
        with httpx.Client(base_url=live.url, headers=auth(ROBOT_1), timeout=30) as c:
            done.append(c.get("/v1/cells/cell-1/instruction", params={"after": 0, "wait": 4}))

    threads = [threading.Thread(target=wait_long) for _ in range(2)]
    for t in threads:
        t.start()
    wait_until(lambda: _waiters(live) >= 2, what="robot 1's two long-polls waiting")
    with live.client(ROBOT_1) as robot_1, live.client(ROBOT_2) as robot_2:
        r = robot_1.get("/v1/cells/cell-1/instruction", params={"after": 0, "wait": 4})
        assert r.status_code == 429
        assert r.headers["retry-after"] == "1"
        assert "2" in r.json()["detail"]  # names the limit
        assert robot_1.get("/v1/cells/cell-1/instructions/stream").status_code == 429
        assert robot_1.get("/v1/cells/cell-1/instruction").status_code == 200  # plain read
        # another token still finds a slot (the third of max_waiters)
        other = robot_2.get("/v1/cells/cell-2/instruction", params={"after": 0, "wait": 0.2})
        assert other.status_code == 200
        for t in threads:
            t.join(15)
        assert [r.status_code for r in done] == [200, 200]
        # the slots came back with the answers
        again = robot_1.get("/v1/cells/cell-1/instruction", params={"after": 0, "wait": 0.2})
        assert again.status_code == 200
    with live.client(ADMIN) as admin:
        assert 'hrc_cloud_requests_rejected_total{status="429"} 2.0' in admin.get("/metrics").text
