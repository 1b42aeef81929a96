"""``hrc cloud [--host H] [--port P] [--dev]``: the cloud decision service (docs/cloud.md)."""

from __future__ import annotations

import argparse


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "cloud",
        help="run the cloud decision service (REST /v1)",
        description="Serve /v1 (predictions in, robot instructions out). Settings from "
        "HRC_CLOUD_* and HRC_DATABASE_URL; tokens from HRC_CLOUD_TOKENS_FILE. "
        "Prints HRC_CLOUD_URL=<url> when ready (and HRC_DEV_TOKEN=<token> with --dev).",
    )
    p.add_argument("--host", help="address to listen on (default HRC_CLOUD_HOST or 127.0.0.1)")
    p.add_argument("--port", type=int, help="port (default HRC_CLOUD_PORT or 8080; 0 = any)")
    p.add_argument(
        "--dev",
        action="store_true",
        help="development: accept one admin token (HRC_CLOUD_DEV_TOKEN, or a new one), "
        "printed once as HRC_DEV_TOKEN=<token>",
    )
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    from cloud.serve import run
    from cloud.settings import get_settings

    settings = get_settings()
    update = {k: v for k, v in (("host", args.host), ("port", args.port)) if v is not None}
    if update:
        settings = settings.model_copy(update=update)
    return run(settings, dev=args.dev)
