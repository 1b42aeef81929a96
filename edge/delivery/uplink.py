"""The uplink: predictions to the cloud's ``POST /v1/predictions``, at least once, in order.

    inference thread --put()--> handoff (bounded deque, drop-oldest, counted)
                                   | uplink thread
                                   v
                      disk spool (edge.delivery.spool: SQLite, bounded, ordered)
                                   | oldest first, up to ``batch`` per POST
                                   v
                          cloud  (idempotent by prediction id)

``put()`` never blocks inference: it appends to a bounded in-memory deque under a short lock.
The uplink thread copies what arrived into the spool (waiting up to ``linger`` for a batch to
fill) and removes it from the handoff only once the spool's commit succeeded; then it posts
and deletes what the cloud acknowledged (2xx).

Order: live predictions first, the backlog behind them, oldest first. Predictions spooled in
the last ``live_s`` seconds are live (the cloud applies only fresh ones, DESIGN.md section 8):
they are posted before older ones, so after an outage the cell's state is current at once and
the backlog (stored in the audit trail, never applied) drains behind.

Spool errors (SQLite: disk full, I/O error, a bad page): counted by kind
(``spool_errors{kind}``), logged once per kind until the spool works again, retried after a
backoff, shown in ``/readyz`` (``spool_error``). Meanwhile nothing is lost that the handoff
can hold: its predictions are posted straight from memory and leave it only on the cloud's
2xx (a prediction the cloud refuses cannot be parked then: it is dropped, counted as
``predictions_parked{status}`` with ``uplink_errors{kind="unparked"}`` and logged). When the
handoff is full its oldest prediction is dropped, counted (``uplink_handoff_dropped``).

Responses (the cloud's contract, docs/cloud.md):
- 2xx with an ingest reply (``IngestVerdict``: strictly typed counts, ``accepted +
  duplicates`` the batch's size; the cloud commits a batch whole): delivered, removed from
  the spool; ``duplicates`` are retries the cloud already had, ``late``/``old`` its verdicts
  (``uplink_verdicts{verdict}``; the share of recent live ones judged old goes to /readyz).
- 2xx with anything else (a proxy's HTML page, other JSON, counts that do not cover the
  batch, a body that cannot be decoded): nothing is removed; counted (``uplink_errors
  {kind="bad_reply"|"decode"}``) and retried like a network error.
- Every answer that does not take the batch is a refusal: counted by status
  (``uplink_refusals{status}``: 401, 403, 4xx, 5xx, bad_reply), the run and the last one
  kept for /readyz. The thread never dies of an error: anything unexpected is counted
  (``kind="internal"``), logged with its trace, and the loop resumes after a backoff.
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
import logging
import random
import sqlite3
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from datetime import UTC, datetime

import httpx
from pydantic import BaseModel, ConfigDict, Field, StrictInt, ValidationError

from edge.delivery.spool import Spool, SpoolItem, error_kind
from edge.errors import ConfigError
from edge.metrics import EdgeMetrics
from shared.messages import API_PREFIX, Prediction

__all__ = ["IngestVerdict", "TokenInfo", "Uplink", "UplinkConfig", "backoff_delay"]

log = logging.getLogger(__name__)

_CONFIG_STATUSES = {401: "auth", 403: "auth", 404: "url", 405: "url"}
_RETRY_STATUSES = {408, 429}
#: Live ingest replies whose verdicts /readyz weighs (the cloud judging them ``old``): the
#: last few, of the last half minute (an edge gone quiet is not judged on old news).
_VERDICT_WINDOW = 20
_VERDICT_WINDOW_S = 30.0


class IngestVerdict(BaseModel):
    """What the edge needs of the cloud's ingest reply (``shared.messages.IngestReply``):
    its counts, strictly typed. Fields the edge does not know are ignored, so a newer cloud
    that says more still empties the spool."""

    model_config = ConfigDict(extra="ignore", frozen=True)

    accepted: StrictInt = Field(ge=0)
    duplicates: StrictInt = Field(ge=0)
    late: StrictInt = Field(default=0, ge=0)
    old: StrictInt = Field(default=0, ge=0)
    instructions: list[object]

    def problem(self, sent: int) -> str | None:
        """Why this reply does not account for a batch of ``sent`` predictions, or None.
        The cloud commits a batch whole: each prediction is new or a duplicate."""
        if self.accepted + self.duplicates != sent:
            return f"accepted {self.accepted} + duplicates {self.duplicates} is not the {sent} sent"
        if self.late + self.old > self.accepted:
            return f"late {self.late} + old {self.old} is more than accepted {self.accepted}"
        return None


class TokenInfo(BaseModel):
    """What the edge needs of the cloud's ``GET /v1/whoami`` reply (newer fields ignored)."""

    model_config = ConfigDict(extra="ignore", frozen=True)

    role: str
    name: str = ""
    cells: list[str] | None = None
    edge_id: str | None = None


