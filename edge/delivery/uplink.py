"""The uplink: predictions to the cloud's ``POST /v1/predictions``, at least once, in order.

    inference thread --put()--> handoff (bounded deque, drop-oldest, counted)
                                   | uplink thread
                                   v
                      disk spool (edge.delivery.spool: SQLite, bounded, ordered)
                                   | oldest first, up to ``batch`` per POST
                                   v
                          cloud  (idempotent by prediction id)

``put()`` never blocks inference: it appends to a bounded in-memory deque under a short lock.
The uplink thread moves what arrived into the spool (waiting up to ``linger`` for a batch to
fill), then posts the oldest waiting predictions and deletes them once the cloud answers 2xx.

Responses (the cloud's contract, issue 2):
- 2xx: delivered; the reply's ``duplicates`` are retries the cloud already had.
- network errors, timeouts, 5xx, 408, 429: retry the same batch after a backoff, exponential
  with full jitter (``uniform(0, min(max, base * 2**failures))``; 429/503 ``Retry-After`` is a
  floor). Nothing is dropped meanwhile: new predictions keep going into the spool.
- 401, 403, 404, 405: the edge's configuration is wrong (token, role, URL), not the
  predictions: retried like a network error, logged as an error, counted as ``auth``/``url``.
- 413: the batch is too large for the server: the batch size is halved and it is resent.
- any other 4xx (400, 409, 422, ...): some prediction in the batch is bad. The batch is split
  in halves until the bad ones are alone; each is PARKED (moved to the spool's parked table with
  the status and the server's reason, counted by ``predictions_parked``, logged) and the good
  ones are delivered. Never retried forever, never dropped silently.
"""

from __future__ import annotations

import collections
import json
import logging
import random
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from datetime import UTC, datetime

import httpx

from edge.delivery.spool import Spool, SpoolItem
from edge.metrics import EdgeMetrics
from shared.messages import API_PREFIX, Prediction

__all__ = ["Uplink", "UplinkConfig", "backoff_delay"]

log = logging.getLogger(__name__)

_CONFIG_STATUSES = {401: "auth", 403: "auth", 404: "url", 405: "url"}
_RETRY_STATUSES = {408, 429}


@dataclass(frozen=True)
class UplinkConfig:
    cloud_url: str
    token: str
    batch: int = 200
    linger_s: float = 0.02
    timeout_s: float = 5.0
    backoff_base_s: float = 0.2
    backoff_max_s: float = 5.0
    handoff_max: int = 1000


def backoff_delay(
    failures: int, base: float, cap: float, rng: Callable[[float, float], float] = random.uniform
) -> float:
    """Full-jitter exponential backoff: uniform in [0, min(cap, base * 2**(failures-1))]."""
    exp = min(cap, base * (2 ** max(0, min(failures - 1, 30))))
    return rng(0.0, exp)


class _Retry(Exception):
    """The batch could not be delivered now; try again after a backoff."""

    def __init__(self, kind: str, retry_after: float = 0.0) -> None:
        super().__init__(kind)
        self.kind = kind
        self.retry_after = retry_after


