"""``python -m hrc.faults.skewed SECONDS hrc-args...``: run ``hrc`` with its wall clock
shifted by SECONDS (the fault suite's "edge clock +-10 s"; libfaketime is not available on
every box). ``time.time`` and ``datetime.now``/``utcnow`` are shifted before ``hrc`` is
imported, so every timestamp the process makes (frame times, ``captured_at``, ``sent_at``)
is on the shifted clock; monotonic clocks are untouched, as on a real box with a wrong
wall clock."""

from __future__ import annotations

import datetime as _datetime
import runpy
import sys
import time
import warnings

_real_time = time.time


class _ShiftedDatetime(_datetime.datetime):
    @classmethod
    def now(cls, tz=None):
        return cls.fromtimestamp(time.time(), tz)

    @classmethod
    def utcnow(cls):
        return cls.fromtimestamp(time.time(), _datetime.UTC).replace(tzinfo=None)


def main() -> None:
    offset = float(sys.argv[1])
    # Compiled modules imported later see a datetime subclass and warn once; harmless here.
    warnings.filterwarnings("ignore", message="datetime.datetime size changed")
    time.time = lambda: _real_time() + offset
    _datetime.datetime = _ShiftedDatetime  # type: ignore[misc]  # the fault: a shifted clock for all
    sys.argv = ["hrc", *sys.argv[2:]]
    runpy.run_module("hrc", run_name="__main__", alter_sys=True)


if __name__ == "__main__":
    main()
