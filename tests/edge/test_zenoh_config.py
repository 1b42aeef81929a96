"""The zenoh config builder: explicit endpoints, scouting rules, files, env, real sessions."""

from __future__ import annotations

import ast
import json
import socket
import threading
import time
from pathlib import Path

import pytest
import zenoh

from edge.errors import ConfigError, ZenohError
from edge.zenoh_config import (
    ZenohSettings,
    build_zenoh_config,
    close_session,
    declare_publisher,
    declare_subscriber,
    open_session,
    put,
    undeclare,
    zenoh_settings,
)

ROOT = Path(__file__).resolve().parents[2]


def _free_endpoint() -> str:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return f"tcp/127.0.0.1:{s.getsockname()[1]}"


def _get(config, key: str):
    return json.loads(config.get_json(key))


def test_explicit_endpoints_are_set_and_multicast_scouting_is_off() -> None:
    config = build_zenoh_config(connect=["tcp/10.0.0.5:7447"], listen=["tcp/127.0.0.1:7448"])
    assert _get(config, "connect/endpoints") == ["tcp/10.0.0.5:7447"]
    assert _get(config, "listen/endpoints") == ["tcp/127.0.0.1:7448"]
    assert _get(config, "scouting/multicast/enabled") is False
    assert _get(config, "mode") == "peer"


def test_without_endpoints_multicast_scouting_stays_on_unless_told() -> None:
    assert _get(build_zenoh_config(), "scouting/multicast/enabled") is True
    off = build_zenoh_config(multicast_scouting=False)
    assert _get(off, "scouting/multicast/enabled") is False


def test_explicit_options_override_the_config_file(tmp_path: Path) -> None:
    path = tmp_path / "zenoh.json5"
    path.write_text('{ mode: "client", connect: { endpoints: ["tcp/192.168.1.2:7447"] } }')
    from_file = build_zenoh_config(config_file=path, mode="client")
    assert _get(from_file, "connect/endpoints") == ["tcp/192.168.1.2:7447"]
    overridden = build_zenoh_config(config_file=path, connect=["tcp/10.1.1.1:7447"])
    assert _get(overridden, "connect/endpoints") == ["tcp/10.1.1.1:7447"]
    assert _get(overridden, "mode") == "peer"


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"connect": ["127.0.0.1:7447"]}, "expected <protocol>/<address>"),
        ({"listen": [""]}, "expected <protocol>/<address>"),
        ({"connect": "tcp/127.0.0.1:7447"}, "expected a list of endpoints"),
        ({"mode": "broker"}, "expected peer, client or router"),
        ({"mode": "client", "listen": ["tcp/127.0.0.1:1"]}, "client cannot listen"),
        ({"config_file": "/nonexistent/zenoh.json5"}, "not found"),
    ],
)
def test_bad_options_are_config_errors(kwargs, message) -> None:
    with pytest.raises(ConfigError, match=message):
        build_zenoh_config(**kwargs)


def test_malformed_config_file_is_a_config_error(tmp_path: Path) -> None:
    path = tmp_path / "bad.json5"
    path.write_text("{ mode: ")
    with pytest.raises(ConfigError, match=r"bad\.json5"):
        build_zenoh_config(config_file=path)


def test_settings_read_comma_separated_endpoints_from_the_environment(monkeypatch) -> None:
    monkeypatch.setenv("HRC_ZENOH_CONNECT", "tcp/10.0.0.5:7447, tcp/10.0.0.6:7447")
    monkeypatch.setenv("HRC_ZENOH_MODE", "client")
    settings = ZenohSettings()
    assert settings.connect == ["tcp/10.0.0.5:7447", "tcp/10.0.0.6:7447"]
    config = settings.build()
    assert _get(config, "mode") == "client"
    assert _get(config, "scouting/multicast/enabled") is False


def test_two_sessions_built_here_exchange_a_sample_on_loopback() -> None:
    endpoint = _free_endpoint()
    listener = open_session(build_zenoh_config(listen=[endpoint]))
    connector = open_session(build_zenoh_config(connect=[endpoint]))
    received = threading.Event()
    payloads: list[bytes] = []

    def on_sample(sample) -> None:
        payloads.append(sample.payload.to_bytes())
        received.set()

    try:
        sub = listener.declare_subscriber("hrc/test/**", on_sample)
        pub = connector.declare_publisher("hrc/test/ping")
        deadline = time.monotonic() + 20
        while not received.is_set() and time.monotonic() < deadline:
            pub.put(b"ping")
            received.wait(0.1)
        assert payloads and payloads[0] == b"ping"
        sub.undeclare()
    finally:
        connector.close()
        listener.close()


