"""``hrc bench TARGET [ARGS...]``: benchmarks that print their numbers (table, or ``--json``).

Each target module owns its own arguments: ``hrc bench cloud --help``. A target's module is
imported only when it runs (most pull in heavy packages), by a plain import statement, so
grep and the layering test see every one.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable

#: The targets, as typed on the command line.
TARGETS = (
    "cloud",
    "dashboard",
    "detection",
    "e2e",
    "edge",
    "fleet",
    "live",
    "models",
    "preprocess",
    "profile",
    "reaction",
    "replicas",
    "twin",
)

Main = Callable[[list[str]], int]


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("bench", help="run a benchmark and print its numbers")
    p.add_argument("target", choices=TARGETS, help="what to measure (docs/performance.md)")
    p.add_argument("args", nargs=argparse.REMAINDER, help="the target's own arguments")
    p.set_defaults(func=_run)


def target_main(target: str) -> Main:
    """The ``main(argv) -> int`` of ``target`` (one of ``TARGETS``), its module imported now."""
    match target:
        case "cloud":
            from hrc.benchmarks import cloud as module
        case "dashboard":
            from hrc.benchmarks import dashboard as module
        case "detection":
            from hrc.benchmarks import detection as module
        case "e2e":
            from hrc.benchmarks import e2e as module
        case "edge":
            from hrc.benchmarks import edge as module
        case "fleet":
            from hrc.benchmarks import fleet as module
        case "live":
            from hrc.benchmarks import live as module
        case "models":
            from hrc.benchmarks import models as module
        case "preprocess":
            from hrc.benchmarks import preprocess as module
        case "profile":
            from hrc.benchmarks import profile as module
        case "reaction":
            from hrc.benchmarks import reaction as module
        case "replicas":
            from hrc.benchmarks import replicas as module
        case "twin":
            from hrc.benchmarks import twin as module
        case _:
            raise ValueError(f"no benchmark {target!r}; the targets are {', '.join(TARGETS)}")
    return module.main


def _run(args: argparse.Namespace) -> int:
    return int(target_main(args.target)(list(args.args)) or 0)
