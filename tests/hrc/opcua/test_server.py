"""``hrc opcua serve`` as a real process, read by an asyncua client in this one.

The values follow the cloud (a real ``hrc cloud --dev`` fed predictions that make a move) and
the guard (published on a real zenoh session); when the guard publisher stops, the cloud
goes silent or is killed, they go to stop with status UncertainLastUsableValue within the
input's validity plus a slack. Production mode: Basic256Sha256 SignAndEncrypt with a user
login from a trusted application works; anonymous, a wrong password, an untrusted
application certificate and no security are refused; no certificates: no start.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import httpx
import pytest
from asyncua import ua
from asyncua.sync import Client

from hrc.faults.harness import CELL, HRC, kill, wait_for
from hrc.opcua.server import NAMESPACE, VARIABLES
from hrc.opcua.state import COMMANDS, LEVELS
from tests.hrc.opcua.procs import GuardPublisher, Perception, make_cert, start_server

pytestmark = pytest.mark.slow
STALE = ua.StatusCodes.UncertainLastUsableValue
GUARD_VALID_S = 0.2  # GuardPublisher's valid_for_s
STALE_AFTER_S = 2.0  # the server's --stale-after default (the cloud's too)
SLACK_S = 1.5  # the update period (0.1 s), the client's reads and a loaded 2-core box


class Cell:
    """The cell's variables through one client session."""

    def __init__(self, client: Client) -> None:
        idx = client.get_namespace_index(NAMESPACE)
        self.nodes = {v: client.get_node(f"ns={idx};s={CELL}.{v}") for v in VARIABLES}

    def read(self) -> dict[str, tuple[object, int]]:
        out = {}
        for name, node in self.nodes.items():
            dv = node.read_data_value(raise_on_bad_status=False)
            out[name] = (dv.Value.Value, dv.StatusCode.value)
        return out

    def value(self, name: str) -> object:
        return self.read()[name][0]


def _assert_stopped(values: dict[str, tuple[object, int]], *why: str) -> None:
    """Stopped, for one of the reasons ``why`` (substrings of StaleReason)."""
    assert values["Stale"][0] is True, values
    assert any(w in values["StaleReason"][0] for w in why), values
    assert values["Command"][0] == COMMANDS.index("stop")
    assert values["SpeedScale"][0] == 0.0
    assert values["SafetyLevel"][0] == LEVELS.index("danger")
    assert {n: s for n, (_, s) in values.items() if VARIABLES[n]} == dict.fromkeys(
        [n for n in VARIABLES if VARIABLES[n]], STALE
    )
    assert all(s == ua.StatusCodes.Good for n, (_, s) in values.items() if not VARIABLES[n])


def _cloud_instruction(url: str, token: str) -> dict:
    reply = httpx.get(
        f"{url}/v1/cells/{CELL}/instruction", headers={"Authorization": f"Bearer {token}"}
    )
    reply.raise_for_status()
    return reply.json()


def test_values_follow_both_inputs_and_stop_when_the_guard_or_the_cloud_dies(world) -> None:
    cloud, url = world.cloud()
    guard = GuardPublisher()
    perception = Perception(url, world.token)
    client = None
    try:
        perception.on.set()
        guard.level, guard.speed = "caution", 0.3
        guard.on.set()
        endpoint = start_server(world, "--dev", "--zenoh-connect", guard.endpoint, cloud_url=url)
        client = Client(endpoint)
        client.connect()
        cell = Cell(client)

        def moving() -> bool:
            return not cell.value("Stale") and cell.value("Command") == COMMANDS.index("move")

        assert wait_for(moving, 30) is not None, cell.read()

        # The replay: the guard's speed steps; SpeedScale is the minimum of both.
        for level, speed in (("caution", 0.3), ("safe", 0.9), ("caution", 0.05)):
            guard.level, guard.speed = level, speed
            time.sleep(0.6)
            values = cell.read()
            ins = _cloud_instruction(url, world.token)
            seen = f"step {level} {speed}: {values} (cloud: {ins})"
            assert ins["command"]["kind"] == "move", seen
            expected = min(ins["command"]["speed_scale"], speed)
            assert values["SpeedScale"] == (pytest.approx(expected), ua.StatusCodes.Good), seen
            severe = max(LEVELS.index(level), LEVELS.index(ins["safety_level"]))
            assert values["SafetyLevel"][0] == severe, seen
            assert values["Plan"][0] == (ins["plan"] or ""), seen
            assert values["Seq"][0] >= 1 and values["Stale"][0] is False, seen
            assert values["StaleReason"][0] == "", seen
        beat = cell.value("Heartbeat")
        time.sleep(0.5)
        assert cell.value("Heartbeat") >= beat + 2  # about 5 at 10 Hz

        # The guard publisher stops: a stop within its validity + slack.
        guard.on.clear()
        stopped = time.monotonic()
        assert wait_for(lambda: cell.value("Stale"), 10) is not None
        guard_stop_s = time.monotonic() - stopped
        _assert_stopped(cell.read(), "guard: guard_stale")
        assert guard_stop_s <= GUARD_VALID_S + SLACK_S, guard_stop_s
        guard.on.set()
        assert wait_for(moving, 10) is not None, cell.read()

        # The cloud goes silent (SIGSTOP: connections open, no answer): the instruction's own
        # deadline ends it, within stale_after + slack.
        os.killpg(cloud.proc.pid, signal.SIGSTOP)
        try:
            frozen = time.monotonic()
            assert wait_for(lambda: cell.value("Stale"), 15) is not None
            silent_stop_s = time.monotonic() - frozen
            # the deadline passed (expired), or the request's own read timeout came first
            _assert_stopped(cell.read(), "instruction: expired", "instruction: unreachable")
            assert silent_stop_s <= STALE_AFTER_S + SLACK_S, silent_stop_s
        finally:
            os.killpg(cloud.proc.pid, signal.SIGCONT)
        assert wait_for(moving, 20) is not None, cell.read()

        # The cloud is killed: a stop within stale_after + slack.
        kill(cloud)
        killed = time.monotonic()
        assert wait_for(lambda: cell.value("Stale"), 15) is not None
        cloud_stop_s = time.monotonic() - killed
        _assert_stopped(cell.read(), "instruction:")
        assert cloud_stop_s <= STALE_AFTER_S + SLACK_S, cloud_stop_s
        print(
            f"stop after: guard silent {guard_stop_s:.2f} s, cloud silent {silent_stop_s:.2f} s, "
            f"cloud killed {cloud_stop_s:.2f} s"
        )
    finally:
        if client is not None:
            client.disconnect()
        perception.close()
        guard.close()


