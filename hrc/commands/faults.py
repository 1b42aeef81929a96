"""``hrc faults``: the fault-injection suite (``hrc.faults``): real processes on loopback, one
fault per scenario, measured. Prints a table, or one JSON record per scenario with
``--json`` (``name``, ``expected``, ``measured``, ``passed``); exits 1 if any failed."""

from __future__ import annotations

import argparse
from pathlib import Path


def register(sub: argparse._SubParsersAction) -> None:
    try:
        from hrc.faults.scenarios import SCENARIOS

        names: list[str] | None = sorted(SCENARIOS)
    except ImportError:  # the cloud image has no edge/: the suite cannot run there, hrc must
        names = None
    p = sub.add_parser("faults", help="run the fault-injection suite and print what it measured")
    p.add_argument("--json", action="store_true", help="one JSON record per line")
    p.add_argument(
        "--quick", action="store_true", help="shorter outages and fewer inputs (make test)"
    )
    p.add_argument("--only", action="append", choices=names, help="run only this scenario")
    p.add_argument("--models", type=Path, help="model directory (default: built under --var)")
    p.add_argument("--var", type=Path, default=Path("var/faults"), help="logs and state")
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    import json
    import shutil
    import sys
    import time

    from hrc.demo import DemoOptions, ensure_models
    from hrc.faults.scenarios import SCENARIOS, run_scenario

    models = args.models or ensure_models(DemoOptions(var=args.var), sys.stderr)
    root = args.var / time.strftime("run-%Y%m%dT%H%M%S")
    names = args.only or list(SCENARIOS)
    failed = 0
    if not args.json:
        print(f"hrc faults: {len(names)} scenarios, logs in {root}", flush=True)
    for name in names:
        record = run_scenario(name, root, models, quick=args.quick)
        failed += not record.passed
        if args.json:
            print(json.dumps(record.as_dict()), flush=True)
        else:
            measured = ", ".join(f"{k}={v}" for k, v in record.measured.items())
            verdict = "PASS" if record.passed else "FAIL"
            print(f"{verdict} {record.name}: {measured}\n     expected: {record.expected}")
    if not failed and args.models is None:
        shutil.rmtree(root, ignore_errors=True)  # logs are kept when something failed
    return 1 if failed else 0
