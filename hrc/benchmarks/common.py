"""What every benchmark shares: the one percentile definition, the CPU and memory of running
processes (read from Linux ``/proc``), the environment of a benchmark's ``hrc cloud`` and the
server process it runs in (``Process``), and the machine a report was measured on.

Percentiles are by NEAREST RANK everywhere, so a p99 of one benchmark compares with a p99 of
another: of ``n`` values sorted ascending ``x[1] <= ... <= x[n]``, the ``q`` quantile
(``0 <= q <= 1``) is ``x[max(1, ceil(q * n))]``, a value that was measured, never an
interpolation between two. ``q = 0`` gives the minimum, ``q = 1`` the maximum, and no values
give NaN. The definition is ``shared.stats.percentile`` (so ``hrc eval`` below the benchmarks
uses the same one); it is re-exported here.
"""

from __future__ import annotations

import json
import math
import os
import platform
import queue
import subprocess
import sys
import threading
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from edge.inference.cpu import ISA_FLAGS, cpu_info
from shared.stats import percentile

__all__ = [
    "ISA_FLAGS",
    "CpuClock",
    "Process",
    "cloud_env",
    "cores",
    "cpu_seconds",
    "edge_command",
    "loadavg",
    "machine",
    "machine_line",
    "memory_mb",
    "percentile",
    "summary_ms",
]

_TICK = os.sysconf("SC_CLK_TCK")


def edge_command(
    models: Path, cloud_url: str, endpoint: str, spool: Path, *extra: str
) -> list[str]:
    """The ``hrc edge`` command line of a benchmark's edge (a child of this interpreter): the
    given models and cloud, listening on ``endpoint``, any free HTTP port, edge id
    ``bench-edge``; ``extra`` flags after."""
    return [
        sys.executable,
        "-m",
        "hrc",
        "edge",
        "--models",
        str(models),
        "--cloud-url",
        cloud_url,
        "--zenoh-listen",
        endpoint,
        "--spool",
        str(spool),
        "--http-port",
        "0",
        "--edge-id",
        "bench-edge",
        *extra,
    ]


def summary_ms(seconds: Sequence[float]) -> dict[str, float]:
    """``{"p50", "p99", "max", "n"}`` in milliseconds (0.1 ms) of a list of seconds."""
    return {
        "p50": round(1000 * percentile(seconds, 0.50), 1),
        "p99": round(1000 * percentile(seconds, 0.99), 1),
        "max": round(1000 * max(seconds), 1) if seconds else math.nan,
        "n": len(seconds),
    }


# -- processes ----------------------------------------------------------------------------------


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


def cloud_env(directory: Path, token: str | None, **extra: str) -> dict[str, str]:
    """The environment of a benchmark's ``hrc cloud``: none of the caller's ``HRC_*``, SQLite
    in ``directory`` (``bench.db``), ``token`` the one (admin) token (written to
    ``directory / "tokens.json"``), then ``extra``. With ``token`` None no tokens file is
    written: ``extra`` names the caller's own (``HRC_CLOUD_TOKENS_FILE``), as it may name
    another database (``HRC_DATABASE_URL``)."""
    env = {k: v for k, v in os.environ.items() if not k.startswith("HRC_")}
    env["HRC_DATABASE_URL"] = f"sqlite:///{directory / 'bench.db'}"
    if token is not None:
        tokens = directory / "tokens.json"
        tokens.write_text(json.dumps({"tokens": [{"token": token, "role": "admin"}]}))
        env["HRC_CLOUD_TOKENS_FILE"] = str(tokens)
    env.update(extra)
    return env


class Process:
    """A server subprocess (``args``, run with ``env``) that prints ``HRC_CLOUD_URL=<url>`` on
    its stdout once it listens, as ``hrc cloud --port 0`` does: ``url()`` waits for that line,
    ``stop()`` ends it. Its stderr is dropped; ``proc`` is the ``subprocess.Popen``."""

    def __init__(self, args: list[str], env: dict[str, str]) -> None:
        self.proc = subprocess.Popen(
            args, env=env, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True
        )
        self._lines: queue.Queue[str] = queue.Queue()
        threading.Thread(target=self._pump, daemon=True).start()

    def _pump(self) -> None:
        for line in self.proc.stdout:
            self._lines.put(line.strip())

    def url(self, timeout: float = 60.0) -> str:
        """The URL it listens on, once it prints it (``RuntimeError`` when it exits first or
        ``timeout`` seconds pass)."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if self.proc.poll() is not None:
                break
            try:
                line = self._lines.get(timeout=0.1)
            except queue.Empty:
                continue
            if line.startswith("HRC_CLOUD_URL="):
                return line.split("=", 1)[1]
        raise RuntimeError(f"server {self.proc.args} did not start (exit {self.proc.poll()})")

    def stop(self) -> None:
        """SIGTERM, and SIGKILL when it has not exited 15 s later."""
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(15)
            except subprocess.TimeoutExpired:
                self.proc.kill()


# -- the machine ---------------------------------------------------------------------------------


def loadavg() -> list[float]:
    """The 1, 5 and 15 minute load averages, to 0.01."""
    return [round(v, 2) for v in os.getloadavg()]


def cores() -> int:
    """Logical CPUs this process may use."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


def machine() -> dict[str, Any]:
    """What a report was measured on: ``cpu`` (model name), ``cores`` (logical CPUs this
    process may use), ``isa`` (the ``ISA_FLAGS`` the CPU has), ``vector`` (of AVX2, AVX-512,
    VNNI, AMX: what decides whether int8 pays, ``edge.inference.cpu``), ``load``
    (``loadavg()`` now), ``python``. Every benchmark's report carries it: its numbers depend
    on all of these."""
    cpu = cpu_info()
    return {
        "cpu": cpu.model,
        "cores": cores(),
        "isa": cpu.isa,
        "vector": cpu.vector_extensions,
        "load": loadavg(),
        "python": platform.python_version(),
    }


def machine_line(info: dict[str, Any] | None = None) -> str:
    """``machine()`` (or ``info``) as the one line a table report prints."""
    m = info if info is not None else machine()
    vector = ", ".join(m.get("vector", ())) or "no AVX2/AVX-512/VNNI/AMX"
    isa = " ".join(m["isa"]) or "none of " + "/".join(ISA_FLAGS[:3])
    load = " ".join(f"{v:.2f}" for v in m["load"])
    return (
        f"machine: {m['cpu']}, {m['cores']} cores, {vector} ({isa}); load {load}; "
        f"python {m['python']}"
    )
