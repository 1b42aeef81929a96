"""The OPC UA server: one object per cell, refreshed every ``period`` from both inputs.

Inputs per cell: a ``RobotClient`` long-polling the cloud in its own thread (``CloudFeed``:
``next()`` blocks, so it never runs on the event loop) and a ``GuardClient`` on one zenoh
session. Every cycle the loop combines them (``hrc.opcua.state.combine``) and writes every
variable with a source timestamp; while an input is stale the control variables carry the
stop with status ``UncertainLastUsableValue`` ("whatever was updating this value has stopped
doing so"), not a Bad code: OPC UA (Part 4, 7.7.1) has a server null the value of a Bad
one, and a PLC that ignores the status and keeps its last value would keep a move; with
Uncertain the stop itself is read (docs/opcua.md).
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import signal
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from asyncua import Server, ua
from asyncua.common.structures104 import new_enum
from asyncua.crypto.permission_rules import User, UserRole

from hrc.opcua.errors import OpcuaError
from hrc.opcua.state import COMMANDS, LEVELS, CellView, InstructionInput, combine
from hrc.opcua.users import load_users, verify
from shared.errors import RobotClientError
from shared.robot_client import RobotClient

__all__ = ["NAMESPACE", "VARIABLES", "CloudFeed", "ServerConfig", "node_id", "serve"]

NAMESPACE = "urn:hrc:opcua"
_STALE = ua.StatusCode(ua.StatusCodes.UncertainLastUsableValue)
_GOOD = ua.StatusCode(ua.StatusCodes.Good)
#: A DateTime for "no instruction yet" (OPC UA's minimum, 1601-01-01).
_NO_TIME = datetime(1601, 1, 1, tzinfo=UTC)
#: Variable name -> whether its status goes Uncertain while an input is stale (the control values;
#: the diagnostics stay Good so a PLC can always read why).
VARIABLES = {
    "SafetyLevel": True,
    "Command": True,
    "SpeedScale": True,
    "Plan": True,
    "Seq": True,
    "ValidUntil": True,
    "Heartbeat": False,
    "Stale": False,
    "StaleReason": False,
}


def node_id(cell: str, variable: str | None = None) -> str:
    """The string identifier of a cell's object (``cell``) or variable (``cell.Variable``)."""
    return cell if variable is None else f"{cell}.{variable}"


@dataclass
class ServerConfig:
    cells: Sequence[str]
    cloud_url: str
    cloud_token: str
    endpoint: str = "opc.tcp://0.0.0.0:4840/hrc/"
    dev: bool = False
    cert: Path | None = None
    key: Path | None = None
    users: Path | None = None
    trust: Path | None = None
    application_uri: str = "urn:hrc:opcua:server"
    period: float = 0.1
    stale_after: float = 2.0
    wait: float = 10.0
    guard_max_valid_for: float = 1.0
    edges: Sequence[str] | None = None
    zenoh_config: Any = None  # a zenoh.Config


class CloudFeed:
    """``RobotClient.next()`` in a thread; ``latest()`` is what it last returned."""

    def __init__(self, url: str, token: str, cell: str, *, stale_after: float, wait: float):
        self.cell = cell
        self._client = RobotClient(url, token, cell, wait=wait, stale_after=stale_after)
        self._lock = threading.Lock()
        self._latest = InstructionInput(None, True, "none yet", 0.0)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name=f"cloud-{cell}", daemon=True)

    def start(self) -> None:
        self._thread.start()

    def latest(self) -> InstructionInput:
        with self._lock:
            return self._latest

    def _run(self) -> None:
        client = self._client
        try:
            while not self._stop.is_set():
                try:
                    instruction = client.next()
                except RobotClientError as exc:
                    # A refused token or cell is configuration: stay stopped, say why, retry
                    # slowly (the token may be fixed without a restart).
                    print(f"hrc opcua: cell {self.cell}: {exc}", flush=True)
                    with self._lock:
                        self._latest = InstructionInput(
                            self._latest.instruction, True, "refused", 0
                        )
                    self._stop.wait(5.0)
                    continue
                deadline = time.monotonic() + client.time_left()
                with self._lock:
                    self._latest = InstructionInput(
                        instruction, client.last_was_local, client.local_reason, deadline
                    )
        finally:
            client.close()

    def stop(self) -> None:
        self._stop.set()


