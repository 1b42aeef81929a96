"""A robot controller's client of the cloud: long-poll the cell's instruction, fail safe.

Imports only ``shared`` and httpx, so a robot program needs nothing else of ours::

    with RobotClient("http://cloud:8080", token, "cell-1") as client:
        for instruction in client.instructions():
            robot.apply(instruction.command)      # stop / hold / move / follow

What it guarantees (docs/robot-client.md):

- ``next()`` returns the cell's next instruction: it long-polls
  ``GET /v1/cells/{cell}/instruction?after=<last seq>&wait=<s>`` and returns as soon as the
  cloud has a newer one.
- It never waits past the current instruction's deadline: when that passes with nothing
  newer, or the cloud cannot be reached, does not answer, or answers with a server error,
  ``next()`` returns a *locally made* stop (reason ``stale``, seq = the last seen seq,
  ``client.last_was_local`` True). Every request ends at that deadline, whatever the server
  does (it runs on a worker thread that ``next()`` stops waiting for). After a failure it
  waits ``retry_interval`` before the next try, so a loop around ``next()`` does not spin.
- The deadline is kept on the robot's own monotonic clock: the time to live the cloud sends
  with each answer (the ``Hrc-Valid-For`` header: seconds from when it answered), counted
  from when the request was sent. A robot whose wall clock is wrong still stops in time.
  ``time_left()`` says how much of it remains; a control loop checks it before every step.
- A refused token (401/403) or a refused request (404/422) is a configuration error: it
  raises ``RobotClientError`` and the robot program must stop the robot itself.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from concurrent.futures import ThreadPoolExecutor
from concurrent.futures import TimeoutError as FutureTimeout
from datetime import UTC, datetime

import httpx
from pydantic import ValidationError

from shared.errors import RobotClientError
from shared.messages import API_PREFIX, VALID_FOR_HEADER, Instruction
from shared.vocab import Reason

__all__ = ["RobotClient", "local_stop"]


def local_stop(cell_id: str, seq: int, now: datetime) -> Instruction:
    """The stop a client makes itself when it has no valid instruction."""
    return Instruction.stop(cell_id, seq=seq, issued_at=now, valid_until=now, reason=Reason.STALE)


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
        monotonic: Callable[[], float] = time.monotonic,
    ) -> None:
        if not 0 < wait <= 30:
            raise ValueError(f"wait must be in (0, 30] seconds, got {wait}")
        self.cell_id = cell_id
        self.wait = wait
        self.connect_timeout = connect_timeout
        self.read_margin = read_margin
        self.retry_interval = retry_interval
        self.last: Instruction | None = None  # the last instruction the cloud sent
        self.last_was_local = False
        self._clock = clock or (lambda: datetime.now(UTC))
        self._monotonic = monotonic
        self._deadline: float | None = None  # monotonic: when ``last`` stops being valid
        self._retry_at = 0.0
        self._base_url = base_url.rstrip("/")
        self._token = token
        self._transport = transport
        self._http, self._worker = self._connection()
        self._path = f"{API_PREFIX}/cells/{cell_id}/instruction"

    def _connection(self) -> tuple[httpx.Client, ThreadPoolExecutor]:
        http = httpx.Client(
            base_url=self._base_url,
            headers={"Authorization": f"Bearer {self._token}"},
            transport=self._transport,
        )
        return http, ThreadPoolExecutor(max_workers=1, thread_name_prefix="robot-client")

    def __enter__(self) -> RobotClient:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()

    def close(self) -> None:
        self._worker.shutdown(wait=False, cancel_futures=True)
        self._http.close()

    def time_left(self) -> float:
        """Seconds the last instruction from the cloud stays valid, by the robot's monotonic
        clock (0 when there is none, or after a local stop)."""
        if self._deadline is None or self.last_was_local:
            return 0.0
        return max(0.0, self._deadline - self._monotonic())

    def current(self) -> Instruction:
        """The cell's instruction now, without waiting (fails safe like ``next``)."""
        return self._fetch({}, self.wait + self.read_margin)

    def next(self) -> Instruction:
        """The next instruction (see the module docstring for the fail-safe rules)."""
        budget = self.wait + self.read_margin
        wait = self.wait
        if self.last is not None and not self.last_was_local:
            left = self.time_left()
            if left <= 0:
                return self._local()  # it expired while the caller was busy
            wait, budget = min(wait, left), left
        params: dict[str, str] = {}
        if self.last is not None:
            params = {"after": str(self.last.seq), "wait": f"{wait:.3f}"}
        return self._fetch(params, min(budget, wait + self.read_margin))

    def instructions(self) -> Iterator[Instruction]:
        """``next()`` forever."""
        while True:
            yield self.next()

    def _fetch(self, params: dict[str, str], budget: float) -> Instruction:
        pause = self._retry_at - time.monotonic()
        if pause > 0:
            time.sleep(pause)
        sent = self._monotonic()
        timeout = httpx.Timeout(budget, connect=min(self.connect_timeout, budget))
        call = self._worker.submit(self._http.get, self._path, params=params, timeout=timeout)
        try:
            response = call.result(timeout=budget)
        except FutureTimeout:
            # The deadline came first (a silent server, or a long-poll that was about to be
            # answered): stop now and poll again at once; no retry pause, as the next long-poll
            # waits anyway.
            self._abandon()
            return self._local()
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
        ttl = self._time_to_live(instruction, response.headers.get(VALID_FOR_HEADER))
        self._deadline = sent + ttl
        if ttl <= 0:
            return self._local()
        self.last_was_local = False
        return instruction

    def _time_to_live(self, instruction: Instruction, header: str | None) -> float:
        """Seconds from the request's sending: the cloud's ``Hrc-Valid-For``; without it
        (another server) the shorter of the instruction's own span and the wall clocks'."""
        try:
            if header is not None:
                return max(0.0, float(header))
        except ValueError:
            pass
        span = (instruction.valid_until - instruction.issued_at).total_seconds()
        return min(span, (instruction.valid_until - self._clock()).total_seconds())

    def _abandon(self) -> None:
        """The request outlived its deadline: leave it to its thread (its own timeouts end it)
        and continue on a fresh connection."""
        stuck_http, stuck_worker = self._http, self._worker
        self._http, self._worker = self._connection()
        stuck_worker.submit(stuck_http.close)  # runs once the stuck request is over
        stuck_worker.shutdown(wait=False)

    def _failed(self) -> Instruction:
        self._retry_at = time.monotonic() + self.retry_interval
        return self._local()

    def _local(self) -> Instruction:
        self.last_was_local = True
        seq = self.last.seq if self.last is not None else 0
        return local_stop(self.cell_id, seq, self._clock())

    @staticmethod
    def is_valid(instruction: Instruction, now: datetime | None = None) -> bool:
        """Whether ``valid_until`` has not passed by the wall clock ``now`` (prefer
        ``time_left()``, which does not depend on the robot's wall clock)."""
        return instruction.valid_until > (now or datetime.now(UTC))
