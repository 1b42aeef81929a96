"""``hrc calibrate FILE.skeleton``: fit P1 eq. (9) and P2 eq. (7)-(8) on an NTU RGB+D clip's
3D joints and their pixels, and print the held-out pixel errors (docs/preprocessing.md).

Library: ``edge.preprocess.fitting.ntu_projection_report`` (the fit), ``edge.sources.ntu``
(the reader).
"""

from __future__ import annotations

import argparse
from pathlib import Path


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "calibrate",
        help="fit the projections on an NTU .skeleton file and print the held-out errors",
    )
    p.add_argument("skeleton", type=Path, help="an NTU RGB+D .skeleton file")
    p.add_argument(
        "--fit-fraction", type=float, default=0.5, help="share of frames to fit on (default 0.5)"
    )
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    from edge.preprocess.fitting import ntu_projection_report
    from edge.sources.ntu import read_ntu_skeleton

    frames = read_ntu_skeleton(args.skeleton)
    print(ntu_projection_report(frames, args.skeleton.name, fit_fraction=args.fit_fraction))
    return 0
