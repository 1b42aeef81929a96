"""Small helpers of the runtime tests: polling with a deadline, test predictions."""

from __future__ import annotations

import time
from collections.abc import Callable
from datetime import UTC, datetime
from typing import TypeVar

from shared.messages import Prediction

T = TypeVar("T")


def wait_until(check: Callable[[], T], timeout: float = 10.0, what: str = "condition") -> T:
    """Poll ``check`` until it returns something truthy; fail the test after ``timeout``."""
    deadline = time.monotonic() + timeout
    while True:
        value = check()
        if value:
            return value
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout} s waiting for {what}")
        time.sleep(0.02)


def prediction(i: int, *, camera: str = "cam-1") -> Prediction:
    return Prediction(
        id=f"e1:1:{camera}:{i}",
        cell_id="cell-1",
        camera_id=camera,
        edge_id="e1",
        captured_at=datetime.now(UTC),
    )
