"""``hrc demo``: cloud, edge, a synthetic cell and the real NTU clip, instructions printed live.

See ``hrc/demo.py`` and docs/demo.md. Ctrl-C stops every child process cleanly.
"""

from __future__ import annotations

import argparse
from pathlib import Path


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "demo",
        help="run the whole system locally and print the robot instructions",
        description="Start hrc cloud --dev (SQLite), hrc edge (on the repository's trained "
        "models/ when complete, else on untrained models built on first run), a synthetic "
        "cell (2 cameras + robot) and the NTU RGB+D clip as a third camera; print the cell's "
        "instructions until Ctrl-C. Port 0 picks a free port.",
    )
    p.add_argument("--var", type=Path, help="state directory (default var/demo)")
    p.add_argument(
        "--models",
        type=Path,
        help="run on this model directory as it is (default: the repository's models/ if it "
        "is a complete trained set, else untrained ones built into VAR/models)",
    )
    p.add_argument("--variant", help="untrained fusion and safety variant (default tiny)")
    p.add_argument("--contact-variant", help="untrained contact variant (default tiny)")
    p.add_argument("--rebuild-models", action="store_true", default=None)
    p.add_argument("--cloud-port", type=int, help="default 8080")
    p.add_argument("--zenoh-port", type=int, help="default 7447")
    p.add_argument("--edge-http-port", type=int, help="default 9107")
    p.add_argument("--stride", type=int, help="frames between ticks per camera (default 15)")
    p.add_argument("--ntu", type=Path, help="NTU .skeleton file (default: ../shared/data/ntu)")
    p.add_argument(
        "--live",
        action="store_true",
        default=None,
        help="turn on the edge's live view (/live: frames, skeletons, crops, telemetry) and "
        "print its address",
    )
    p.add_argument(
        "--duration", type=float, help="stop after S seconds; exit 0 if instructions flowed"
    )
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    from hrc.demo import DemoOptions, run_demo

    fields = DemoOptions.__dataclass_fields__
    given = {k: v for k, v in vars(args).items() if k in fields and v is not None}
    return run_demo(DemoOptions(**given))