def test_flags_override_the_environment_and_bad_values_are_config_errors(monkeypatch) -> None:
    monkeypatch.setenv("HRC_ZENOH_CONNECT", "tcp/10.0.0.5:7447")
    settings = zenoh_settings(connect=["tcp/10.9.9.9:7447"], listen=None)
    assert settings.connect == ["tcp/10.9.9.9:7447"]
    with pytest.raises(ConfigError, match="mode"):
        zenoh_settings(mode="broker")


def test_listen_and_connect_together_are_refused_by_the_settings(monkeypatch) -> None:
    monkeypatch.setenv("HRC_ZENOH_CONNECT", "tcp/127.0.0.1:1")
    monkeypatch.setenv("HRC_ZENOH_LISTEN", "tcp/127.0.0.1:2")
    with pytest.raises(ConfigError, match="listen or connect endpoints, not both"):
        zenoh_settings()
    monkeypatch.delenv("HRC_ZENOH_LISTEN")
    assert zenoh_settings().connect == ["tcp/127.0.0.1:1"]
    with pytest.raises(ConfigError, match="not both"):
        zenoh_settings(listen=["tcp/127.0.0.1:2"])  # a flag on top of the environment


def test_a_client_that_cannot_reach_its_router_is_a_zenoh_error_naming_it() -> None:
    closed = _free_endpoint()  # nothing listens there
    with pytest.raises(ZenohError, match="cannot open a zenoh session") as info:
        open_session(build_zenoh_config(connect=[closed], mode="client"))
    assert f"mode client, connect {closed}" in str(info.value)
    assert isinstance(info.value.__cause__, zenoh.ZError)


def test_a_config_file_whose_client_cannot_connect_is_a_zenoh_error(tmp_path: Path) -> None:
    path = tmp_path / "client.json5"
    closed = _free_endpoint()
    path.write_text(f'{{ mode: "client", connect: {{ endpoints: ["{closed}"] }} }}')
    with pytest.raises(ZenohError, match=f"mode client, connect {closed}"):
        open_session(build_zenoh_config(config_file=path, mode="client"))


def test_calls_on_a_closed_session_are_zenoh_errors_naming_the_key() -> None:
    session = open_session(build_zenoh_config(listen=[_free_endpoint()]))
    publisher = declare_publisher(session, "hrc/test/closed")
    subscriber = declare_subscriber(session, "hrc/test/**", lambda sample: None)
    close_session(session)
    with pytest.raises(ZenohError, match="zenoh put on 'hrc/test/closed' failed"):
        put(publisher, b"x", "hrc/test/closed")
    with pytest.raises(ZenohError, match="cannot declare a zenoh publisher on 'hrc/test/y'"):
        declare_publisher(session, "hrc/test/y")
    undeclare(subscriber)  # zenoh allows it after the close: nothing to report


class _Refusing:
    """A zenoh entity whose every call raises zenoh's own error."""

    def __getattr__(self, name: str):
        def refuse(*args, **kwargs):
            raise zenoh.ZError(f"{name} refused")

        return refuse


def test_every_adapter_call_translates_zenohs_error() -> None:
    calls = {
        "declare_publisher": lambda: declare_publisher(_Refusing(), "k"),
        "declare_subscriber": lambda: declare_subscriber(_Refusing(), "k", print),
        "put": lambda: put(_Refusing(), b"", "k"),
        "undeclare": lambda: undeclare(_Refusing()),
        "close": lambda: close_session(_Refusing()),
    }
    for name, call in calls.items():
        with pytest.raises(ZenohError, match="refused") as info:
            call()
        assert isinstance(info.value.__cause__, zenoh.ZError), name


def test_no_module_but_the_adapter_catches_zenohs_error_or_a_bare_exception_for_it() -> None:
    """The runtime, the ingest and the sources catch ``ZenohError``; only
    ``edge/zenoh_config.py`` names ``zenoh.ZError``."""
    found = []
    for package in ("edge", "hrc"):
        for path in sorted((ROOT / package).rglob("*.py")):
            if path == ROOT / "edge" / "zenoh_config.py":
                continue
            text = path.read_text()
            for node in ast.walk(ast.parse(text)):
                if isinstance(node, ast.Attribute) and node.attr == "ZError":
                    found.append(f"{path.relative_to(ROOT)}:{node.lineno} names zenoh.ZError")
            for n, line in enumerate(text.splitlines(), 1):
                if "except Exception" in line and "zenoh" in line:
                    found.append(f"{path.relative_to(ROOT)}:{n} catches Exception for zenoh")
    assert found == []
