"""A robot controller's client of the cloud: long-poll the cell's instruction, fail safe.

Imports only ``shared`` and httpx, so a robot program needs nothing else of ours::

    with RobotClient("http://cloud:8080", token, "cell-1") as client:
        for instruction in client.instructions():
            robot.apply(instruction.command)      # stop / hold / move / follow

What it guarantees (docs/robot-client.md):

- ``next()`` returns the cell's next instruction: it long-polls
  ``GET /v1/cells/{cell}/instruction?after=<highest seq seen>&wait=<s>`` and returns as soon
  as the cloud has a newer one.
- It never waits past the current instruction's deadline: when that passes with nothing
  newer, or the cloud cannot be reached, does not answer, or answers with anything it cannot
  trust, ``next()`` returns a *locally made* stop (reason ``stale``, seq = the last accepted
  seq, ``client.last_was_local`` True, why in ``client.local_reason``). Every request ends at
  that deadline, whatever the server does (it runs on a worker thread that ``next()`` stops
  waiting for). After a failure it waits ``retry_interval`` before the next try, so a loop
  around ``next()`` does not spin. It never raises for what the cloud or the network does,
  only for a refused token or request (below).
- The deadline is kept on the robot's own monotonic clock: the time to live the cloud sends
  with each answer (the ``Hrc-Valid-For`` header: seconds from when it answered), counted
  from when the request was sent, and never more than the instruction's own span
  (``valid_until - issued_at``) or the client's ``stale_after``. A robot whose wall clock is
  wrong still stops in time. ``time_left()`` says how much of it remains; a control loop
  checks it before every step.
- What it refuses (counted in ``client.rejected`` by reason): another cell's instruction and
  a ``Hrc-Valid-For`` that is not a finite number >= 0 (a local stop); a move or hold with a
  seq below the highest seen (a lagging replica: ignored, the current instruction is kept and
  still expires on its own deadline); a lower seq is taken only for a stop.
- A refused token (401/403) or a refused request (404/422) is a configuration error: it
  raises ``RobotClientError`` and the robot program must stop the robot itself.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterator
from concurrent.futures import ThreadPoolExecutor
from concurrent.futures import TimeoutError as FutureTimeout
from datetime import datetime, timezone

import httpx
from pydantic import ValidationError

from shared.errors import RobotClientError
from shared.messages import API_PREFIX, VALID_FOR_HEADER, Instruction
from shared.vocab import CommandKind, Reason

# Robot controllers may run Python 3.10, which has no datetime.UTC.
_UTC = timezone.utc
_STOP = CommandKind.STOP

__all__ = ["LOCAL_REASONS", "RobotClient", "local_stop"]

#: Why the client made a local stop (``RobotClient.local_reason``): the deadline passed
#: (``expired``), the cloud could not be reached or did not answer in time (``unreachable``),
#: it answered with a status other than 200 (``http_error``), a body its encoding cannot
#: decode (``undecodable``), something that is not an Instruction (``invalid``), another
#: cell's instruction (``other_cell``), a ``Hrc-Valid-For`` that is not a finite number >= 0
#: (``bad_valid_for``), an older move or hold after the current instruction expired
#: (``old_seq``), or anything else failed under the request (``error``).
LOCAL_REASONS = (
    "expired",
    "unreachable",
    "http_error",
    "undecodable",
    "invalid",
    "other_cell",
    "bad_valid_for",
    "old_seq",
    "error",
)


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
        stale_after: float = 2.0,
        transport: httpx.BaseTransport | None = None,
        clock: Callable[[], datetime] | None = None,
        monotonic: Callable[[], float] = time.monotonic,
    ) -> None:
        if not 0 < wait <= 30:
            raise ValueError(f"wait must be in (0, 30] seconds, got {wait}")
        if not (math.isfinite(stale_after) and stale_after > 0):
            raise ValueError(f"stale_after must be a positive number of seconds, got {stale_after}")
        self.cell_id = cell_id
        self.wait = wait
        self.connect_timeout = connect_timeout
        self.read_margin = read_margin
        self.retry_interval = retry_interval
        #: The longest an instruction is followed without a newer answer (the cloud's default
        #: stale_after): a cloud that says more is not believed.
        self.stale_after = stale_after
        self.last: Instruction | None = None  # the last instruction accepted from the cloud
        self.last_was_local = False
        #: Why the last instruction returned is a local stop (``LOCAL_REASONS``); None when it
        #: came from the cloud. ``last_error`` says it in words.
        self.local_reason: str | None = None
        self.last_error: str | None = None
        self.local_stops: dict[str, int] = {}  # local stops made, by reason
        self.rejected: dict[str, int] = {}  # answers refused or ignored, by reason
        self._seq_high: int | None = None  # the highest seq accepted; ``after`` of every poll
        self._clock = clock or (lambda: datetime.now(_UTC))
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
                return self._local("expired", "the instruction expired before next() was called")
            wait, budget = min(wait, left), left
        params: dict[str, str] = {}
        if self._seq_high is not None:
            params = {"after": str(self._seq_high), "wait": f"{wait:.3f}"}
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
        try:
            call = self._worker.submit(self._http.get, self._path, params=params, timeout=timeout)
            response = call.result(timeout=budget)
        except FutureTimeout:
            # The deadline came first (a silent server, or a long-poll that was about to be
            # answered): stop now and poll again at once; no retry pause, as the next long-poll
            # waits anyway.
            running = self.last is not None and not self.last_was_local
            self._abandon()
            return self._local(
                "expired" if running else "unreachable", f"no answer in {budget:.3f} s"
            )
        except httpx.DecodingError as exc:  # e.g. a gzip body that is not gzip
            return self._refused("undecodable", exc)
        except httpx.TransportError as exc:
            return self._failed("unreachable", exc)
        except Exception as exc:  # whatever else fails under the request: stop, never raise
            return self._failed("error", exc)
        try:
            return self._answer(response, sent)
        except RobotClientError:
            raise
        except Exception as exc:
            return self._failed("error", exc)

    def _answer(self, response: httpx.Response, sent: float) -> Instruction:
        if response.status_code in (401, 403, 404, 422):
            raise RobotClientError(
                f"cloud refused GET {self._path}: {response.status_code} {response.text[:200]}"
            )
        if response.status_code != 200:
            return self._refused("http_error", f"HTTP {response.status_code}")
        try:
            instruction = Instruction.model_validate_json(response.content)
        except ValidationError as exc:
            return self._refused("invalid", f"not an Instruction: {exc.errors()[0]['msg']}")
        if instruction.cell_id != self.cell_id:
            return self._refused("other_cell", f"an instruction for cell {instruction.cell_id!r}")
        ttl = self._time_to_live(instruction, response.headers.get(VALID_FOR_HEADER))
        if ttl is None:
            header = response.headers.get(VALID_FOR_HEADER)
            return self._refused("bad_valid_for", f"{VALID_FOR_HEADER}: {header!r}")
        high = self._seq_high
        if high is not None and instruction.seq < high and instruction.command.kind is not _STOP:
            # A lagging replica's older move or hold: keep the current instruction, which still
            # ends on its own deadline. A stop is always taken.
            self._count(self.rejected, "old_seq")
            if self.last is not None and not self.last_was_local and self.time_left() > 0:
                return self.last
            return self._failed("old_seq", f"seq {instruction.seq} < {high}, not a stop")
        self.last = instruction
        self._seq_high = instruction.seq if high is None else max(high, instruction.seq)
        self._deadline = sent + ttl
        if ttl <= 0:
            return self._local("expired", f"the cloud's instruction {instruction.seq} had expired")
        self.last_was_local = False
        self.local_reason = self.last_error = None
        return instruction

    def _time_to_live(self, instruction: Instruction, header: str | None) -> float | None:
        """Seconds from the request's sending: the cloud's ``Hrc-Valid-For`` (None when it is
        not a finite number >= 0); without it (another server) the instruction's valid_until
        by the robot's wall clock. Never more than the instruction's own span or
        ``stale_after``."""
        span = (instruction.valid_until - instruction.issued_at).total_seconds()
        if header is None:
            ttl = (instruction.valid_until - self._clock()).total_seconds()
        else:
            try:
                ttl = float(header)
            except ValueError:
                return None
            if not (math.isfinite(ttl) and ttl >= 0):
                return None
        return max(0.0, min(ttl, span, self.stale_after))

    def _abandon(self) -> None:
        """The request outlived its deadline: leave it to its thread (its own timeouts end it)
        and continue on a fresh connection."""
        stuck_http, stuck_worker = self._http, self._worker
        self._http, self._worker = self._connection()
        stuck_worker.submit(stuck_http.close)  # runs once the stuck request is over
        stuck_worker.shutdown(wait=False)

    def _refused(self, reason: str, error: object) -> Instruction:
        """An answer the client does not trust: counted, and a local stop."""
        self._count(self.rejected, reason)
        return self._failed(reason, error)

    def _failed(self, reason: str, error: object) -> Instruction:
        self._retry_at = time.monotonic() + self.retry_interval
        return self._local(reason, error)

    def _local(self, reason: str, error: object) -> Instruction:
        self.last_was_local = True
        self.local_reason = reason
        self.last_error = (
            f"{type(error).__name__}: {error}" if isinstance(error, Exception) else str(error)
        )
        self._count(self.local_stops, reason)
        seq = self.last.seq if self.last is not None else 0
        return local_stop(self.cell_id, seq, self._clock())

    @staticmethod
    def _count(counter: dict[str, int], reason: str) -> None:
        counter[reason] = counter.get(reason, 0) + 1

    @staticmethod
    def is_valid(instruction: Instruction, now: datetime | None = None) -> bool:
        """Whether ``valid_until`` has not passed by the wall clock ``now`` (prefer
        ``time_left()``, which does not depend on the robot's wall clock)."""
        return instruction.valid_until > (now or datetime.now(_UTC))