class PasswordUsers:
    """asyncua's user manager over the user file (hashes only)."""

    def __init__(self, users: dict[str, str]) -> None:
        self._users = users

    def get_user(
        self,
        iserver: Any,
        username: str | None = None,
        password: str | None = None,
        certificate: Any = None,
    ) -> User | None:
        stored = self._users.get(username or "")
        if stored is None or password is None or not verify(password, stored):
            return None
        return User(role=UserRole.User, name=username)


@dataclass
class _Cell:
    name: str
    nodes: dict[str, ua.NodeId] = field(default_factory=dict)


async def _enum(server: Server, idx: int, name: str, values: Sequence[str]) -> ua.NodeId:
    """An enumeration DataType: its DataTypeDefinition (OPC UA 1.04) and, for clients and
    PLCs that read only that, the EnumStrings property (values 0..n-1)."""
    names = [v.capitalize() for v in values]
    node = await new_enum(server, idx, name, names)
    strings = await node.add_property(
        0, "EnumStrings", [ua.LocalizedText(n) for n in names], ua.VariantType.LocalizedText
    )
    await strings.write_value_rank(ua.ValueRank.OneDimension)
    return node.nodeid


async def _build(config: ServerConfig) -> tuple[Server, list[_Cell]]:
    users = None
    if not config.dev:
        missing = [
            f
            for f, v in (("--cert", config.cert), ("--key", config.key), ("--users", config.users))
            if v is None
        ]
        if missing:
            raise OpcuaError(
                f"production mode needs {', '.join(missing)} (Basic256Sha256 SignAndEncrypt "
                "and user login); --dev runs without security"
            )
        assert config.users is not None and config.cert is not None and config.key is not None
        users = PasswordUsers(load_users(config.users))
    server = Server(user_manager=users)
    await server.init()
    server.set_endpoint(config.endpoint)
    server.set_server_name("hrc opcua")
    await server.set_application_uri(config.application_uri)
    if config.dev:
        server.set_security_policy([ua.SecurityPolicyType.NoSecurity])
        server.set_identity_tokens([ua.AnonymousIdentityToken])
    else:
        for path in (config.cert, config.key):
            if not path.is_file():
                raise OpcuaError(f"{path}: not a file")
        try:
            await server.load_certificate(str(config.cert))
            await server.load_private_key(str(config.key))
        except Exception as exc:  # asyncua/cryptography raise ValueError and others
            raise OpcuaError(f"cannot load the certificate or key: {exc}") from None
        server.set_security_policy([ua.SecurityPolicyType.Basic256Sha256_SignAndEncrypt])
        server.set_identity_tokens([ua.UserNameIdentityToken])
        if config.trust is not None:
            await _trust_only(server, config.trust)
    idx = await server.register_namespace(NAMESPACE)
    level_type = await _enum(server, idx, "SafetyLevel", LEVELS)
    command_type = await _enum(server, idx, "Command", COMMANDS)
    types = {
        "SafetyLevel": (ua.VariantType.Int32, level_type, LEVELS.index("danger")),
        "Command": (ua.VariantType.Int32, command_type, COMMANDS.index("stop")),
        "SpeedScale": (ua.VariantType.Double, None, 0.0),
        "Plan": (ua.VariantType.String, None, ""),
        "Seq": (ua.VariantType.UInt64, None, 0),
        "ValidUntil": (ua.VariantType.DateTime, None, _NO_TIME),
        "Heartbeat": (ua.VariantType.UInt32, None, 0),
        "Stale": (ua.VariantType.Boolean, None, True),
        "StaleReason": (ua.VariantType.String, None, "starting"),
    }
    cells = []
    for name in config.cells:
        obj = await server.nodes.objects.add_object(ua.NodeId(node_id(name), idx), f"{idx}:{name}")
        cell = _Cell(name)
        for variable, (vtype, dtype, initial) in types.items():
            node = await obj.add_variable(
                ua.NodeId(node_id(name, variable), idx),
                f"{idx}:{variable}",
                ua.Variant(initial, vtype),
                datatype=dtype,
            )
            cell.nodes[variable] = node.nodeid
        cells.append(cell)
    return server, cells


