"""The zenoh adapter: the one place that turns endpoints and options into a ``zenoh.Config``,
opens a session, declares publishers and subscribers and puts on them.

Used by every process that talks zenoh (``hrc edge``, ``hrc sim``, tests). Inputs, in the order
they are applied (later wins):

1. a JSON5 config file (``config_file``), or zenoh's defaults;
2. ``mode`` (``peer``, ``client`` or ``router``);
3. explicit ``listen`` / ``connect`` endpoints (``tcp/10.0.0.5:7447``, ``udp/...``, ...);
   the processes' flags and settings (``hrc edge``, ``hrc sim``: ``ZenohSettings`` and
   ``EdgeSettings``) take one or the other, never both (``listen_or_connect``: a process
   either waits for its peers or names the one it joins);
4. multicast scouting: off whenever endpoints are given (a deployment names its peers;
   tests on a shared machine must never find each other's sessions), on otherwise, unless
   ``multicast_scouting`` says otherwise.

``ZenohSettings`` reads the same options from ``HRC_ZENOH_MODE``, ``HRC_ZENOH_CONNECT``,
``HRC_ZENOH_LISTEN`` (comma-separated), ``HRC_ZENOH_CONFIG`` and
``HRC_ZENOH_MULTICAST_SCOUTING`` for processes without settings of their own (``hrc sim``).
zenoh's own ``ZError`` never escapes: bad options (and a config file zenoh cannot parse) are
``ConfigError``; a session that cannot be opened, a declaration, a put, an undeclaration or a
close that fails is ``ZenohError`` (the cause kept). Callers (the runtime, the ingest, the
sources) call zenoh through ``open_session``, ``declare_publisher``, ``declare_subscriber``,
``put``, ``undeclare``, ``close_session`` and ``connected``, and catch ``ZenohError``, never a
bare ``Exception``.
"""

from __future__ import annotations

import contextlib
import json
import re
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Annotated, Any, Literal

import zenoh
from pydantic import Field, ValidationError, field_validator, model_validator
from pydantic_settings import BaseSettings, NoDecode, SettingsConfigDict

from edge.errors import ConfigError, ZenohError
from edge.settings import split_comma_list

__all__ = [
    "Mode",
    "ZenohSettings",
    "build_zenoh_config",
    "close_session",
    "connected",
    "declare_publisher",
    "declare_subscriber",
    "describe",
    "listen_or_connect",
    "open_session",
    "put",
    "translated",
    "undeclare",
    "zenoh_settings",
]

Mode = Literal["peer", "client", "router"]
# <protocol>/<address>[?<metadata>][#<config>], zenoh's endpoint form.
_ENDPOINT = re.compile(r"^[a-z][a-z0-9+-]*/[^\s/].*$")


def _check_endpoints(what: str, endpoints: Sequence[str]) -> list[str]:
    if isinstance(endpoints, str):
        raise ConfigError(
            f"zenoh {what}: expected a list of endpoints, got the string {endpoints!r}"
        )
    out = []
    for endpoint in endpoints:
        if not isinstance(endpoint, str) or not _ENDPOINT.match(endpoint):
            raise ConfigError(
                f"zenoh {what} endpoint: expected <protocol>/<address> such as "
                f"tcp/127.0.0.1:7447, got {endpoint!r}"
            )
        out.append(endpoint)
    return out


def listen_or_connect(listen: Sequence[str], connect: Sequence[str]) -> str | None:
    """The listen-or-connect rule of every zenoh process (``hrc edge``, ``hrc sim``): why
    ``listen`` and ``connect`` cannot go together, or None when they can (one of them given,
    or neither: multicast scouting then finds the peers)."""
    if listen and connect:
        return "give zenoh listen or connect endpoints, not both"
    return None


#: `` at /root/.cargo/.../orchestrator.rs:447.``: where in zenoh's sources an error was made.
_SOURCE_LOCATION = re.compile(r"\s+at \S+\.rs:\d+\.?")


def _one_line(exc: zenoh.ZError) -> str:
    """zenoh's message on one line (some span several, with a caret under the input) and
    without the location in zenoh's own sources: a process's error stays one line."""
    text = _SOURCE_LOCATION.sub("", str(exc))
    return " ".join(part.strip() for part in text.splitlines() if part.strip())


def _insert(config: zenoh.Config, key: str, value: Any) -> None:
    try:
        config.insert_json5(key, json.dumps(value))
    except zenoh.ZError as exc:
        raise ConfigError(f"zenoh config {key} = {value!r}: {_one_line(exc)}") from exc


