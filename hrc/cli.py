"""``hrc``: one thin command line over the library functions.

Each sub-command lives in ``hrc/commands/<name>.py`` with ``register(subparsers)``; a module
imports its heavy dependencies (torch, onnxruntime, zenoh, fastapi) inside its handler, so
``hrc cloud`` never pays for torch and ``hrc edge`` never imports it.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

from shared.errors import HrcError

COMMANDS = (
    "demo",
    "cloud",
    "edge",
    "sim",
    "twin",
    "export",
    "train",
    "study",
    "eval",
    "bench",
    "calibrate",
    "tokens",
    "faults",
    "models",
    "opcua",
    "incidents",
)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="hrc", description="Proactive, safe human-robot collaboration: edge and cloud."
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name in COMMANDS:
        importlib.import_module(f"hrc.commands.{name}").register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except HrcError as exc:
        print(f"hrc {args.command}: {type(exc).__name__}: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        return 130
