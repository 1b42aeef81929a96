"""deploy/zenoh/router.json5 on a real zenoh router: TLS, user/password login and the
access-control list, with real client sessions on loopback.

The router runs the deployment's own config file; only the listen endpoint and the paths of
the secrets (made here with trustme at test time) are replaced.
"""

from __future__ import annotations

import json
import socket
from collections.abc import Iterator
from pathlib import Path

import pytest
import trustme
import zenoh

from edge.errors import ZenohError
from edge.zenoh_config import build_zenoh_config, open_session
from shared.keys import camera_frame_key
from tests.polling import wait_until

ROOT = Path(__file__).resolve().parents[2]
ROUTER_CONFIG = ROOT / "deploy" / "zenoh" / "router.json5"
USERS = {"cam-1": "camera-password", "edge-1": "edge-password", "robot-1": "robot-password"}


def _insert(config: zenoh.Config, key: str, value: object) -> None:
    config.insert_json5(key, json.dumps(value))


class Secrets:
    """A CA, the router's certificate for ``localhost`` and the users dictionary."""

    def __init__(self, directory: Path) -> None:
        self.ca = trustme.CA()
        cert = self.ca.issue_cert("localhost")
        self.ca_file = directory / "ca.crt"
        self.cert_file = directory / "router.crt"
        self.key_file = directory / "router.key"
        self.ca.cert_pem.write_to_path(self.ca_file)
        cert.private_key_pem.write_to_path(self.key_file)
        self.cert_file.write_bytes(b"".join(p.bytes() for p in cert.cert_chain_pems))
        self.users_file = directory / "users.txt"
        self.users_file.write_text("".join(f"{u}:{p}\n" for u, p in USERS.items()))


@pytest.fixture
def secrets(tmp_path: Path) -> Secrets:
    return Secrets(tmp_path)


@pytest.fixture
def router(secrets: Secrets) -> Iterator[str]:
    """The deployment's router config on a free loopback port; yields the client endpoint."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    config = zenoh.Config.from_file(str(ROUTER_CONFIG))
    _insert(config, "listen/endpoints", [f"tls/127.0.0.1:{port}"])
    _insert(config, "transport/link/tls/listen_certificate", str(secrets.cert_file))
    _insert(config, "transport/link/tls/listen_private_key", str(secrets.key_file))
    _insert(config, "transport/link/tls/root_ca_certificate", str(secrets.ca_file))
    _insert(config, "transport/auth/usrpwd/dictionary_file", str(secrets.users_file))
    session = zenoh.open(config)
    try:
        yield f"tls/localhost:{port}"
    finally:
        session.close()


def _client(
    endpoint: str, ca_file: Path | None, user: str | None, password: str | None
) -> zenoh.Session:
    config = build_zenoh_config(mode="client", connect=[endpoint])
    if ca_file is not None:
        _insert(config, "transport/link/tls/root_ca_certificate", str(ca_file))
    if user is not None:
        _insert(config, "transport/auth/usrpwd/user", user)
        _insert(config, "transport/auth/usrpwd/password", password)
    return open_session(config)


@pytest.fixture
def sessions(router: str, secrets: Secrets) -> Iterator:
    opened: list[zenoh.Session] = []

    def login(user: str, password: str | None = None, *, ca: bool = True) -> zenoh.Session:
        session = _client(
            router, secrets.ca_file if ca else None, user, password or USERS.get(user)
        )
        opened.append(session)
        return session

    yield login
    for session in opened:
        session.close()


def _subscribe(session: zenoh.Session, key_expr: str) -> list[tuple[str, bytes]]:
    got: list[tuple[str, bytes]] = []
    session.declare_subscriber(
        key_expr, lambda sample: got.append((str(sample.key_expr), sample.payload.to_bytes()))
    )
    return got


def test_a_camera_credential_publishes_its_own_camera_keys_only(sessions) -> None:
    edge = sessions("edge-1")
    got = _subscribe(edge, "hrc/cell-1/camera/**")
    camera = sessions("cam-1")
    own = camera_frame_key("cell-1", "cam-1")
    # The refused put goes first on the same link, so once the allowed one has arrived the
    # refused one would have arrived before it.
    camera.put(camera_frame_key("cell-1", "cam-2"), b"another camera's key")
    # A declared publisher, as hrc sim uses: it sends only once it has learnt of a matching
    # subscriber, so the ACL must let that declaration reach the camera.
    publisher = camera.declare_publisher(own)
    wait_until(
        lambda: (publisher.put(b"own key"), any(k == own for k, _ in got))[1],
        timeout=15,
        what="the camera's own frame at the edge",
        interval=0.2,
    )
    assert {k for k, _ in got} == {own}


def test_an_edge_credential_cannot_forge_camera_frames(sessions) -> None:
    listener = sessions("edge-1")
    got = _subscribe(listener, "hrc/cell-1/camera/**")
    forger = sessions("edge-1")
    camera = sessions("cam-1")
    own = camera_frame_key("cell-1", "cam-1")
    wait_until(
        lambda: (forger.put(own, b"forged"), camera.put(own, b"real"), got)[2],
        timeout=15,
        what="the camera's frame at the edge",
        interval=0.2,
    )
    assert {payload for _, payload in got} == {b"real"}


@pytest.mark.parametrize(
    ("user", "password"),
    [("cam-1", "not-the-password"), ("intruder", "whatever")],
    ids=["wrong-password", "unknown-user"],
)
def test_a_session_without_a_listed_user_and_password_is_refused(
    router: str, secrets: Secrets, user: str, password: str
) -> None:
    with pytest.raises(ZenohError):
        _client(router, secrets.ca_file, user, password)


def test_a_session_without_credentials_is_refused(router: str, secrets: Secrets) -> None:
    with pytest.raises(ZenohError):
        _client(router, secrets.ca_file, None, None)


def test_a_client_that_does_not_trust_the_routers_ca_cannot_connect(
    router: str, tmp_path: Path
) -> None:
    other_ca = tmp_path / "other-ca.crt"
    trustme.CA().cert_pem.write_to_path(other_ca)
    with pytest.raises(ZenohError):
        _client(router, other_ca, "cam-1", USERS["cam-1"])


def test_the_router_listens_on_tls_only() -> None:
    config = zenoh.Config.from_file(str(ROUTER_CONFIG))
    endpoints = json.loads(config.get_json("listen/endpoints"))
    assert endpoints and all(e.startswith("tls/") for e in endpoints)
    assert json.loads(config.get_json("access_control/default_permission")) == "deny"
    assert json.loads(config.get_json("access_control/enabled")) is True
