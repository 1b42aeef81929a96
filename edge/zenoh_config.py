"""The one place that turns endpoints and options into a ``zenoh.Config`` and opens a session.

Used by every process that talks zenoh (``hrc edge``, ``hrc sim``, tests). Inputs, in the order
they are applied (later wins):

1. a JSON5 config file (``config_file``), or zenoh's defaults;
2. ``mode`` (``peer``, ``client`` or ``router``);
3. explicit ``listen`` / ``connect`` endpoints (``tcp/10.0.0.5:7447``, ``udp/...``, ...);
4. multicast scouting: off whenever endpoints are given (a deployment names its peers;
   tests on a shared machine must never find each other's sessions), on otherwise, unless
   ``multicast_scouting`` says otherwise.

``ZenohSettings`` reads the same options from ``HRC_ZENOH_MODE``, ``HRC_ZENOH_CONNECT``,
``HRC_ZENOH_LISTEN`` (comma-separated), ``HRC_ZENOH_CONFIG`` and
``HRC_ZENOH_MULTICAST_SCOUTING`` for processes without settings of their own (``hrc sim``).
zenoh's own ``ZError`` never escapes: bad options are ``ConfigError``, a session that cannot
be opened is ``ZenohError`` (the cause kept).
"""

from __future__ import annotations

import json
import re
from collections.abc import Sequence
from pathlib import Path
from typing import Annotated, Any, Literal

import zenoh
from pydantic import Field, ValidationError, field_validator
from pydantic_settings import BaseSettings, NoDecode, SettingsConfigDict

from edge.errors import ConfigError, ZenohError
from edge.settings import split_comma_list

__all__ = [
    "Mode",
    "ZenohSettings",
    "build_zenoh_config",
    "open_session",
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


def _insert(config: zenoh.Config, key: str, value: Any) -> None:
    try:
        config.insert_json5(key, json.dumps(value))
    except zenoh.ZError as exc:
        raise ConfigError(f"zenoh config {key} = {value!r}: {exc}") from exc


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
            raise ConfigError(f"zenoh config file {path}: {exc}") from exc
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


def open_session(config: zenoh.Config) -> zenoh.Session:
    """``zenoh.open(config)``, with zenoh's error translated to ``ZenohError``."""
    try:
        return zenoh.open(config)
    except zenoh.ZError as exc:
        raise ZenohError(f"cannot open a zenoh session: {exc}") from exc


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
