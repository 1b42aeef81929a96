"""``hrc opcua serve | add-user``: the OPC UA server for PLCs (docs/opcua.md).

``serve`` combines the cloud's instruction and the edge's guard per cell; without ``--dev``
it needs the server's certificate and key and a user file (Basic256Sha256 SignAndEncrypt,
user name and password) and refuses to start otherwise. ``add-user`` writes a user file.
"""

from __future__ import annotations

import argparse
import getpass
import os
import sys
from pathlib import Path

from hrc.commands.zenoh_options import add_zenoh_options, zenoh_options


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "opcua",
        help="OPC UA server for PLCs: the cloud's instruction and the edge's guard per cell",
        description="An OPC UA server next to the robot (needs the opcua extra; docs/opcua.md).",
    )
    actions = p.add_subparsers(dest="action", required=True, metavar="ACTION")
    s = actions.add_parser(
        "serve",
        help="serve the cells' variables",
        description="Serve one object per cell (namespace urn:hrc:opcua). Prints "
        "HRC_OPCUA_ENDPOINT=<url> when ready.",
    )
    s.add_argument("--cell", action="append", required=True, help="a cell to serve (repeat)")
    s.add_argument(
        "--cloud-url",
        default=os.environ.get("HRC_CLOUD_URL"),
        help="the cloud's base URL (env HRC_CLOUD_URL)",
    )
    s.add_argument(
        "--cloud-token-file",
        type=Path,
        help="file holding the robot token (else env HRC_CLOUD_TOKEN)",
    )
    s.add_argument(
        "--endpoint",
        default="opc.tcp://0.0.0.0:4840/hrc/",
        help="the OPC UA endpoint to listen on (default opc.tcp://0.0.0.0:4840/hrc/)",
    )
    s.add_argument(
        "--dev",
        action="store_true",
        help="development: no security, anonymous access (never on a plant network)",
    )
    s.add_argument("--cert", type=Path, help="the server's certificate (DER or PEM)")
    s.add_argument("--key", type=Path, help="the server's private key (PEM)")
    s.add_argument("--users", type=Path, help="the user file (hrc opcua add-user)")
    s.add_argument(
        "--trust",
        type=Path,
        metavar="DIR",
        help="accept only client application certificates in DIR (default: any)",
    )
    s.add_argument(
        "--application-uri",
        default="urn:hrc:opcua:server",
        help="the server's application URI (the certificate's subjectAltName URI)",
    )
    s.add_argument("--period", type=float, default=0.1, help="update cycle in seconds (0.1)")
    s.add_argument(
        "--stale-after",
        type=float,
        default=2.0,
        help="the longest an instruction holds without a newer answer (s, 2.0)",
    )
    s.add_argument("--wait", type=float, default=10.0, help="the long-poll's wait (s, 10)")
    s.add_argument(
        "--guard-max-valid-for",
        type=float,
        default=1.0,
        help="cap on how long one guard message holds (s, 1.0)",
    )
    s.add_argument(
        "--edge",
        action="append",
        dest="edges",
        help="an edge id the guard must hear (repeat; default: every edge heard)",
    )
    add_zenoh_options(s)
    s.set_defaults(func=_serve)
    u = actions.add_parser(
        "add-user",
        help="add or replace a user in a user file (password from stdin or a prompt)",
        description="Writes a PBKDF2 hash, never the password; the file is created 0600.",
    )
    u.add_argument("file", type=Path, help="the user file")
    u.add_argument("name", help="the user name")
    u.set_defaults(func=_add_user)


def _token(args: argparse.Namespace) -> str:
    from hrc.opcua.errors import OpcuaError

    if args.cloud_token_file is not None:
        try:
            return args.cloud_token_file.read_text(encoding="utf-8").strip()
        except OSError as exc:
            raise OpcuaError(f"{args.cloud_token_file}: {exc.strerror}") from None
    token = os.environ.get("HRC_CLOUD_TOKEN")
    if not token:
        raise OpcuaError("no cloud token: --cloud-token-file or HRC_CLOUD_TOKEN")
    return token


def _serve(args: argparse.Namespace) -> int:
    from hrc.opcua.errors import OpcuaError
    from shared.extras import require_extra

    if not args.dev and (args.cert is None or args.key is None or args.users is None):
        raise OpcuaError(
            "production mode needs --cert, --key and --users (Basic256Sha256 SignAndEncrypt "
            "and user login); only --dev runs without security"
        )
    if not args.cloud_url:
        raise OpcuaError("no cloud URL: --cloud-url or HRC_CLOUD_URL")
    for flag, value, high in (
        ("--period", args.period, 5.0),
        ("--stale-after", args.stale_after, 60.0),
        ("--wait", args.wait, 30.0),
        ("--guard-max-valid-for", args.guard_max_valid_for, 5.0),
    ):
        if not 0 < value <= high:  # NaN fails too
            raise OpcuaError(f"{flag} {value}: expected seconds in (0, {high:g}]")
    require_extra("asyncua", "opcua", "hrc opcua")
    from edge.zenoh_config import zenoh_settings
    from hrc.opcua.server import ServerConfig, serve

    zenoh = zenoh_settings(**{k.removeprefix("zenoh_"): v for k, v in zenoh_options(args).items()})
    config = ServerConfig(
        cells=args.cell,
        cloud_url=args.cloud_url,
        cloud_token=_token(args),
        endpoint=args.endpoint,
        dev=args.dev,
        cert=args.cert,
        key=args.key,
        users=args.users,
        trust=args.trust,
        application_uri=args.application_uri,
        period=args.period,
        stale_after=args.stale_after,
        wait=args.wait,
        guard_max_valid_for=args.guard_max_valid_for,
        edges=args.edges,
        zenoh_config=zenoh.build(),
    )
    return serve(config)


def _add_user(args: argparse.Namespace) -> int:
    from hrc.opcua.users import add_user

    if sys.stdin.isatty():
        password = getpass.getpass(f"password for {args.name}: ")
    else:
        password = sys.stdin.readline().rstrip("\n")
    add_user(args.file, args.name, password)
    print(f"hrc opcua: {args.name} in {args.file}")
    return 0