def _refusal_status(status: int) -> str:
    if status in (401, 403):
        return str(status)
    return "5xx" if status >= 500 else "4xx"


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
    live_s: float = 2.0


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
        on_instructions: Callable[[list[object]], None] | None = None,
    ) -> None:
        self.config = config
        #: Given each ingest reply's instructions (the current one of every cell); it must not
        #: block (the incident recorder queues them).
        self.on_instructions = on_instructions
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
        # (n, id, body): n counts every put, so a commit removes exactly what it stored.
        self._handoff: collections.deque[tuple[int, str, bytes]] = collections.deque()
        self._puts = 0
        self._live: collections.deque[tuple[float, int]] = collections.deque()  # (t, floor seq)
        self.spool_error: str | None = None
        self._cond = threading.Condition()
        self._stopping = False
        self._thread: threading.Thread | None = None
        self._batch_limit = config.batch
        self.failures = 0
        self.spool_failures = 0
        self.handoff_dropped = 0
        self.last_success: float | None = None
        self.last_error: str | None = None
        self.sent = 0
        #: Uploads in a row the cloud answered without taking them (reset by a delivery).
        self.refusals_in_row = 0
        self.last_refusal: dict[str, object] | None = None
        #: (when, accepted, old) of the recent live batches: is the cloud judging them old?
        self._verdicts: collections.deque[tuple[float, int, int]] = collections.deque(
            maxlen=_VERDICT_WINDOW
        )
        self.heartbeat = time.monotonic()
        self._spool_kinds_logged: set[str] = set()
        self.metrics.spool_depth.set(spool.depth)
        self.metrics.spool_bytes.set(spool.nbytes)

    # --- producer side -----------------------------------------------------------------------
    def put(self, prediction: Prediction) -> bool:
        """Hand a prediction to the uplink; never blocks. Returns False when the handoff was
        full and the OLDEST queued prediction was dropped to make room (counted, logged)."""
        body = prediction.model_dump_json().encode()
        with self._cond:
            self._puts += 1
            item = (self._puts, prediction.id, body)
            dropped = len(self._handoff) >= self.config.handoff_max
            if dropped:
                _, old_id, _ = self._handoff.popleft()
                self.handoff_dropped += 1
            self._handoff.append(item)
            self._cond.notify()
        if dropped:
            self.metrics.uplink_handoff_dropped.inc()
            log.error("uplink handoff full: dropped the oldest prediction %s", old_id)
        return not dropped

    # --- the token, at start ----------------------------------------------------------------
    def check_token(self) -> TokenInfo | None:
        """``GET /v1/whoami`` with the edge's token: what it may do; ``ConfigError`` when
        the cloud refuses it (401/403: every upload would be refused); None when the cloud
        cannot tell now (unreachable, another status, a reply not understood): the edge
        starts anyway, spools, and /readyz shows any refusal that follows."""
        url = f"{self.config.cloud_url.rstrip('/')}{API_PREFIX}/whoami"
        try:
            resp = self._client.get(url)
        except httpx.HTTPError as exc:
            log.warning("cloud token not checked: %s: %s (starting anyway)", url, exc)
            return None
        if resp.status_code in (401, 403):
            detail = resp.text[:200].strip()
            raise ConfigError(
                f"the cloud refused the edge's token: HTTP {resp.status_code} from {url} "
                f"({detail}); check cloud_token / HRC_CLOUD_TOKEN_FILE"
            )
        if resp.status_code != 200:
            log.warning(
                "cloud token not checked: HTTP %d from %s (starting anyway)",
                resp.status_code,
                url,
            )
            return None
        try:
            return TokenInfo.model_validate_json(resp.content)
        except ValidationError as exc:
            log.warning("cloud token not checked: %s answered %s (starting anyway)", url, exc)
            return None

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
        if not self._drain_to_spool() and self._handoff:
            log.error(
                "uplink: the spool cannot store the %d predictions still in memory: lost at exit",
                len(self._handoff),
            )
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

    @property
    def old_fraction(self) -> float | None:
        """Of the recent live predictions the cloud took, the fraction it judged ``old``
        (None before any)."""
        since = time.monotonic() - _VERDICT_WINDOW_S
        verdicts = [(a, o) for t, a, o in list(self._verdicts) if t >= since]
        accepted = sum(a for a, _ in verdicts)
        return None if not accepted else sum(o for _, o in verdicts) / accepted

    # --- the thread --------------------------------------------------------------------------
    def _run(self) -> None:
        while True:
            try:
                self._loop()
                return
            except Exception:  # a bug must not end deliveries: counted, logged, resumed
                self.metrics.uplink_errors.labels(kind="internal").inc()
                log.exception("uplink: internal error; resuming after a backoff")
                self.failures += 1
                with self._cond:
                    if self._stopping:
                        return
                    self._cond.wait(
                        backoff_delay(
                            self.failures, self.config.backoff_base_s, self.config.backoff_max_s
                        )
                    )

    def _loop(self) -> None:
        next_try = 0.0  # the next POST (after a failure: backoff)
        next_spool = 0.0  # the next spool commit (after a spool error: backoff)
        while True:
            with self._cond:
                now = time.monotonic()
                ready = self._handoff and (self.spool_error is None or now >= next_spool)
                if not ready and not self._stopping:
                    due = [t - now for t in (next_try, next_spool) if t > now]
                    busy = self.spool.depth or self._handoff
                    # Never longer than 1 s: the thread beats for the supervisor.
                    self._cond.wait(min(*due, 1.0) if due else (0.0 if busy else 1.0))
                if self._handoff and self.config.linger_s > 0 and not self._stopping:
                    # Let a batch fill: ticks of several cameras arrive close together.
                    deadline = time.monotonic() + self.config.linger_s
                    while len(self._handoff) < self._batch_limit and not self._stopping:
                        left = deadline - time.monotonic()
                        if left <= 0:
                            break
                        self._cond.wait(left)
                stopping = self._stopping
            self.heartbeat = now = time.monotonic()
            if self.spool_error is None or now >= next_spool or stopping:
                if not self._drain_to_spool():
                    self.spool_failures += 1
                    next_spool = now + backoff_delay(
                        self.spool_failures, self.config.backoff_base_s, self.config.backoff_max_s
                    )
                else:
                    self.spool_failures = 0
            if time.monotonic() >= next_try and (self.spool.depth or self._handoff):
                try:
                    if self.spool_error is None:
                        self._deliver_waiting(stopping)
                    else:
                        self._deliver_from_memory()
                    self.failures = 0
                    next_try = 0.0
                except (_Retry, sqlite3.Error) as exc:
                    if isinstance(exc, sqlite3.Error):
                        self._spool_failed(exc)
                    self.failures += 1
                    delay = backoff_delay(
                        self.failures, self.config.backoff_base_s, self.config.backoff_max_s
                    )
                    retry_after = exc.retry_after if isinstance(exc, _Retry) else 0.0
                    next_try = time.monotonic() + max(delay, retry_after)
            if stopping:
                return

    def _drain_to_spool(self) -> bool:
        """Commit the handoff to the spool; True when it is empty now. On a spool error the
        predictions stay in the handoff (counted, retried by the caller)."""
        with self._cond:
            items = list(self._handoff)
        if not items and self.spool_error is not None:
            try:  # nothing to store: check whether the spool can write again
                self.spool.probe()
            except sqlite3.Error as exc:
                self._spool_failed(exc)
                return False
            self._spool_ok()
        if items:
            try:
                floor = self.spool.last_seq
                dropped = self.spool.append([(pid, body) for _, pid, body in items])
            except sqlite3.Error as exc:
                self._spool_failed(exc)
                return False
            self._spool_ok()
            self._live.append((time.monotonic(), floor))
            self._live_floor()
            last = items[-1][0]
            with self._cond:  # put() may have dropped some meanwhile: remove by number
                while self._handoff and self._handoff[0][0] <= last:
                    self._handoff.popleft()
            if dropped:
                self.metrics.spool_dropped.inc(dropped)
        self.metrics.handoff_depth.set(len(self._handoff))
        self.metrics.spool_depth.set(self.spool.depth)
        self.metrics.spool_bytes.set(self.spool.nbytes)
        return not self._handoff

    def _live_floor(self) -> int | None:
        """The spool seq above which predictions are live (spooled within ``live_s``)."""
        now = time.monotonic()
        while self._live and now - self._live[0][0] > self.config.live_s:
            self._live.popleft()
        return self._live[0][1] if self._live else None

    def _spool_failed(self, exc: sqlite3.Error) -> None:
        kind = error_kind(exc)
        self.metrics.spool_errors.labels(kind=kind).inc()
        message = f"spool {kind}: {exc}"
        if kind not in self._spool_kinds_logged:  # once per kind until the spool works again
            self._spool_kinds_logged.add(kind)
            log.error("uplink: %s; predictions stay in memory and go out from there", message)
        self.spool_error = message

    def _spool_ok(self) -> None:
        if self.spool_error is not None:
            log.warning("uplink: the spool works again (%s before)", self.spool_error)
        self.spool_error = None
        self._spool_kinds_logged.clear()

    def _deliver_from_memory(self) -> None:
        """The spool is failing: post the handoff's oldest predictions from memory; they
        leave it on 2xx only (``_Retry`` otherwise)."""
        with self._cond:
            batch = [SpoolItem(n, pid, body) for n, pid, body in list(self._handoff)]
        batch = batch[: self._batch_limit]
        if batch:
            self._deliver(batch, self._forget, self._drop_unparked, live=True)

    def _forget(self, numbers: list[int]) -> None:
        gone = set(numbers)
        with self._cond:
            self._handoff = collections.deque(i for i in self._handoff if i[0] not in gone)
        self.metrics.handoff_depth.set(len(self._handoff))

    def _drop_unparked(self, item: SpoolItem, status: int, reason: str) -> None:
        self._forget([item.seq])
        self.metrics.uplink_errors.labels(kind="unparked").inc()
        log.error(
            "cloud refused prediction %s with HTTP %d and the spool cannot park it: dropped (%s)",
            item.id,
            status,
            reason[:300],
        )

    def _deliver_waiting(self, once: bool) -> None:
        """Post the spool's live predictions, then its oldest, until it is empty (or new
        items arrive)."""
        while self.spool.depth:
            floor = self._live_floor()
            batch = [] if floor is None else self.spool.peek_after(floor, self._batch_limit)
            live = bool(batch)
            batch = batch or self.spool.peek(self._batch_limit)
            if not batch:
                return
            self._deliver(batch, self.spool.remove, self.spool.park, live=live)
            self.metrics.spool_depth.set(self.spool.depth)
            self.metrics.spool_bytes.set(self.spool.nbytes)
            with self._cond:
                if self._handoff or once:
                    return  # spool the newcomers first so a crash cannot lose them

    def _deliver(
        self,
        batch: list[SpoolItem],
        remove: Callable[[list[int]], None],
        park: Callable[[SpoolItem, int, str], None],
        *,
        live: bool = False,
    ) -> None:
        """Deliver ``batch`` or raise ``_Retry``; on an ingest reply that accounts for the
        batch ``remove`` its seqs, bad items go to ``park`` (the spool's, or dropping from
        memory while the spool fails). ``live``: the batch is recent predictions, whose
        verdicts (``old``) /readyz weighs."""
        status, reply_text, content = self._post(batch)
        if 200 <= status < 300:
            verdict = self._verdict(content, len(batch))  # _Retry: nothing removed
            remove([item.seq for item in batch])
            self._delivered(verdict, live)
            if self.on_instructions is not None:
                self.on_instructions(verdict.instructions)
            self.sent += len(batch)
            self.last_success = time.time()
            self.last_error = None
            if self._batch_limit < self.config.batch:
                self._batch_limit = min(self.config.batch, self._batch_limit * 2)
            return
        self._refused(_refusal_status(status), f"HTTP {status}: {reply_text[:200]}")
        if status == 413 and len(batch) > 1:
            self._batch_limit = max(1, len(batch) // 2)
            log.warning(
                "cloud says 413 for %d predictions: batch limit now %d",
                len(batch),
                self._batch_limit,
            )
            self._deliver(batch[: len(batch) // 2], remove, park, live=live)
            self._deliver(batch[len(batch) // 2 :], remove, park, live=live)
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
            self._deliver(batch[:half], remove, park, live=live)
            self._deliver(batch[half:], remove, park, live=live)
            return
        item = batch[0]
        park(item, status, reply_text)
        self.metrics.parked.labels(status=str(status)).inc()
        self.metrics.uplink_errors.labels(kind="rejected").inc()
        log.error(
            "cloud refused prediction %s with HTTP %d, parked: %s",
            item.id,
            status,
            reply_text[:500],
        )

    def _verdict(self, content: bytes, sent: int) -> IngestVerdict:
        """The 2xx reply as an ingest reply that accounts for the ``sent`` predictions;
        anything else (a proxy's HTML page, other JSON) is ``_Retry("bad_reply")``."""
        try:
            verdict = IngestVerdict.model_validate_json(content)
            problem = verdict.problem(sent)
        except ValidationError as exc:
            first = exc.errors()[0]
            where = ".".join(map(str, first["loc"])) or "body"
            problem = f"not an ingest reply ({where}: {first['msg']})"
        if problem is not None:
            preview = content[:120].decode("utf-8", "replace")
            self._refused("bad_reply", f"2xx reply: {problem}: {preview!r}")
            self._fail("bad_reply", f"2xx from {self._url} but {problem}; nothing removed")
            raise _Retry("bad_reply")
        return verdict

    def _delivered(self, verdict: IngestVerdict, live: bool) -> None:
        self.refusals_in_row = 0
        self.metrics.uplink_sent.inc(verdict.accepted)
        self.metrics.uplink_duplicates.inc(verdict.duplicates)
        applied = verdict.accepted - verdict.late - verdict.old
        for name, count in (
            ("applied", applied),
            ("late", verdict.late),
            ("old", verdict.old),
            ("duplicate", verdict.duplicates),
        ):
            if count:
                self.metrics.uplink_verdicts.labels(verdict=name).inc(count)
        if live and verdict.accepted:
            self._verdicts.append((time.monotonic(), verdict.accepted, verdict.old))
            fraction = self.old_fraction
            self.metrics.uplink_old_fraction.set(0.0 if fraction is None else fraction)

    def _refused(self, status: str, detail: str) -> None:
        """The cloud answered without taking the batch (counted; /readyz weighs the run)."""
        self.refusals_in_row += 1
        self.metrics.uplink_refusals.labels(status=status).inc()
        self.last_refusal = {
            "status": status,
            "detail": detail[:300],
            "at": datetime.now(UTC).isoformat(),
            "in_a_row": self.refusals_in_row,
        }

    def _post(self, batch: list[SpoolItem]) -> tuple[int, str, bytes]:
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
        except httpx.DecodingError as exc:  # a body that is not the encoding it claims
            self.metrics.uplink_posts.labels(outcome="undecodable").inc()
            self._refused("bad_reply", f"{type(exc).__name__}: {exc}")
            self._fail("decode", f"reply from {self._url} cannot be decoded: {exc}")
            raise _Retry("decode") from exc
        except httpx.HTTPError as exc:  # redirects and whatever else httpx refuses
            self._fail("http", f"{type(exc).__name__}: {exc}")
            raise _Retry("http") from exc
        finally:
            self.metrics.uplink_post_seconds.observe(time.perf_counter() - started)
        self._last_headers = resp.headers
        self.metrics.uplink_posts.labels(outcome=str(resp.status_code)).inc()
        return resp.status_code, resp.text, resp.content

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
