"""``python -m hrc.faults.router PORT``: a zenoh router on tcp/127.0.0.1:PORT (the fault
suite's stand-in for ``zenohd``); prints ``HRC_ZENOH_ROUTER=<endpoint>`` and runs until
SIGINT/SIGTERM."""

from __future__ import annotations

import signal
import sys
import threading


def main(argv: list[str]) -> int:
    from edge.zenoh_config import build_zenoh_config, open_session

    endpoint = f"tcp/127.0.0.1:{int(argv[0])}"
    session = open_session(build_zenoh_config(listen=[endpoint], mode="router"))
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    print(f"HRC_ZENOH_ROUTER={endpoint}", flush=True)
    stop.wait()
    session.close()
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
