"""The fleet load of ``hrc bench fleet`` as a Locust file, to run against a real deployment,
on one machine or distributed (Locust's master/worker mode). docs/performance.md has the
commands; the short form::

    HRC_LOAD_TOKEN=... locust -f deploy/loadtest/locustfile.py --host https://cloud:8080 \
        --headless -u 250 -r 50 -t 60s            # 50 edges, 200 robots (weights 1:4)
    locust -f deploy/loadtest/locustfile.py --master --expect-workers 4 ...   # and on others:
    locust -f deploy/loadtest/locustfile.py --worker --master-host MASTER

- ``EdgeUser``: one edge with one cell of ``HRC_LOAD_CAMERAS`` cameras, posting one batch
  per tick (``HRC_LOAD_RATE`` ticks/s, 2 = 30 fps with stride 15) to ``POST
  /v1/predictions``, ``captured_at`` and ``sent_at`` now.
- ``RobotUser``: long-polls one cell (``GET /v1/cells/{cell}/instruction?after=SEQ&wait=5``)
  like ``shared.robot_client``. For every new instruction resting on predictions it reports
  a request ``E2E prediction->robot`` whose time is from the newest of those predictions'
  capture to the instruction's arrival. The capture time travels in the prediction id,
  so across machines their clocks must agree (NTP) or that row is off by their offset.

Cells are ``{HRC_LOAD_PREFIX}-0 .. -(HRC_LOAD_CELLS - 1)``; edge users take them in turn,
robots take them in turn too. The token needs a role that may post predictions and read
instructions (an ``admin`` token, or run edges and robots as two Locust runs with their own
``HRC_LOAD_TOKEN``, naming the user class on the command line). Every robot user shares
the one token: raise the cloud's ``HRC_CLOUD_MAX_WAITERS_PER_TOKEN`` (default 16) to the
number of robot users, or their long-polls beyond it get 429. Imports nothing of ours, so
the file runs on any machine with ``pip install locust``.
"""

from __future__ import annotations

import itertools
import json
import os
import random
import time
import uuid
from datetime import UTC, datetime

from locust import FastHttpUser, constant, constant_pacing, task

TOKEN = os.environ.get("HRC_LOAD_TOKEN", "")
CELLS = int(os.environ.get("HRC_LOAD_CELLS", "50"))
CAMERAS = int(os.environ.get("HRC_LOAD_CAMERAS", "2"))
RATE = float(os.environ.get("HRC_LOAD_RATE", "2"))
PREFIX = os.environ.get("HRC_LOAD_PREFIX", "load")
WAIT_S = 5
_HEADERS = {"Authorization": f"Bearer {TOKEN}", "Content-Type": "application/json"}
_next_cell = itertools.count(random.randrange(CELLS))  # workers start at different cells
# Robots take cells round robin too, so with at least as many robots as cells every cell is
# polled (random picks left a run's only posted cell unwatched now and then).
_next_robot_cell = itertools.count(random.randrange(CELLS))


def _prediction(pid: str, cell: str, camera: int, at: str) -> dict:
    return {
        "id": pid,
        "cell_id": cell,
        "camera_id": f"cam-{camera}",
        "edge_id": "locust",
        "captured_at": at,
        "action": {"label": "part_picking", "confidence": 0.9},
        "safety": {"label": "passing", "confidence": 0.8},
        "contact": {"label": "no_contact", "confidence": 0.95},
        "operator_position": [1.0, 2.0, 0.9],
        "contact_threshold": False,
        # the provenance a current edge sends with these three outputs
        "models": [
            {"name": "fusion", "version": "edge-v1-int8", "sha256": "f0123456789a"},
            {"name": "safety", "version": "edge-v1-int8", "sha256": "50123456789a"},
            {"name": "contact", "version": "edge-v1-fp32", "sha256": "c0123456789a"},
        ],
    }


class EdgeUser(FastHttpUser):
    """One edge posting its cell's ticks."""

    weight = 1
    wait_time = constant_pacing(1.0 / RATE)

    def on_start(self) -> None:
        self.cell = f"{PREFIX}-{next(_next_cell) % CELLS}"
        self.edge = uuid.uuid4().hex[:12]
        self.tick = 0

    @task
    def post_tick(self) -> None:
        now = time.time()
        at = datetime.fromtimestamp(now, UTC).isoformat()
        # the capture time in the id lets the robots measure prediction -> robot
        batch = [
            _prediction(f"{self.edge}:{self.tick}:{cam}:{now:.6f}", self.cell, cam, at)
            for cam in range(CAMERAS)
        ]
        self.tick += 1
        body = json.dumps({"predictions": batch, "sent_at": at})
        with self.client.post(
            "/v1/predictions", data=body, headers=_HEADERS, name="POST /v1/predictions",
            catch_response=True,
        ) as resp:  # fmt: skip
            if resp.status_code != 200:
                resp.failure(f"status {resp.status_code}: {resp.text[:200]}")


class RobotUser(FastHttpUser):
    """One robot controller long-polling its cell."""

    weight = 4
    wait_time = constant(0)

    def on_start(self) -> None:
        self.cell = f"{PREFIX}-{next(_next_robot_cell) % CELLS}"
        self.seq: int | None = None

    @task
    def poll(self) -> None:
        path = f"/v1/cells/{self.cell}/instruction"
        params = "" if self.seq is None else f"?after={self.seq}&wait={WAIT_S}"
        with self.client.get(
            path + params, headers=_HEADERS, name="GET instruction (long-poll)",
            catch_response=True,
        ) as resp:  # fmt: skip
            got = time.time()
            if resp.status_code != 200:
                resp.failure(f"status {resp.status_code}")
                time.sleep(0.5)  # the robot client's retry interval
                return
            ins = resp.json()
        if ins["seq"] == self.seq:
            return  # the wait ran out with nothing newer
        self.seq = ins["seq"]
        captured = []
        for camera in ins["basis"]["cameras"].values():
            pid = camera.get("prediction_id") or ""
            try:
                captured.append(float(pid.rsplit(":", 1)[1]))
            except (IndexError, ValueError):
                continue  # not one of ours (another load, a real edge)
        if captured:
            self.environment.events.request.fire(
                request_type="E2E",
                name="prediction->robot",
                response_time=1000 * (got - max(captured)),
                response_length=0,
                exception=None,
                context={},
            )
