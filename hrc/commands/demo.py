"""``hrc demo``: cloud, edge and a replayed twin cell (or a synthetic one and the NTU clip),
instructions printed live with the recording's truth.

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
        "models/ when complete, else on untrained models built on first run) and the cell: "
        "a scripted digital-twin recording (2 cameras + robot telemetry) replayed in a loop, "
        "or with --source synthetic a synthetic cell and the NTU RGB+D clip; print the cell's "
        "instructions (with the recording's truth) until Ctrl-C. Port 0 picks a free port.",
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
    p.add_argument(
        "--rebuild-models",
        action="store_true",
        default=None,
        help="build the untrained models in VAR/models again, even when they are there",
    )
    p.add_argument("--cloud-port", type=int, help="default 8080")
    p.add_argument("--zenoh-port", type=int, help="default 7447")
    p.add_argument("--edge-http-port", type=int, help="default 9107")
    p.add_argument("--stride", type=int, help="frames between ticks per camera (default 15)")
    p.add_argument(
        "--source",
        choices=["twin", "synthetic"],
        help="the cell: twin (default; a scripted twin recording replayed in a loop, rendered "
        "into VAR/twin on first run; synthetic if it cannot render) or synthetic",
    )
    p.add_argument(
        "--recording", type=Path, help="replay this twin recording (MCAP) instead of the demo's"
    )
    p.add_argument(
        "--rebuild-recording",
        action="store_true",
        default=None,
        help="render the demo's twin recording again",
    )
    p.add_argument(
        "--ntu",
        type=Path,
        help="NTU .skeleton file as one more camera (default: ../shared/data/ntu's clip with "
        "the synthetic cell; none with the twin)",
    )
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
