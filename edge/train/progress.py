"""Progress bars for training (rich), on stderr and only where it is a terminal."""

from __future__ import annotations

import sys

from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, TextColumn, TimeRemainingColumn
from rich.progress import Progress as RichProgress

__all__ = ["Progress"]


class Progress:
    """One bar per epoch: steps done, the running loss, time left. Silent when stderr is not
    a terminal (logs and CI keep the per-epoch lines only) or ``enabled`` is False."""

    def __init__(self, enabled: bool | None = None) -> None:
        self.enabled = sys.stderr.isatty() if enabled is None else enabled
        self._bar = (
            RichProgress(
                TextColumn("{task.description}"),
                BarColumn(),
                MofNCompleteColumn(),
                TextColumn("loss {task.fields[loss]:.4f}"),
                TimeRemainingColumn(),
                console=Console(stderr=True),
                transient=True,
            )
            if self.enabled
            else None
        )

    def __enter__(self) -> Progress:
        if self._bar is not None:
            self._bar.start()
        return self

    def __exit__(self, *exc: object) -> None:
        if self._bar is not None:
            self._bar.stop()

    def start(self, description: str, total: int) -> int | None:
        if self._bar is None:
            return None
        return self._bar.add_task(description, total=total, loss=0.0)

    def advance(self, task: int | None, loss: float) -> None:
        if self._bar is not None and task is not None:
            self._bar.update(task, advance=1, loss=loss)

    def stop(self, task: int | None) -> None:
        if self._bar is not None and task is not None:
            self._bar.remove_task(task)
