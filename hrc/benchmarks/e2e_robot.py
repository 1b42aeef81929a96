"""The benchmark's robot controller: a child process that long-polls one cell with the real
``shared.robot_client.RobotClient`` and writes one JSON line per instruction it receives.

    python -m hrc.benchmarks.e2e_robot --cloud-url URL --cell C --out FILE  (token: HRC_CLOUD_TOKEN)

Each line: ``{"t": wall-clock seconds when next() returned, "seq", "command", "reason",
"local", "cameras": {camera: prediction id}}``. It runs in its own process so that its CPU
is measured apart from the benchmark's, like a robot controller on its own box. SIGINT or
SIGTERM ends it (exit 0).
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import sys
import time


def main(argv: list[str]) -> int:
    from shared.robot_client import RobotClient

    p = argparse.ArgumentParser(prog="python -m hrc.benchmarks.e2e_robot")
    p.add_argument("--cloud-url", required=True)
    p.add_argument("--cell", required=True)
    p.add_argument("--out", required=True)
    p.add_argument("--wait", type=float, default=5.0, help="long-poll wait (s)")
    args = p.parse_args(argv)
    stopping = []
    signal.signal(signal.SIGTERM, lambda *_: stopping.append(1))
    token = os.environ["HRC_CLOUD_TOKEN"]
    with (
        open(args.out, "w", encoding="utf-8") as out,
        RobotClient(args.cloud_url, token, args.cell, wait=args.wait) as client,
    ):
        print("HRC_ROBOT_READY=1", flush=True)
        try:
            while not stopping:
                ins = client.next()
                got = time.time()
                cams = {c: s.prediction_id for c, s in ins.basis.cameras.items() if s.prediction_id}
                line = {
                    "t": got,
                    "seq": ins.seq,
                    "command": ins.command.kind.value,
                    "reason": ins.basis.reason.value,
                    "local": client.last_was_local,
                    "cameras": cams,
                }
                out.write(json.dumps(line) + "\n")
                out.flush()
        except KeyboardInterrupt:
            pass
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
