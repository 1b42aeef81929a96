"""Checks of the running compose stack from outside its containers (.ci/stack runs it).

    stack_check.py --secrets DIR --cloud-url https://localhost:PORT --edge-url http://...
                   --compose "podman-compose -p NAME -f ... -f ..."

1. The cloud (HTTPS, the site CA) and the edge answer /readyz; each container's own
   healthcheck passes; the data and spool volumes belong to the service user.
2. A robot client (robot token) gets instructions that follow the replay: newer and newer
   instructions resting on predictions of the replay's camera made by the edge.
3. ``podman kill`` of the cloud: the robot client sees a stop no later than the last
   instruction's ``valid_until`` (at most ``stale_after`` after it was issued).
4. The cloud comes back: instructions go on with higher sequence numbers; after the replay is
   stopped and the edge's spool has drained, every prediction the edge made is in the
   cloud's audit trail exactly once: none was lost while the cloud was away.

Prints what it measured; exits non-zero with one line saying which check failed.
"""

from __future__ import annotations

import argparse
import json
import os
import shlex
import subprocess
import sys
import time
from collections.abc import Callable
from datetime import UTC, datetime
from pathlib import Path
from typing import TypeVar

import httpx
from prometheus_client.parser import text_string_to_metric_families

from shared.robot_client import RobotClient
from shared.vocab import CommandKind

T = TypeVar("T")
CELL = "cell-1"
CAMERA = "cam-1"
EDGE = "edge-1"


class CheckFailed(Exception):
    pass


def wait_for(check: Callable[[], T], timeout: float, what: str, interval: float = 0.5) -> T:
    deadline = time.monotonic() + timeout
    last: object = None
    while time.monotonic() < deadline:
        try:
            value = check()
        except (httpx.HTTPError, OSError) as exc:
            value, last = None, exc
        else:
            last = value
        if value:
            return value
        time.sleep(interval)
    raise CheckFailed(f"timed out after {timeout:.0f} s waiting for {what} (last: {last!r})")


def sh(*args: str) -> str:
    done = subprocess.run(args, capture_output=True, text=True, timeout=120)
    if done.returncode != 0:
        raise CheckFailed(f"{shlex.join(args)}: exit {done.returncode}: {done.stderr.strip()}")
    return done.stdout.strip()


def container(project: str, service: str) -> str:
    ids = sh(
        "podman", "ps", "-a", "-q",
        "--filter", f"label=io.podman.compose.project={project}",
        "--filter", f"label=com.docker.compose.service={service}",
    ).split()  # fmt: skip
    if len(ids) != 1:
        raise CheckFailed(f"expected one {service} container in {project}, found {ids}")
    return ids[0]


class Stack:
    def __init__(self, args: argparse.Namespace) -> None:
        self.args = args
        secrets = Path(args.secrets)
        self.robot_token = (secrets / "robot.token").read_text().strip()
        self.admin_token = (secrets / "admin.token").read_text().strip()
        self.http = httpx.Client(timeout=10)

    def ready(self, url: str) -> bool:
        return self.http.get(f"{url}/readyz").status_code == 200

    def edge_metrics(self) -> dict[tuple[str, tuple], float]:
        text = self.http.get(f"{self.args.edge_url}/metrics").text
        return {
            (s.name, tuple(sorted(s.labels.items()))): s.value
            for family in text_string_to_metric_families(text)
            for s in family.samples
        }

    def edge_metric(self, name: str) -> float:
        return sum(v for (n, _), v in self.edge_metrics().items() if n == name)

    def audit_ids(self) -> list[str]:
        page = self.http.get(
            f"{self.args.cloud_url}/v1/cells/{CELL}/predictions",
            params={"limit": 1000},
            headers={"Authorization": f"Bearer {self.admin_token}"},
        )
        page.raise_for_status()
        return [e["prediction"]["id"] for e in page.json()["predictions"]]


