"""``hrc incidents``: the edge's incident files (docs/incidents.md).

    hrc incidents list [--dir DIR] [--json]
    hrc incidents show NAME [--dir DIR] [--around S] [--json]
    hrc incidents export NAME --to PATH [--dir DIR]

NAME is a file name, a unique prefix of one (its time stamp) or a path. The directory is the
edge's: ``--dir``, else ``HRC_INCIDENTS_DIR``, else ``incidents`` beside ``HRC_SPOOL``, else
``var/edge/incidents`` (the edge's default).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("incidents", help="list, show and export the edge's incident files")
    actions = p.add_subparsers(dest="action", required=True, metavar="ACTION")
    listing = actions.add_parser("list", help="every incident: time, cell, trigger, duration")
    show = actions.add_parser("show", help="one incident: its trigger and the messages around it")
    show.add_argument("name", metavar="NAME", help="file name, unique prefix, or path")
    show.add_argument(
        "--around",
        type=float,
        default=2.0,
        metavar="S",
        help="show the messages within S seconds of the trigger (default 2)",
    )
    export = actions.add_parser("export", help="copy one incident file out")
    export.add_argument("name", metavar="NAME", help="file name, unique prefix, or path")
    export.add_argument(
        "--to", required=True, type=Path, metavar="PATH", help="a directory or a file name"
    )
    for q in (listing, show, export):
        q.add_argument(
            "--dir",
            type=Path,
            metavar="DIR",
            help="the incident directory (default: HRC_INCIDENTS_DIR, else beside HRC_SPOOL, "
            "else var/edge/incidents)",
        )
    for q in (listing, show):
        q.add_argument("--json", action="store_true", help="print JSON instead of text")
    listing.set_defaults(func=_list)
    show.set_defaults(func=_show)
    export.set_defaults(func=_export)


def directory(given: Path | None) -> Path:
    """The incident directory as the edge's settings would choose it."""
    if given is not None:
        return given
    if os.environ.get("HRC_INCIDENTS_DIR"):
        return Path(os.environ["HRC_INCIDENTS_DIR"])
    spool = Path(os.environ.get("HRC_SPOOL") or "var/edge/spool")
    return spool.parent / "incidents"


def _list(args: argparse.Namespace) -> int:
    from edge.incidents.store import list_incidents

    where = directory(args.dir)
    infos, problems = list_incidents(where)
    if args.json:
        print(json.dumps({"incidents": [i.to_json() for i in infos], "unreadable": problems}))
        return 0
    if not infos:
        print(f"no incidents in {where}")
    else:
        print(f"{'time (UTC)':<26} {'cell':<14} {'trigger':<30} {'duration':>9}  file")
        for info in infos:
            row = info.to_json()
            trigger = f"{info.trigger}: {info.reason}" + (" (truncated)" if info.truncated else "")
            print(
                f"{row['trigger_at'][:23]:<26} {info.cell:<14} {trigger:<30} "
                f"{info.duration_s:>8.1f}s  {info.path.name}"
            )
    for problem in problems:
        print(f"unreadable: {problem}")
    return 0


def _resolve(args: argparse.Namespace) -> Path | None:
    from edge.incidents.store import resolve

    try:
        return resolve(directory(args.dir), args.name)
    except FileNotFoundError as exc:
        print(f"hrc incidents: {exc}", file=sys.stderr)
        return None


def _show(args: argparse.Namespace) -> int:
    from edge.incidents.store import summary

    path = _resolve(args)
    if path is None:
        return 1
    info = summary(path, args.around)
    if args.json:
        print(json.dumps(info))
        return 0
    print(f"{path}")
    print(
        f"cell {info['cell']} (edge {info['edge_id']}), trigger {info['trigger']}: "
        f"{info['reason']} at {info['trigger_at']}, {info['duration_s']} s recorded"
        + (" (truncated)" if info["truncated"] else "")
    )
    for topic, count in info["channels"].items():
        print(f"  {topic}: {count} messages, schema {info['schemas'].get(topic, '-')}")
    print(f"messages within {args.around:g} s of the trigger:")
    for m in info["around"]:
        print(f"  {m['t']:+8.3f} s  {m['what']}")
    return 0


def _export(args: argparse.Namespace) -> int:
    from edge.incidents.store import export

    path = _resolve(args)
    if path is None:
        return 1
    print(export(path, args.to))
    return 0
