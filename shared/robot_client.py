"""A robot controller's client of the cloud: long-poll the cell's instruction, fail safe.

Imports only ``shared`` and httpx, so a robot program needs nothing else of ours::

    with RobotClient("http://cloud:8080", token, "cell-1") as client:
        for instruction in client.instructions():
            robot.apply(instruction.command)      # stop / hold / move / follow

What it guarantees (docs/robot-client.md):

- ``next()`` returns the cell's next instruction: it long-polls
  ``GET /v1/cells/{cell}/instruction?after=<last seq>&wait=<s>`` and returns as soon as the
  cloud has a newer one.
- It never waits past the current instruction's ``valid_until``: when that passes with
  nothing newer, or the cloud cannot be reached, or it answers with a server error, ``next()``
  returns a *locally made* stop (reason ``stale``, seq = the last seen seq,
  ``client.last_was_local`` True). After a failure it waits ``retry_interval`` before the next
  try, so a loop around ``next()`` does not spin.
- A refused token (401/403) or a refused request (404/422) is a configuration error: it
  raises ``RobotClientError`` and the robot program must stop the robot itself.

``valid_until`` is the cloud's clock read by the robot's clock: keep both on NTP.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from datetime import UTC, datetime

import httpx
from pydantic import ValidationError

from shared.errors import HrcError
from shared.messages import API_PREFIX, Basis, Command, Instruction
from shared.vocab import CommandKind, Reason, SafetyLevel

__all__ = ["RobotClient", "RobotClientError", "local_stop"]


class RobotClientError(HrcError):
    """The cloud refused the client's token or request: a configuration problem."""


def local_stop(cell_id: str, seq: int, now: datetime) -> Instruction:
    """The stop a client makes itself when it has no valid instruction."""
    return Instruction(
        cell_id=cell_id,
        seq=seq,
        issued_at=now,
        valid_until=now,
        safety_level=SafetyLevel.DANGER,
        plan=None,
        command=Command(kind=CommandKind.STOP, target=None, speed_scale=0.0),
        basis=Basis(reason=Reason.STALE),
    )


class RobotClient:
    """Sync client for one cell. Not thread-safe; one per control loop."""

    def __init__(
        self,
        base_url: str,
        token: str,
        cell_id: str,
        *,
        wait: float = 10.0,
        connect_timeout: float = 2.0,
        read_margin: float = 2.0,
        retry_interval: float = 0.5,
        transport: httpx.BaseTransport | None = None,
        clock: Callable[[], datetime] | None = None,
    ) -> None:
        if not 0 < wait <= 30:
            raise ValueError(f"wait must be in (0, 30] seconds, got {wait}")
        self.cell_id = cell_id
        self.wait = wait
        self.read_margin = read_margin
        self.retry_interval = retry_interval
        self.last: Instruction | None = None  # the last instruction the cloud sent
        self.last_was_local = False
        self._clock = clock or (lambda: datetime.now(UTC))
        self._retry_at = 0.0
        self._http = httpx.Client(
            base_url=base_url.rstrip("/"),
            headers={"Authorization": f"Bearer {token}"},
            timeout=httpx.Timeout(wait + read_margin, connect=connect_timeout),
            transport=transport,
        )
        self._path = f"{API_PREFIX}/cells/{cell_id}/instruction"

    def __enter__(self) -> RobotClient:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()

    def close(self) -> None:
        self._http.close()

    def current(self) -> Instruction:
        """The cell's instruction now, without waiting (fails safe like ``next``)."""
        return self._fetch({})

    def next(self) -> Instruction:
        """The next instruction (see the module docstring for the fail-safe rules)."""
        now = self._clock()
        wait = self.wait
        if self.last is not None and not self.last_was_local:
            left = (self.last.valid_until - now).total_seconds()
            if left <= 0:
                return self._local(now)  # it expired while the caller was busy
            wait = min(wait, left)
        params: dict[str, str] = {}
        if self.last is not None:
            params = {"after": str(self.last.seq), "wait": f"{wait:.3f}"}
        return self._fetch(params)

    def instructions(self) -> Iterator[Instruction]:
        """``next()`` forever."""
        while True:
            yield self.next()

    def _fetch(self, params: dict[str, str]) -> Instruction:
        pause = self._retry_at - time.monotonic()
        if pause > 0:
            time.sleep(pause)
        try:
            response = self._http.get(self._path, params=params)
        except httpx.TransportError:
            return self._failed()
        if response.status_code in (401, 403, 404, 422):
            raise RobotClientError(
                f"cloud refused GET {self._path}: {response.status_code} {response.text[:200]}"
            )
        if response.status_code != 200:
            return self._failed()
        try:
            instruction = Instruction.model_validate_json(response.content)
        except ValidationError:
            return self._failed()
        self.last = instruction
        now = self._clock()
        if instruction.valid_until <= now:
            return self._local(now)
        self.last_was_local = False
        return instruction

    def _failed(self) -> Instruction:
        self._retry_at = time.monotonic() + self.retry_interval
        return self._local(self._clock())

    def _local(self, now: datetime) -> Instruction:
        self.last_was_local = True
        seq = self.last.seq if self.last is not None else 0
        return local_stop(self.cell_id, seq, now)

    @staticmethod
    def is_valid(instruction: Instruction, now: datetime | None = None) -> bool:
        """Whether the instruction may still be acted on (``valid_until`` not passed)."""
        return instruction.valid_until > (now or datetime.now(UTC))
