"""CPU and memory of running processes, read from Linux ``/proc`` (the benchmarks run here)."""

from __future__ import annotations

import os
import time

__all__ = ["CpuClock", "cpu_seconds", "memory_mb"]

_TICK = os.sysconf("SC_CLK_TCK")


def cpu_seconds(pid: int) -> float:
    """User + system CPU seconds of ``pid`` (all its threads); 0 once it is gone."""
    try:
        with open(f"/proc/{pid}/stat", encoding="ascii") as f:
            fields = f.read().rsplit(")", 1)[1].split()
    except (FileNotFoundError, ProcessLookupError):
        return 0.0
    return (int(fields[11]) + int(fields[12])) / _TICK  # utime, stime (fields 14, 15)


def memory_mb(pid: int) -> tuple[float, float]:
    """(resident MiB now, peak resident MiB) of ``pid``."""
    values = {}
    with open(f"/proc/{pid}/status", encoding="ascii") as f:
        for line in f:
            key, _, rest = line.partition(":")
            if key in ("VmRSS", "VmHWM"):
                values[key] = int(rest.split()[0]) / 1024
    return values.get("VmRSS", 0.0), values.get("VmHWM", 0.0)


class CpuClock:
    """CPU of named groups of processes from construction to ``percent()``."""

    def __init__(self, groups: dict[str, list[int]]) -> None:
        self.groups = groups
        self._start = {name: sum(map(cpu_seconds, pids)) for name, pids in groups.items()}
        self._t0 = time.monotonic()

    def percent(self) -> dict[str, float]:
        """Percent of one core per group since construction (200 = both cores of a 2-core box)."""
        wall = time.monotonic() - self._t0
        return {
            name: round(100 * (sum(map(cpu_seconds, pids)) - self._start[name]) / wall, 1)
            for name, pids in self.groups.items()
        }
