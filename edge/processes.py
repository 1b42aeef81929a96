"""Child processes for the commands and benchmarks that start others (``hrc demo`` starts
the cloud, the edge and the sources; ``hrc bench edge`` a cloud for the uplink): each child
in its own process group, its output teed to a log file, its ``KEY=value`` lines kept so the
parent learns the URL or port the child chose.
"""

from __future__ import annotations

import os
import signal
import subprocess
import threading
import time
from pathlib import Path

from edge.errors import ConfigError, EdgeError

__all__ = ["Child"]


class Child:
    """One child process: own process group, output teed to a log, ``KEY=value`` lines kept."""

    def __init__(self, name: str, argv: list[str], log_dir: Path, env: dict[str, str]) -> None:
        self.name = name
        self.log_path = log_dir / f"{name}.log"
        self.values: dict[str, str] = {}
        self._lines: list[str] = []
        self._log = self.log_path.open("w", encoding="utf-8")
        self._ready = threading.Condition()
        try:
            self.proc = subprocess.Popen(
                argv,
                stdout=subprocess.PIPE,
                stderr=subprocess.STDOUT,
                stdin=subprocess.DEVNULL,
                env=env,
                text=True,
                bufsize=1,
                start_new_session=True,  # own group: the terminal's Ctrl-C is ours to forward
            )
        except OSError as exc:
            self._log.close()
            raise ConfigError(f"cannot start {name} ({argv[0]}): {exc}") from exc
        self._reader = threading.Thread(target=self._read, name=f"log-{name}", daemon=True)
        self._reader.start()

    def _read(self) -> None:
        if self.proc.stdout is None:  # Popen was given PIPE; never None
            return
        for line in self.proc.stdout:
            self._log.write(line)
            self._log.flush()
            text = line.rstrip("\n")
            with self._ready:
                self._lines = [*self._lines[-39:], text]
                if text.startswith("HRC_") and "=" in text:
                    key, value = text.split("=", 1)
                    self.values[key] = value
                self._ready.notify_all()
        with self._ready:
            self._ready.notify_all()

    def wait_for(self, key: str, timeout: float) -> str:
        """The value of the child's ``KEY=value`` line; ``EdgeError`` if it exits first."""
        deadline = time.monotonic() + timeout
        with self._ready:
            while key not in self.values:
                if self.proc.poll() is not None and not self._reader.is_alive():
                    raise EdgeError(
                        f"{self.name} exited with status {self.proc.returncode} before it was "
                        f"ready; its last lines ({self.log_path}):\n  " + "\n  ".join(self._lines)
                    )
                left = deadline - time.monotonic()
                if left <= 0:
                    raise EdgeError(
                        f"{self.name} not ready after {timeout:.0f} s ({self.log_path})"
                    )
                self._ready.wait(min(left, 0.5))
            return self.values[key]

    def tail(self) -> str:
        with self._ready:
            return "\n  ".join(self._lines[-10:])

    def stop(self, grace: float = 8.0) -> int | None:
        """SIGINT, then SIGTERM, then SIGKILL to the child's process group."""
        for sig, wait in ((signal.SIGINT, grace), (signal.SIGTERM, 3.0), (signal.SIGKILL, 3.0)):
            if self.proc.poll() is not None:
                break
            try:
                os.killpg(self.proc.pid, sig)
            except ProcessLookupError:
                break
            try:
                self.proc.wait(wait)
            except subprocess.TimeoutExpired:
                continue
        self._reader.join(2.0)
        self._log.close()
        return self.proc.poll()
