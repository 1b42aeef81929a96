"""A zenoh router for CI, where the eclipse/zenoh image cannot be pulled: zenoh-python in
router mode, reading the same config file as ``zenohd`` (``-c FILE``).

    python zenohd_standin.py -c /etc/zenoh/router.json5

Runs until SIGTERM or SIGINT. Real boxes run the eclipse/zenoh image (deploy/docker-compose.yml).
"""

from __future__ import annotations

import argparse
import signal
import sys
import threading

import zenoh


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("-c", "--config", required=True, help="zenoh JSON5 config file")
    args = parser.parse_args(argv)
    config = zenoh.Config.from_file(args.config)
    config.insert_json5("mode", '"router"')
    stop = threading.Event()
    for signum in (signal.SIGTERM, signal.SIGINT):
        signal.signal(signum, lambda *_: stop.set())
    try:
        session = zenoh.open(config)
    except zenoh.ZError as exc:
        print(f"zenohd stand-in: cannot start the router: {exc}", file=sys.stderr)
        return 1
    print(f"zenohd stand-in: router {session.info.zid()} running", flush=True)
    stop.wait()
    session.close()
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
