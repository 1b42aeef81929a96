"""``hrc bench TARGET [ARGS...]``: benchmarks that print their numbers (table, or ``--json``).

Each target module owns its own arguments: ``hrc bench cloud --help``.
"""

from __future__ import annotations

import argparse
import importlib

#: target -> module with ``main(argv: list[str]) -> int``
TARGETS = {
    "cloud": "cloud.bench",
    "dashboard": "cloud.dashboard.bench",
    "detection": "hrc.benchmarks.detection",
    "e2e": "hrc.benchmarks.e2e",
    "edge": "hrc.benchmarks.edge",
    "fleet": "cloud.bench_fleet",
    "live": "hrc.benchmarks.live",
    "models": "edge.train.bench",
    "preprocess": "hrc.benchmarks.preprocess",
    "profile": "edge.train.profile",
    "reaction": "hrc.benchmarks.reaction",
    "replicas": "cloud.replicas_bench",
    "twin": "hrc.benchmarks.twin",
}


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("bench", help="run a benchmark and print its numbers")
    p.add_argument("target", choices=sorted(TARGETS))
    p.add_argument("args", nargs=argparse.REMAINDER, help="the target's own arguments")
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    return int(importlib.import_module(TARGETS[args.target]).main(list(args.args)) or 0)
