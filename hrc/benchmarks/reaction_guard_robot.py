"""``hrc bench reaction --guard``'s robot: a child process that follows the guard channel with
the real ``shared.guard.GuardClient`` and writes what it saw, one JSON line per event.

    python -m hrc.benchmarks.reaction_guard_robot --zenoh-connect EP --cell C --out FILE

- ``{"kind": "guard", "t", "captured_at", "seq", "level", "reason", "sent_at"}``: a message
  the client accepted; ``t`` is this process's wall clock (``time.time()``) when the client
  received it (taken as its ``receive`` starts, before decoding).
- ``{"kind": "stop", "t", "reason"}`` and ``{"kind": "go", "t", "reason"}``: ``current()``
  turned into the client's own stop (``guard_stale``, ``no_guard_yet``: no fresh message
  within ``valid_for_s``) or back out of it, read by a control loop polling ``current()``
  every ``--period`` seconds (1 ms: a Panda's 1 kHz loop).

It runs in its own process, as a robot controller on its own box would; the wall clock is
the benchmark's only shared clock (one machine). SIGINT or SIGTERM ends it (exit 0).
"""

from __future__ import annotations

import argparse
import json
import signal
import sys
import threading
import time
from typing import Any

from shared.guard import GuardClient

__all__ = ["RecordingClient", "main"]


class RecordingClient(GuardClient):
    """A ``GuardClient`` that also keeps (receipt wall time, message) of every accepted one."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        self._seen: list[dict] = []
        self._seen_lock = threading.Lock()
        super().__init__(*args, **kwargs)

    def receive(self, payload: bytes, key_expr: str | None = None) -> bool:
        t = time.time()
        accepted = super().receive(payload, key_expr)
        if accepted:
            m = json.loads(bytes(payload))  # accepted: a valid message
            line = {
                "kind": "guard",
                "t": t,
                "captured_at": m["captured_at"],
                "seq": m["seq"],
                "level": m["level"],
                "reason": m["reason"],
                "sent_at": m["sent_at"],
                "valid_for_s": m["valid_for_s"],
            }
            with self._seen_lock:
                self._seen.append(line)
        return accepted

    def drain(self) -> list[dict]:
        with self._seen_lock:
            seen, self._seen = self._seen, []
        return seen


def main(argv: list[str]) -> int:
    from edge.zenoh_config import build_zenoh_config

    p = argparse.ArgumentParser(prog="python -m hrc.benchmarks.reaction_guard_robot")
    p.add_argument("--zenoh-connect", action="append", required=True, metavar="EP")
    p.add_argument("--cell", required=True)
    p.add_argument("--out", required=True)
    p.add_argument("--period", type=float, default=0.001, help="control loop period (s)")
    args = p.parse_args(argv)
    stopping = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stopping.set())
    signal.signal(signal.SIGINT, lambda *_: stopping.set())
    config = build_zenoh_config(connect=args.zenoh_connect)
    with (
        open(args.out, "w", encoding="utf-8") as out,
        RecordingClient(config, args.cell) as client,
    ):
        print("HRC_GUARD_ROBOT_READY=1", flush=True)
        local = True  # before any message: no_guard_yet
        flushed = time.monotonic()
        while not stopping.is_set():
            command = client.current()
            if command.local != local:
                local = command.local
                kind = "stop" if local else "go"
                out.write(json.dumps({"kind": kind, "t": time.time(), "reason": command.reason}))
                out.write("\n")
            if time.monotonic() - flushed >= 0.1:
                for line in client.drain():
                    out.write(json.dumps(line) + "\n")
                out.flush()
                flushed = time.monotonic()
            stopping.wait(args.period)
        for line in client.drain():
            out.write(json.dumps(line) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