def test_production_needs_certificates_a_user_and_encryption(world, tmp_path) -> None:
    server_uri, client_uri = "urn:hrc:opcua:server", "urn:hrc:test:plc"
    cert, key = make_cert(tmp_path, "server", server_uri, server=True)
    client_cert, client_key = make_cert(tmp_path, "plc", client_uri, server=False)
    other_cert, other_key = make_cert(tmp_path, "intruder", client_uri, server=False)
    trust = tmp_path / "trusted"
    trust.mkdir()
    (trust / client_cert.name).write_bytes(client_cert.read_bytes())  # the PLC's only
    users = tmp_path / "users.json"
    done = subprocess.run(
        [*HRC, "opcua", "add-user", str(users), "plc-1"],
        input="right-password\n",
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert done.returncode == 0, done.stderr
    endpoint = start_server(
        world, "--cert", str(cert), "--key", str(key), "--users", str(users), "--trust", str(trust)
    )

    def secure(user: str | None, password: str | None, app=(client_cert, client_key)) -> Client:
        client = Client(endpoint)
        client.application_uri = client_uri
        policy = "Basic256Sha256,SignAndEncrypt"
        client.set_security_string(f"{policy},{app[0]},{app[1]},{cert}")
        if user is not None:
            client.set_user(user)
            client.set_password(password)
        return client

    good = secure("plc-1", "right-password")
    good.connect()
    try:
        cell = Cell(good)
        _assert_stopped(cell.read(), "instruction: ")  # no cloud, no guard: stopped, readable
        for variable, names in (("SafetyLevel", LEVELS), ("Command", COMMANDS)):
            dtype = good.get_node(cell.nodes[variable].read_data_type())
            strings = dtype.get_child("0:EnumStrings").read_value()
            assert [t.Text.lower() for t in strings] == list(names)
    finally:
        good.disconnect()
    refused = (
        secure(None, None),  # anonymous
        secure("plc-1", "wrong"),
        secure("nobody", "x"),
        secure("plc-1", "right-password", (other_cert, other_key)),  # an untrusted application
    )
    for client in refused:
        with pytest.raises(ua.UaError):
            client.connect()
        client.disconnect()
    plain = Client(endpoint)  # no security at all: no such endpoint
    with pytest.raises((ua.UaError, OSError, TimeoutError)):
        plain.connect()
    plain.disconnect()


def test_without_dev_or_certificates_the_server_refuses_to_start(tmp_path) -> None:
    done = subprocess.run(
        [*HRC, "opcua", "serve", "--cell", CELL, "--cloud-url", "http://127.0.0.1:9"],
        capture_output=True,
        text=True,
        timeout=60,
        env={"HRC_CLOUD_TOKEN": "t", "PATH": "/usr/bin:/bin", "PYTHONPATH": sys.path[0]},
    )
    assert done.returncode == 1
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and "needs --cert, --key and --users" in lines[0], done.stderr
    assert "--dev" in lines[0]