def follows_replay(instruction) -> bool:
    return CAMERA in instruction.basis.cameras and any(
        p.startswith(f"{EDGE}:") and f":{CAMERA}:" in p for p in instruction.basis.prediction_ids
    )


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument("--secrets", required=True)
    parser.add_argument("--cloud-url", required=True)
    parser.add_argument("--edge-url", required=True)
    parser.add_argument("--project", required=True)
    parser.add_argument("--stale-after", type=float, required=True)
    args = parser.parse_args(argv)
    os.environ["SSL_CERT_FILE"] = str(Path(args.secrets) / "ca.crt")  # trust the site CA
    stack = Stack(args)
    report: dict[str, object] = {}
    t0 = time.monotonic()

    # 1. Ready, healthy, volumes owned by the service user.
    wait_for(lambda: stack.ready(args.cloud_url), 180, "the cloud's /readyz over HTTPS")
    wait_for(lambda: stack.ready(args.edge_url), 180, "the edge's /readyz")
    report["ready_after_s"] = round(time.monotonic() - t0, 1)
    for service in ("cloud", "edge"):
        wait_for(
            lambda s=service: subprocess.run(
                ["podman", "healthcheck", "run", container(args.project, s)],
                capture_output=True, timeout=60,
            ).returncode == 0,
            60, f"the {service} container's healthcheck",
        )  # fmt: skip
    for service, path in (("cloud", "/var/lib/hrc/data"), ("edge", "/var/lib/hrc/spool")):
        owner = sh("podman", "exec", container(args.project, service), "stat", "-c", "%u", path)
        if owner != "10001":
            raise CheckFailed(f"{service}: {path} belongs to uid {owner}, expected 10001")
    try:
        httpx.get(args.cloud_url.replace("https://", "http://") + "/readyz", timeout=5)
    except httpx.HTTPError:
        pass
    else:
        raise CheckFailed("the cloud answered plain HTTP on its HTTPS port")

    with RobotClient(args.cloud_url, stack.robot_token, CELL, wait=1.0) as client:
        # 2. Instructions that follow the replay.
        following = []

        def three_following() -> bool:
            instruction = client.next()
            if not client.last_was_local and follows_replay(instruction):
                following.append(instruction)
            return len({i.seq for i in following}) >= 3

        wait_for(three_following, 240, "three instructions based on the replay", interval=0)
        seqs = [i.seq for i in following]
        if seqs != sorted(seqs):
            raise CheckFailed(f"instruction seqs went backwards: {seqs}")
        report["instructions_following_replay"] = len(following)
        last = following[-1]

        # 3. Kill the cloud: a stop within stale_after.
        while True:  # the freshest instruction, just before the kill
            nxt = client.next()
            if client.last_was_local:
                raise CheckFailed("the robot client lost the cloud before the kill")
            last = nxt
            if (last.valid_until - datetime.now(UTC)).total_seconds() > 0.5:
                break
        cloud = container(args.project, "cloud")
        killed_at = datetime.now(UTC)
        sh("podman", "kill", cloud)
        stop = wait_for(
            lambda: (i := client.next()).command.kind is CommandKind.STOP and i,
            args.stale_after + 30, "a stop after the kill", interval=0,
        )  # fmt: skip
        seen_at = datetime.now(UTC)
        deadline = max(last.valid_until, killed_at)
        report["stop_after_kill_s"] = round((seen_at - killed_at).total_seconds(), 2)
        report["stale_after_s"] = args.stale_after
        report["stop_was_local"] = client.last_was_local
        if (seen_at - deadline).total_seconds() > 0.5:
            raise CheckFailed(
                f"the stop came {(seen_at - killed_at).total_seconds():.2f} s after the kill, "
                f"past the last instruction's valid_until ({deadline.isoformat()})"
            )
        if (deadline - killed_at).total_seconds() > args.stale_after + 0.5:
            raise CheckFailed(f"an instruction was valid past stale_after: {last.valid_until}")
        del stop

        # 4. Restart: instructions go on, nothing lost.
        restarted_at = time.monotonic()
        state = sh("podman", "inspect", "-f", "{{.State.Status}}", cloud)
        if state != "running":
            sh("podman", "start", cloud)
        wait_for(lambda: stack.ready(args.cloud_url), 180, "the restarted cloud's /readyz")
        report["cloud_restart_ready_s"] = round(time.monotonic() - restarted_at, 1)
        wait_for(
            lambda: client.next().seq > last.seq and not client.last_was_local,
            120, "an instruction after the restart with a higher seq", interval=0,
        )  # fmt: skip

    sh("podman", "stop", "-t", "10", container(args.project, "replay"))

    def drained() -> bool:
        made = stack.edge_metric("hrc_edge_predictions_total")
        time.sleep(2)  # no tick may still be running: two equal readings, an empty spool
        return (
            made > 0
            and made == stack.edge_metric("hrc_edge_predictions_total")
            and stack.edge_metric("hrc_edge_spool_depth") == 0
            and stack.edge_metric("hrc_edge_uplink_handoff_depth") == 0
        )

    wait_for(drained, 180, "the edge to go quiet with an empty spool")
    made = int(stack.edge_metric("hrc_edge_predictions_total"))
    ids = wait_for(lambda: (a := stack.audit_ids()) and len(a) >= made and a, 60, "the audit")
    report["predictions_made"] = made
    report["predictions_in_cloud"] = len(ids)
    if len(set(ids)) != len(ids) or len(ids) != made:
        raise CheckFailed(f"the edge made {made} predictions, the cloud holds {len(ids)}")
    if made >= 1000:
        raise CheckFailed("more than one audit page: the check cannot count them all")
    print("stack check: " + json.dumps(report), flush=True)
    return 0


if __name__ == "__main__":
    try:
        sys.exit(main(sys.argv[1:]))
    except CheckFailed as exc:
        print(f"stack check FAILED: {exc}", file=sys.stderr)
        sys.exit(1)
