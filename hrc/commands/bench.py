"""``hrc bench TARGET [ARGS...]``: benchmarks that print their numbers (table, or ``--json``).

Each target module owns its own arguments: ``hrc bench cloud --help``. A target's module is
imported only when it runs (``hrc`` registers every command at start, and ``hrc cloud`` never
imports a benchmark: the cloud image carries none).
"""

from __future__ import annotations

import argparse
import importlib
from collections.abc import Callable

#: the targets whose module is imported below by name, in ``_main_of``
IMPORTED = ("cloud", "dashboard", "fleet", "replicas")
#: target -> module with ``main(argv: list[str]) -> int``
TARGETS = {
    "detection": "hrc.benchmarks.detection",
    "e2e": "hrc.benchmarks.e2e",
    "edge": "edge.benchmarks.runtime",
    "live": "edge.benchmarks.live",
    "models": "edge.train.bench",
    "preprocess": "edge.benchmarks.preprocess",
    "profile": "edge.train.profile",
    "reaction": "hrc.benchmarks.reaction",
    "twin": "edge.twin.bench",
}


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("bench", help="run a benchmark and print its numbers")
    p.add_argument("target", choices=sorted([*IMPORTED, *TARGETS]))
    p.add_argument("args", nargs=argparse.REMAINDER, help="the target's own arguments")
    p.set_defaults(func=_run)


def _main_of(target: str) -> Callable[[list[str]], int]:
    if target == "cloud":
        from hrc.benchmarks import cloud

        return cloud.main
    if target == "dashboard":
        from hrc.benchmarks import dashboard

        return dashboard.main
    if target == "fleet":
        from hrc.benchmarks import fleet

        return fleet.main
    if target == "replicas":
        from hrc.benchmarks import replicas

        return replicas.main
    return importlib.import_module(TARGETS[target]).main


def _run(args: argparse.Namespace) -> int:
    return int(_main_of(args.target)(list(args.args)) or 0)