def build_zenoh_config(
    *,
    connect: Sequence[str] = (),
    listen: Sequence[str] = (),
    mode: Mode = "peer",
    config_file: str | Path | None = None,
    multicast_scouting: bool | None = None,
) -> zenoh.Config:
    """A ``zenoh.Config`` from a file (optional) plus explicit overrides; see the module doc."""
    connect = _check_endpoints("connect", connect)
    listen = _check_endpoints("listen", listen)
    if mode not in ("peer", "client", "router"):
        raise ConfigError(f"zenoh mode: expected peer, client or router, got {mode!r}")
    if mode == "client" and listen:
        raise ConfigError("zenoh mode client cannot listen; give connect endpoints instead")
    if config_file is not None:
        path = Path(config_file)
        if not path.is_file():
            raise ConfigError(f"zenoh config file {path}: not found")
        try:
            config = zenoh.Config.from_file(str(path))
        except zenoh.ZError as exc:
            raise ConfigError(f"zenoh config file {path}: {_one_line(exc)}") from exc
    else:
        config = zenoh.Config()
    _insert(config, "mode", mode)
    if connect:
        _insert(config, "connect/endpoints", connect)
    if listen:
        _insert(config, "listen/endpoints", listen)
    scouting = multicast_scouting if multicast_scouting is not None else not (connect or listen)
    _insert(config, "scouting/multicast/enabled", scouting)
    return config


@contextlib.contextmanager
def translated(what: str) -> Iterator[None]:
    """Around zenoh calls: zenoh's ``ZError`` comes out as ``ZenohError("{what}: ...")``."""
    try:
        yield
    except zenoh.ZError as exc:
        raise ZenohError(f"{what}: {_one_line(exc)}") from exc


def describe(config: zenoh.Config) -> str:
    """``mode client, connect tcp/...``: what a session was asked to do, for its errors."""
    parts = []
    for key, name in (
        ("mode", "mode"),
        ("connect/endpoints", "connect"),
        ("listen/endpoints", "listen"),
    ):
        with contextlib.suppress(zenoh.ZError, ValueError):
            value = json.loads(config.get_json(key))
            if isinstance(value, list) and value:  # zenoh's defaults are per-mode dicts
                parts.append(f"{name} {', '.join(map(str, value))}")
            elif isinstance(value, str):
                parts.append(f"{name} {value}")
    return ", ".join(parts)


def open_session(config: zenoh.Config) -> zenoh.Session:
    """``zenoh.open(config)``; ``ZenohError`` naming the mode and endpoints if it fails."""
    with translated(f"cannot open a zenoh session ({describe(config)})"):
        return zenoh.open(config)


def declare_publisher(session: Any, key: str, **options: Any) -> Any:
    """``session.declare_publisher(key, **options)``; ``ZenohError`` naming ``key``."""
    with translated(f"cannot declare a zenoh publisher on {key!r}"):
        return session.declare_publisher(key, **options)


def declare_subscriber(session: Any, key: str, handler: Callable[[Any], None]) -> Any:
    """``session.declare_subscriber(key, handler)``; ``ZenohError`` naming ``key``."""
    with translated(f"cannot declare a zenoh subscriber on {key!r}"):
        return session.declare_subscriber(key, handler)


def put(publisher: Any, payload: bytes, key: str) -> None:
    """``publisher.put(payload)``; ``ZenohError`` naming ``key``."""
    with translated(f"zenoh put on {key!r} failed"):
        publisher.put(payload)


def undeclare(entity: Any) -> None:
    """Undeclare a publisher or subscriber; ``ZenohError`` (e.g. its session is closed)."""
    with translated("zenoh undeclare failed"):
        entity.undeclare()


def close_session(session: Any) -> None:
    """``session.close()``; ``ZenohError`` on a session that is already broken."""
    with translated("closing the zenoh session failed"):
        session.close()


def connected(session: Any) -> tuple[int, int]:
    """(routers, peers) the session is connected to; ``ZenohError`` on a session going down."""
    with translated("zenoh session info failed"):
        return len(list(session.info.routers_zid())), len(list(session.info.peers_zid()))


class ZenohSettings(BaseSettings):
    """zenoh options from ``HRC_ZENOH_*`` for processes that have no settings class of their own."""

    model_config = SettingsConfigDict(env_prefix="HRC_ZENOH_", extra="ignore", frozen=True)

    mode: Mode = "peer"
    connect: Annotated[list[str], NoDecode] = Field(default_factory=list)
    listen: Annotated[list[str], NoDecode] = Field(default_factory=list)
    config: Path | None = None
    multicast_scouting: bool | None = None

    @field_validator("connect", "listen", mode="before")
    @classmethod
    def _comma_separated(cls, value: Any) -> Any:
        return split_comma_list(value)

    @model_validator(mode="after")
    def _one_direction(self) -> ZenohSettings:
        if problem := listen_or_connect(self.listen, self.connect):
            raise ValueError(problem)
        return self

    def build(self) -> zenoh.Config:
        return build_zenoh_config(
            connect=self.connect,
            listen=self.listen,
            mode=self.mode,
            config_file=self.config,
            multicast_scouting=self.multicast_scouting,
        )


def zenoh_settings(**overrides: Any) -> ZenohSettings:
    """``ZenohSettings`` from the environment with explicit ``overrides`` (flags) on top.

    ``None`` overrides are ignored (a flag not given); invalid values are ``ConfigError``.
    """
    given = {k: v for k, v in overrides.items() if v is not None}
    try:
        return ZenohSettings(**given)
    except ValidationError as exc:
        problems = "; ".join(
            f"{'.'.join(map(str, e['loc']))}: {e['msg']}" for e in exc.errors()[:5]
        )
        raise ConfigError(f"zenoh settings (flags or HRC_ZENOH_*): {problems}") from None
