"""The zenoh flags of every command that opens a zenoh session (``hrc edge``, ``hrc sim``).

``add_zenoh_options(parser)`` adds ``--zenoh-connect``, ``--zenoh-listen`` (one or the other:
the listen-or-connect rule, ``edge.zenoh_config.listen_or_connect``, which the settings
``ZenohSettings`` and ``EdgeSettings`` apply to ``HRC_ZENOH_*`` and flags together),
``--zenoh-mode`` and ``--zenoh-config``, under one "zenoh" heading. Their destinations are
``zenoh_connect``, ``zenoh_listen``, ``zenoh_mode`` and ``zenoh_config``; a flag not given is
None, so the ``HRC_`` environment (or the default) applies. Imports nothing of edge/:
``hrc`` parses its flags where edge/ is not installed.
"""

from __future__ import annotations

import argparse
from pathlib import Path

__all__ = ["ZENOH_DESTS", "add_zenoh_options", "zenoh_options"]

#: The attributes ``add_zenoh_options`` sets on the parsed namespace.
ZENOH_DESTS = ("zenoh_connect", "zenoh_listen", "zenoh_mode", "zenoh_config")


def add_zenoh_options(parser: argparse.ArgumentParser) -> None:
    """Add the zenoh flags to ``parser`` (see the module doc)."""
    group = parser.add_argument_group(
        "zenoh", "endpoints: connect or listen, not both; neither: multicast scouting"
    )
    direction = group.add_mutually_exclusive_group()
    direction.add_argument(
        "--zenoh-connect",
        action="append",
        metavar="EP",
        help="endpoint to connect to, e.g. tcp/host:7447 (repeat, or comma-separate; "
        "env HRC_ZENOH_CONNECT)",
    )
    direction.add_argument(
        "--zenoh-listen",
        action="append",
        metavar="EP",
        help="endpoint to listen on, e.g. tcp/0.0.0.0:7447 (repeat, or comma-separate; "
        "env HRC_ZENOH_LISTEN)",
    )
    group.add_argument(
        "--zenoh-mode",
        choices=["peer", "client", "router"],
        help="zenoh session mode (default peer; a client cannot listen; env HRC_ZENOH_MODE)",
    )
    group.add_argument(
        "--zenoh-config",
        type=Path,
        metavar="FILE",
        help="zenoh JSON5 config file; the flags above override it (env HRC_ZENOH_CONFIG)",
    )


def zenoh_options(args: argparse.Namespace) -> dict[str, list[str] | str | Path | None]:
    """The zenoh flags of ``args`` by destination, endpoint lists split at commas
    (``--zenoh-connect a,b`` as well as repeated flags); None for a flag not given."""
    out: dict[str, list[str] | str | Path | None] = {k: getattr(args, k) for k in ZENOH_DESTS}
    for key in ("zenoh_connect", "zenoh_listen"):
        value = out[key]
        if isinstance(value, list):
            out[key] = [part.strip() for v in value for part in v.split(",") if part.strip()]
    return out