class Uplink:
    """Owns the uplink thread; see the module docstring for the delivery rules."""

    def __init__(
        self,
        config: UplinkConfig,
        spool: Spool,
        metrics: EdgeMetrics | None = None,
        *,
        transport: httpx.BaseTransport | None = None,
    ) -> None:
        self.config = config
        self.spool = spool
        self.metrics = metrics or EdgeMetrics()
        self._url = f"{config.cloud_url.rstrip('/')}{API_PREFIX}/predictions"
        self._client = httpx.Client(
            timeout=config.timeout_s,
            headers={
                "Authorization": f"Bearer {config.token}",
                "Content-Type": "application/json",
            },
            transport=transport,
        )
        self._handoff: collections.deque[tuple[str, bytes]] = collections.deque()
        self._cond = threading.Condition()
        self._stopping = False
        self._thread: threading.Thread | None = None
        self._batch_limit = config.batch
        self.failures = 0
        self.handoff_dropped = 0
        self.last_success: float | None = None
        self.last_error: str | None = None
        self.sent = 0
        self.metrics.spool_depth.set(spool.depth)
        self.metrics.spool_bytes.set(spool.nbytes)

    # --- producer side -----------------------------------------------------------------------
    def put(self, prediction: Prediction) -> bool:
        """Hand a prediction to the uplink; never blocks. Returns False when the handoff was
        full and the OLDEST queued prediction was dropped to make room (counted, logged)."""
        item = (prediction.id, prediction.model_dump_json().encode())
        with self._cond:
            dropped = len(self._handoff) >= self.config.handoff_max
            if dropped:
                old_id, _ = self._handoff.popleft()
                self.handoff_dropped += 1
            self._handoff.append(item)
            self._cond.notify()
        if dropped:
            self.metrics.uplink_handoff_dropped.inc()
            log.error("uplink handoff full: dropped the oldest prediction %s", old_id)
        return not dropped

    # --- lifecycle ---------------------------------------------------------------------------
    def start(self) -> None:
        self._thread = threading.Thread(target=self._run, name="uplink", daemon=True)
        self._thread.start()

    def stop(self, timeout: float = 5.0) -> None:
        """Stop the thread: whatever is in the handoff goes to the spool (kept for the next
        run), one last delivery is tried within ``timeout``; then the spool is closed."""
        with self._cond:
            self._stopping = True
            self._cond.notify()
        if self._thread is not None:
            self._thread.join(timeout)
        self._drain_to_spool()
        if self.alive:
            # A POST is still in flight; SQLite keeps the spool consistent, the process exits.
            log.warning("uplink: still busy after %.1f s; the spool stays as it is", timeout)
            return
        self._client.close()
        self.spool.close()

    @property
    def alive(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    @property
    def pending(self) -> int:
        return self.spool.depth + len(self._handoff)

    # --- the thread --------------------------------------------------------------------------
    def _run(self) -> None:
        next_try = 0.0
        while True:
            with self._cond:
                if not self._handoff and not self._stopping:
                    wait = None if self.spool.depth == 0 else max(0.0, next_try - time.monotonic())
                    self._cond.wait(wait)
                if self._handoff and self.config.linger_s > 0 and not self._stopping:
                    # Let a batch fill: ticks of several cameras arrive close together.
                    deadline = time.monotonic() + self.config.linger_s
                    while len(self._handoff) < self._batch_limit and not self._stopping:
                        left = deadline - time.monotonic()
                        if left <= 0:
                            break
                        self._cond.wait(left)
                stopping = self._stopping
            self._drain_to_spool()
            if time.monotonic() >= next_try and self.spool.depth:
                try:
                    self._deliver_waiting(stopping)
                    self.failures = 0
                    next_try = 0.0
                except _Retry as retry:
                    self.failures += 1
                    delay = backoff_delay(
                        self.failures, self.config.backoff_base_s, self.config.backoff_max_s
                    )
                    next_try = time.monotonic() + max(delay, retry.retry_after)
            if stopping:
                return

    def _drain_to_spool(self) -> None:
        with self._cond:
            items = list(self._handoff)
            self._handoff.clear()
        if items:
            dropped = self.spool.append(items)
            if dropped:
                self.metrics.spool_dropped.inc(dropped)
        self.metrics.handoff_depth.set(len(self._handoff))
        self.metrics.spool_depth.set(self.spool.depth)
        self.metrics.spool_bytes.set(self.spool.nbytes)

    def _deliver_waiting(self, once: bool) -> None:
        """Post the spool's oldest predictions until it is empty (or new items arrive)."""
        while self.spool.depth:
            batch = self.spool.peek(self._batch_limit)
            if not batch:
                return
            self._deliver(batch)
            self.metrics.spool_depth.set(self.spool.depth)
            self.metrics.spool_bytes.set(self.spool.nbytes)
            with self._cond:
                if self._handoff or once:
                    return  # spool the newcomers first so a crash cannot lose them

    def _deliver(self, batch: list[SpoolItem]) -> None:
        """Deliver ``batch`` (oldest first) or raise ``_Retry``; bad items are parked."""
        status, reply_text, reply = self._post(batch)
        if 200 <= status < 300:
            self.spool.remove([item.seq for item in batch])
            accepted = len(batch)
            dups = 0
            if isinstance(reply, dict):
                dups = int(reply.get("duplicates", 0) or 0)
                accepted = int(reply.get("accepted", accepted) or 0)
            self.metrics.uplink_sent.inc(accepted)
            self.metrics.uplink_duplicates.inc(dups)
            self.sent += len(batch)
            self.last_success = time.time()
            self.last_error = None
            if self._batch_limit < self.config.batch:
                self._batch_limit = min(self.config.batch, self._batch_limit * 2)
            return
        if status == 413 and len(batch) > 1:
            self._batch_limit = max(1, len(batch) // 2)
            log.warning(
                "cloud says 413 for %d predictions: batch limit now %d",
                len(batch),
                self._batch_limit,
            )
            self._deliver(batch[: len(batch) // 2])
            self._deliver(batch[len(batch) // 2 :])
            return
        if status in _CONFIG_STATUSES:
            kind = _CONFIG_STATUSES[status]
            self._fail(kind, f"HTTP {status} from {self._url}: {reply_text[:300]}", error=True)
            raise _Retry(kind)
        if status >= 500 or status in _RETRY_STATUSES:
            self._fail(
                f"http_{status // 100}xx" if status >= 500 else f"http_{status}",
                f"HTTP {status}: {reply_text[:200]}",
            )
            raise _Retry("http", retry_after=_retry_after(reply_text, self._last_headers))
        # Any other 4xx: a bad prediction somewhere in the batch.
        if len(batch) > 1:
            half = len(batch) // 2
            self._deliver(batch[:half])
            self._deliver(batch[half:])
            return
        item = batch[0]
        self.spool.park(item, status, reply_text)
        self.metrics.parked.labels(status=str(status)).inc()
        self.metrics.uplink_errors.labels(kind="rejected").inc()
        log.error(
            "cloud refused prediction %s with HTTP %d, parked: %s",
            item.id,
            status,
            reply_text[:500],
        )

    def _post(self, batch: list[SpoolItem]) -> tuple[int, str, object]:
        # sent_at: the cloud maps captured_at onto its own clock with it (per-edge offset).
        sent_at = datetime.now(UTC).isoformat().encode()
        body = (
            b'{"predictions":['
            + b",".join(item.body for item in batch)
            + b'],"sent_at":"'
            + sent_at
            + b'"}'
        )
        self._last_headers: httpx.Headers | None = None
        started = time.perf_counter()
        try:
            resp = self._client.post(self._url, content=body)
        except httpx.TimeoutException as exc:
            self._fail("timeout", f"{type(exc).__name__}: {exc}")
            raise _Retry("timeout") from exc
        except httpx.TransportError as exc:
            self._fail("network", f"{type(exc).__name__}: {exc}")
            raise _Retry("network") from exc
        finally:
            self.metrics.uplink_post_seconds.observe(time.perf_counter() - started)
        self._last_headers = resp.headers
        self.metrics.uplink_posts.labels(outcome=str(resp.status_code)).inc()
        text = resp.text
        try:
            parsed: object = resp.json() if 200 <= resp.status_code < 300 else None
        except (json.JSONDecodeError, UnicodeDecodeError):
            parsed = None
        return resp.status_code, text, parsed

    def _fail(self, kind: str, message: str, *, error: bool = False) -> None:
        self.metrics.uplink_errors.labels(kind=kind).inc()
        first = self.last_error is None
        self.last_error = message
        # An outage logs once when it starts, then at most every tenth attempt.
        if error or first or self.failures % 10 == 0:
            (log.error if error else log.warning)(
                "uplink: %s (attempt %d, %d waiting in the spool)",
                message,
                self.failures + 1,
                self.spool.depth,
            )


def _retry_after(_text: str, headers: httpx.Headers | None) -> float:
    if headers is None:
        return 0.0
    value = headers.get("retry-after")
    if value is None:
        return 0.0
    try:
        return max(0.0, min(float(value), 60.0))
    except ValueError:
        return 0.0  # an HTTP date: rare, and the jittered backoff is fine then
