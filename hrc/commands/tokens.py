"""``hrc tokens new``: add a bearer token to the cloud's tokens file (docs/deploy.md).

    hrc tokens new --role edge --cell cell-1 --name edge-1 --edge-id edge-1 \\
        --file secrets/tokens.json > secrets/edge-1.token

The clear token is printed once on stdout (nothing else goes there, so it can be redirected
into the edge's secret file); its ``sha256:`` digest is what the tokens file keeps.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("tokens", help="manage the cloud's bearer tokens file")
    actions = p.add_subparsers(dest="action", required=True, metavar="ACTION")
    new = actions.add_parser(
        "new",
        help="add a new token; print it once",
        description="Add an entry with a fresh random token to the tokens file (created when "
        "missing; only the token's sha256 digest is written) and print the token once.",
    )
    new.add_argument("--file", required=True, type=Path, help="tokens file (JSON)")
    new.add_argument(
        "--role",
        required=True,
        choices=["admin", "edge", "robot", "metrics"],
        help="what the token may do (metrics: read /metrics only, for Prometheus)",
    )
    new.add_argument(
        "--cell",
        action="append",
        dest="cells",
        metavar="CELL",
        help="a cell the token may use (repeat; robot tokens need one)",
    )
    new.add_argument("--name", help="a name for logs and audit (unique in the file)")
    new.add_argument(
        "--edge-id",
        dest="edge_id",
        metavar="EDGE_ID",
        help="edge tokens: the only edge_id its predictions may carry (a token "
        "bound to its sender)",
    )
    # Each further TokenEntry field is one more option here, named like the field.
    new.set_defaults(func=_new)


def _new(args: argparse.Namespace) -> int:
    from cloud.auth import TokenEntry
    from cloud.tokens_file import new_token

    # Every TokenEntry field that has an option of the same name is passed on.
    fields = {
        name: getattr(args, name)
        for name in TokenEntry.model_fields
        if name != "token" and getattr(args, name, None) is not None
    }
    token = new_token(args.file, **fields)
    print(token, flush=True)
    cells = ", ".join(args.cells or []) or "every cell"
    bound = f", edge id {args.edge_id}" if args.edge_id else ""
    print(
        f"hrc tokens: added a token with role {args.role} ({cells}{bound}) to {args.file}; "
        "the token above is shown only now",
        file=sys.stderr,
    )
    return 0
