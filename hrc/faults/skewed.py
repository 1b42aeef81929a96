"""``python -m hrc.faults.skewed SECONDS hrc-args...``: run ``hrc`` with its wall clock
shifted by SECONDS (the fault suite's "edge clock +-10 s"; libfaketime is not available on
every box). ``@FILE`` instead of SECONDS reads the shift from FILE (seconds as text) and
again every ``_POLL_S`` while it runs, so a scenario steps the clock by rewriting the file
(an NTP or operator step of a running box). ``time.time`` and ``datetime.now``/``utcnow``
are shifted before ``hrc`` is imported, so every timestamp the process makes (frame times,
``captured_at``, ``sent_at``) is on the shifted clock; monotonic clocks are untouched, as on
a real box with a wrong wall clock."""

from __future__ import annotations

import contextlib
import datetime as _datetime
import runpy
import sys
import threading
import time
import warnings
from pathlib import Path

_real_time = time.time
_POLL_S = 0.05
_shift = [0.0]


class _ShiftedDatetime(_datetime.datetime):
    @classmethod
    def now(cls, tz=None):
        return cls.fromtimestamp(time.time(), tz)

    @classmethod
    def utcnow(cls):
        return cls.fromtimestamp(time.time(), _datetime.UTC).replace(tzinfo=None)


def _follow(path: Path) -> None:
    while True:
        with contextlib.suppress(OSError, ValueError):  # a rewrite in progress: keep the last
            _shift[0] = float(path.read_text())
        time.sleep(_POLL_S)


def main() -> None:
    arg = sys.argv[1]
    if arg.startswith("@"):
        path = Path(arg[1:])
        _shift[0] = float(path.read_text())
        threading.Thread(target=_follow, args=(path,), name="clock-step", daemon=True).start()
    else:
        _shift[0] = float(arg)
    # Compiled modules imported later see a datetime subclass and warn once; harmless here.
    warnings.filterwarnings("ignore", message="datetime.datetime size changed")
    time.time = lambda: _real_time() + _shift[0]
    _datetime.datetime = _ShiftedDatetime  # type: ignore[misc]  # the fault: a shifted clock for all
    sys.argv = ["hrc", *sys.argv[2:]]
    runpy.run_module("hrc", run_name="__main__", alter_sys=True)


if __name__ == "__main__":
    main()
