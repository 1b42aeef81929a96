"""``python -m hrc.faults.engine_dies SECONDS hrc-args...``: run ``hrc`` (``hrc cloud``) with
its decision engine's thread ended SECONDS after the engine starts (the fault suite's
"engine-dead"): a message no handler may swallow (not an ``Exception``) is put on the
engine's queue, as a bug beyond the engine's own guards would end the thread. What the
process does then (its probes, its exit) is what the scenario measures."""

from __future__ import annotations

import runpy
import sys
import threading
from concurrent.futures import Future


class EngineKilled(BaseException):
    """The fault: raised inside the engine thread, caught by nothing there."""


class _Poison:
    weight = 0

    def __init__(self) -> None:
        self.future: Future = Future()

    def cells(self) -> set[str]:
        raise EngineKilled("fault injected: the engine thread ends")


def main() -> None:
    after = float(sys.argv[1])
    from cloud.engine import loop

    start = loop.Engine.start

    def start_then_die(self):  # the engine's own start, then the fault on a timer
        out = start(self)
        threading.Timer(after, lambda: self._queue.put(_Poison())).start()
        return out

    loop.Engine.start = start_then_die  # the fault
    sys.argv = ["hrc", *sys.argv[2:]]
    runpy.run_module("hrc", run_name="__main__", alter_sys=True)


if __name__ == "__main__":
    main()