async def _trust_only(server: Server, trust: Path) -> None:
    """Accept only client application certificates found in the folder ``trust``."""
    from asyncua.crypto.truststore import TrustStore
    from asyncua.crypto.validator import CertificateValidator, CertificateValidatorOptions

    if not trust.is_dir():
        raise OpcuaError(f"--trust {trust}: not a folder")
    store = TrustStore([trust], [])
    await store.load()
    options = (
        CertificateValidatorOptions.TRUSTED_VALIDATION | CertificateValidatorOptions.PEER_CLIENT
    )
    server.set_certificate_validator(CertificateValidator(options, store))


def _values(view: CellView, heartbeat: int) -> dict[str, tuple[Any, ua.VariantType]]:
    return {
        "SafetyLevel": (LEVELS.index(view.level), ua.VariantType.Int32),
        "Command": (COMMANDS.index(view.command), ua.VariantType.Int32),
        "SpeedScale": (view.speed_scale, ua.VariantType.Double),
        "Plan": (view.plan, ua.VariantType.String),
        "Seq": (view.seq, ua.VariantType.UInt64),
        "ValidUntil": (view.valid_until or _NO_TIME, ua.VariantType.DateTime),
        "Heartbeat": (heartbeat, ua.VariantType.UInt32),
        "Stale": (view.stale, ua.VariantType.Boolean),
        "StaleReason": (view.reason, ua.VariantType.String),
    }


async def _write(server: Server, cell: _Cell, view: CellView, heartbeat: int) -> None:
    now = datetime.now(UTC)
    for variable, (value, vtype) in _values(view, heartbeat).items():
        status = _STALE if view.stale and VARIABLES[variable] else _GOOD
        await server.write_attribute_value(
            cell.nodes[variable],
            ua.DataValue(
                ua.Variant(value, vtype),
                StatusCode=status,
                SourceTimestamp=now,
                ServerTimestamp=now,
            ),
        )


async def _serve(config: ServerConfig) -> int:
    import zenoh

    from edge.zenoh_config import open_session
    from shared.guard import GuardClient

    server, cells = await _build(config)

    session = open_session(
        config.zenoh_config if config.zenoh_config is not None else zenoh.Config()
    )
    guards = {
        c.name: GuardClient(
            session, c.name, edges=config.edges, max_valid_for_s=config.guard_max_valid_for
        )
        for c in cells
    }
    feeds = {
        c.name: CloudFeed(
            config.cloud_url,
            config.cloud_token,
            c.name,
            stale_after=config.stale_after,
            wait=config.wait,
        )
        for c in cells
    }
    stopping = asyncio.Event()
    loop = asyncio.get_running_loop()
    for sig in (signal.SIGINT, signal.SIGTERM):
        loop.add_signal_handler(sig, stopping.set)
    heartbeat = 0
    try:
        try:
            await server.start()
        except OSError as exc:
            raise OpcuaError(f"cannot listen on {config.endpoint}: {exc.strerror}") from None
        try:
            for feed in feeds.values():
                feed.start()
            mode = (
                "dev: no security, anonymous"
                if config.dev
                else "Basic256Sha256 SignAndEncrypt, users"
            )
            print(f"hrc opcua: {len(cells)} cells, {mode}", flush=True)
            print(f"HRC_OPCUA_ENDPOINT={config.endpoint}", flush=True)
            while not stopping.is_set():
                started = time.monotonic()
                for cell in cells:
                    view = combine(feeds[cell.name].latest(), guards[cell.name].current(), started)
                    await _write(server, cell, view, heartbeat)
                heartbeat = (heartbeat + 1) % 2**32
                with contextlib.suppress(TimeoutError):
                    left = config.period - (time.monotonic() - started)
                    await asyncio.wait_for(stopping.wait(), max(0.0, left))
        finally:
            await server.stop()
    finally:
        for feed in feeds.values():
            feed.stop()
        for guard in guards.values():
            guard.close()
        session.close()
    return 0


def serve(config: ServerConfig) -> int:
    """Run until SIGINT or SIGTERM."""
    logging.getLogger("asyncua").setLevel(logging.WARNING)
    return asyncio.run(_serve(config))
