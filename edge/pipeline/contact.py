"""Contact detection on robot telemetry: P2's 1D-CNN every ``stride`` samples, eq. (1) beside it.

Per robot a bounded ring buffer holds the newest samples as rows of 28 features (tau_j,
tau_ext, q, dq; 7 each, P2 eq. 2-6). The zenoh callback only appends (a numpy copy under a
short lock). Every ``stride`` samples (default 10 at 200 Hz: 20 runs/s) the robot is marked due;
the contact thread takes the last ``W`` samples of every due robot, normalises them with the
manifest's mean/std, runs the model once for all of them and stores the result.

A result reports both detectors over the same window of the last ``W`` samples (1 s at the
defaults): the model's label and confidence, and whether eq. (1) fired on any sample of the
window. Taking the window, not only the newest samples, means a spike stays visible for W
samples, longer than the gap between two camera ticks, so no prediction misses it. The two
may disagree (eq. (1) fires, the model says ``no_contact``): the prediction carries both and
the cloud decides. Until W samples exist the
model is not run but eq. (1) is still reported.

Unknown is not safe (DESIGN.md section 8). A cell whose telemetry is expected (a robot of it
configured in ``expected``, or seen once in this run) and gives nothing usable reports
``ContactReading.unknown`` with a reason, never a stale or guessed ``no_contact``:
``missing`` (configured but never heard, or fewer than W samples yet), ``stale`` (nothing
accepted or computed within ``max_age``), ``out_of_order`` (the robot's clock stepped back:
batches dropped, or the buffer was resynchronised and is refilling), ``model_failed`` (the
model raised or gave non-finite numbers). Among several robots of one cell an incidental
contact wins, then unknown, then the other contacts, then ``no_contact``.

Ring buffer drop policy: the oldest samples are overwritten (only the last W are ever used).
A batch whose first time is not after the previous sample is dropped and counted
(``telemetry_dropped{reason="out_of_order"}``): a reordered or repeated batch. A robot clock
step back must not drop everything forever: when the step is at least ``resync_step_s``, or
nothing has been accepted for ``max_age``, the buffer is cleared and restarts on the new
timeline (``telemetry_resyncs``); contact is ``out_of_order`` until W new samples exist.
A robot silent for ``expire_after_s`` loses its buffer (memory back, a slot for another
robot); its cell stays expected, so it reports ``missing``, not "no telemetry".

The contact thread survives any exception (counted ``tick_errors{reason="contact_internal"}``,
logged with its trace) and beats ``heartbeat`` for the supervisor.
"""

from __future__ import annotations

import logging
import threading
import time
from dataclasses import dataclass

import numpy as np

from edge.errors import EdgeError
from edge.inference.models import OnnxModel
from edge.metrics import EdgeMetrics
from edge.model_contract import CONTACT_FEATURES
from edge.pipeline.live import ContactDecision, LiveCapture
from shared.messages import ContactEstimate
from shared.vocab import ContactType, ContactUnknown
from shared.wire import JointSamples

__all__ = ["ContactMonitor", "ContactReading", "ContactResult", "RobotBuffer", "normalise_window"]

log = logging.getLogger(__name__)


def normalise_window(rows: np.ndarray, mean: np.ndarray, std: np.ndarray) -> np.ndarray:
    """The model's ``window`` for one robot, float32 [W, 28]: ``(rows - mean) / std`` per
    column, with the manifest's ``mean``/``std`` (``ContactShape``); ``rows`` as
    ``RobotBuffer.take`` returns them (oldest first). Shared with int8 calibration
    (``edge.train.calibration_data``) and training."""
    return ((rows - mean) / std).astype(np.float32, copy=False)


@dataclass(frozen=True)
class ContactResult:
    """The newest contact assessment of one robot."""

    cell: str
    robot: str
    sample_time: float  # robot time of the newest sample in the window (Unix seconds)
    received: float  # time.monotonic() when computed
    estimate: ContactEstimate | None  # None until W samples exist, or when the model failed
    threshold: bool  # P2 eq. (1) fired on a sample of the window
    failed: bool = False  # the model raised or gave non-finite numbers for this window


@dataclass(frozen=True)
class ContactReading:
    """What a prediction says about its cell's contact: an estimate, or ``unknown`` with the
    reason (never both), and eq. (1) over the fresh results (None without any)."""

    estimate: ContactEstimate | None
    threshold: bool | None
    unknown: ContactUnknown | None

    @classmethod
    def no_telemetry(cls) -> ContactReading:
        """A cell without robot telemetry expected: nothing to say (the cloud may use
        ``no_contact`` for it, DESIGN.md section 8)."""
        return cls(None, None, None)


class RobotBuffer:
    """Ring buffer of one robot's newest samples; thread-safe."""

    def __init__(self, capacity: int, thresholds: np.ndarray) -> None:
        self.capacity = capacity
        self._rows = np.zeros((capacity, len(CONTACT_FEATURES)), dtype=np.float32)
        self._times = np.zeros(capacity, dtype=np.float64)
        self._next = 0
        self.count = 0  # samples held, <= capacity
        self.total = 0  # samples ever appended
        self.last_t = -np.inf
        self._thresholds = thresholds
        self._lock = threading.Lock()

    def append(self, samples: JointSamples) -> int:
        """Append a batch (oldest first); returns the number of samples stored."""
        rows = np.concatenate([samples.tau_j, samples.tau_ext, samples.q, samples.dq], axis=1)
        times = samples.t
        if len(rows) > self.capacity:
            rows, times = rows[-self.capacity :], times[-self.capacity :]
        n = len(rows)
        with self._lock:
            end = self._next + n
            if end <= self.capacity:
                self._rows[self._next : end] = rows
                self._times[self._next : end] = times
            else:
                first = self.capacity - self._next
                self._rows[self._next :] = rows[:first]
                self._times[self._next :] = times[:first]
                self._rows[: n - first] = rows[first:]
                self._times[: n - first] = times[first:]
            self._next = end % self.capacity
            self.count = min(self.capacity, self.count + n)
            self.total += len(samples)
            self.last_t = float(times[-1])
        return n

    def take(self, window: int) -> tuple[np.ndarray | None, float, bool]:
        """(the last ``window`` rows oldest first, or None while fewer are held; the newest
        sample time; whether P2 eq. (1) fires on any of the last ``window`` samples)."""
        with self._lock:
            n = min(window, self.count)
            idx = (self._next - n + np.arange(n)) % self.capacity
            rows = self._rows[idx].copy()
            last_t = self.last_t
        # eq. (1): |tau_ext_j| > eps_j on any joint j of any sample (columns 7..13).
        fired = bool((np.abs(rows[:, 7:14]) > self._thresholds).any())
        return (rows if n == window else None), last_t, fired

    def recent_tau_ext(self, count: int) -> tuple[np.ndarray, np.ndarray]:
        """A copy of the newest ``count`` (at most) samples: times [n] and tau_ext [n, 7],
        oldest first (for the live view; the copy is taken under the lock)."""
        with self._lock:
            n = min(count, self.count)
            idx = (self._next - n + np.arange(n)) % self.capacity
            return self._times[idx].copy(), self._rows[idx, 7:14].copy()

    def reset(self) -> None:
        """Forget every sample (a robot clock step: the old timeline is not continued)."""
        with self._lock:
            self._next = 0
            self.count = 0
            self.last_t = -np.inf


class _Robot:
    """Bookkeeping of one robot beside its buffer (guarded by the monitor's condition)."""

    def __init__(self, buffer: RobotBuffer, now: float) -> None:
        self.buffer = buffer
        self.since = 0  # samples since the last run
        self.accepted_at = now  # time.monotonic() of the newest accepted batch
        self.rejected = False  # batches were dropped as out of order since the last accepted
        self.resynced = False  # the buffer restarted on a new timeline; cleared by a result


class ContactMonitor:
    """Per-robot buffers, the contact thread, and the latest result per robot."""

    def __init__(
        self,
        model: OnnxModel,
        *,
        mean: np.ndarray,
        std: np.ndarray,
        thresholds: list[float],
        window: int,
        stride: int,
        capacity: int,
        max_age_s: float,
        metrics: EdgeMetrics,
        expected: list[tuple[str, str]] | None = None,
        max_robots: int = 16,
        resync_step_s: float = 1.0,
        expire_after_s: float = 60.0,
        live: LiveCapture | None = None,
    ) -> None:
        if capacity < window:
            raise EdgeError(f"telemetry buffer of {capacity} samples is shorter than W={window}")
        self.model = model
        self.mean = mean.astype(np.float32)
        self.std = std.astype(np.float32)
        self.thresholds = np.asarray(thresholds, dtype=np.float32)
        self.window = window
        self.stride = stride
        self.capacity = capacity
        self.max_age_s = max_age_s
        self.metrics = metrics
        #: The live view's capture; None (the default) records nothing.
        self.live = live
        self.max_robots = max_robots
        self.resync_step_s = resync_step_s
        self.expire_after_s = expire_after_s
        self._expected = set(expected or ())  # configured robots: expected from the start
        self._expected_cells = {cell for cell, _ in self._expected}  # + cells seen once
        self._robots: dict[tuple[str, str], _Robot] = {}
        self._due: set[tuple[str, str]] = set()
        self._results: dict[tuple[str, str], ContactResult] = {}
        self._cond = threading.Condition()
        self._stopping = False
        self._thread: threading.Thread | None = None
        self.heartbeat = time.monotonic()
        self.runs = 0
        self.errors = 0

    # --- zenoh callback side (never blocks beyond a short lock) -------------------------------
    def on_samples(self, cell: str, robot: str, samples: JointSamples) -> bool:
        """Take one telemetry batch; False when it was dropped (counted by reason)."""
        key = (cell, robot)
        now = time.monotonic()
        with self._cond:
            state = self._robots.get(key)
            if state is None:
                if len(self._robots) >= self.max_robots:
                    self.metrics.telemetry_dropped.labels(reason="too_many_robots").inc()
                    return False
                state = self._robots[key] = _Robot(RobotBuffer(self.capacity, self.thresholds), now)
                self._expected_cells.add(cell)
            buf = state.buffer
            if samples.t[0] <= buf.last_t:
                step = buf.last_t - float(samples.t[0])
                if step < self.resync_step_s and now - state.accepted_at <= self.max_age_s:
                    state.rejected = True
                    self.metrics.telemetry_dropped.labels(reason="out_of_order").inc()
                    return False
                # The robot's clock stepped back: restart on its new timeline.
                buf.reset()
                state.resynced, state.rejected, state.since = True, False, 0
                self._results.pop(key, None)
                self.metrics.telemetry_resyncs.labels(robot=robot).inc()
                log.warning(
                    "robot %s/%s: sample time went back %.3f s; telemetry resynchronised",
                    cell,
                    robot,
                    step,
                )
            buf.append(samples)
            state.accepted_at, state.rejected = now, False
            state.since += len(samples)
            if state.since >= self.stride:
                state.since = 0
                self._due.add(key)
                self._cond.notify()
        self.metrics.telemetry_samples.labels(robot=robot).inc(len(samples))
        return True

    # --- results ------------------------------------------------------------------------------
    def latest(self, cell: str) -> ContactReading:
        """The cell's contact from its robots' results (see the module doc for the rules)."""
        now = time.monotonic()
        with self._cond:
            if cell not in self._expected_cells:
                return ContactReading.no_telemetry()
            keys = {k for k in self._robots if k[0] == cell}
            keys |= {k for k in self._expected if k[0] == cell}
            readings = [self._reading(k, now) for k in sorted(keys)]
        if not readings:  # seen once, then expired: still expected
            return ContactReading(None, None, ContactUnknown.MISSING)
        fresh = [threshold for _, threshold, _ in readings if threshold is not None]
        threshold = any(fresh) if fresh else None
        unknown = [u for _, _, u in readings if u is not None]
        estimates = [e for e, _, _ in readings if e is not None]
        incidental = [e for e in estimates if e.label in _INCIDENTAL]
        if incidental:
            return ContactReading(max(incidental, key=lambda e: e.confidence), threshold, None)
        if unknown:
            return ContactReading(None, threshold, min(unknown, key=_UNKNOWN_ORDER.index))

        def severity(e: ContactEstimate) -> tuple[bool, float]:
            return (e.label != ContactType.NO_CONTACT, e.confidence)

        return ContactReading(max(estimates, key=severity), threshold, None)

    def _reading(
        self, key: tuple[str, str], now: float
    ) -> tuple[ContactEstimate | None, bool | None, ContactUnknown | None]:
        """(estimate, eq. (1), unknown reason) of one robot; under ``_cond``."""
        state = self._robots.get(key)
        if state is None:
            return None, None, ContactUnknown.MISSING
        result = self._results.get(key)
        stale = now - state.accepted_at > self.max_age_s
        if result is None or stale or now - result.received > self.max_age_s:
            if state.rejected or state.resynced:
                return None, None, ContactUnknown.OUT_OF_ORDER
            return None, None, (ContactUnknown.STALE if stale else ContactUnknown.MISSING)
        if result.failed:
            return None, result.threshold, ContactUnknown.MODEL_FAILED
        if result.estimate is None:
            reason = ContactUnknown.OUT_OF_ORDER if state.resynced else ContactUnknown.MISSING
            return None, result.threshold, reason
        return result.estimate, result.threshold, None

    def result(self, cell: str, robot: str) -> ContactResult | None:
        with self._cond:
            return self._results.get((cell, robot))

    def buffers(self) -> dict[tuple[str, str], RobotBuffer]:
        """Every robot's ring buffer by (cell, robot) (a new dict; the buffers are shared)."""
        with self._cond:
            return {key: state.buffer for key, state in self._robots.items()}

    @property
    def robots(self) -> int:
        with self._cond:
            return len(self._robots)

    def expire(self) -> list[tuple[str, str]]:
        """Forget robots silent for ``expire_after_s`` (their cells stay expected)."""
        now = time.monotonic()
        with self._cond:
            gone = [k for k, r in self._robots.items() if now - r.accepted_at > self.expire_after_s]
            for key in gone:
                del self._robots[key]
                self._results.pop(key, None)
                self._due.discard(key)
        for cell, robot in gone:
            log.warning(
                "robot %s/%s silent for %.0f s: slot expired", cell, robot, self.expire_after_s
            )
        return gone

    # --- the contact thread -------------------------------------------------------------------
    def start(self) -> None:
        self._thread = threading.Thread(target=self._run, name="contact", daemon=True)
        self._thread.start()

    @property
    def alive(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    def stop(self, timeout: float = 2.0) -> None:
        with self._cond:
            self._stopping = True
            self._cond.notify()
        if self._thread is not None:
            self._thread.join(timeout)

    def run_due(self) -> int:
        """Run the model for every robot that is due; returns how many results were made."""
        with self._cond:
            due, self._due = sorted(self._due), set()
            buffers = [(key, self._robots[key].buffer) for key in due if key in self._robots]
        windows: list[np.ndarray] = []
        pending: list[tuple[tuple[str, str], float, bool, bool]] = []
        for key, buf in buffers:
            rows, last_t, fired = buf.take(self.window)
            if rows is not None:
                windows.append(normalise_window(rows, self.mean, self.std))
            pending.append((key, last_t, fired, rows is not None))
        probs = None
        if windows:
            started = time.perf_counter()
            try:
                probs = self.model.run(window=np.stack(windows).astype(np.float32))
            except EdgeError as exc:
                self.errors += 1
                self.metrics.tick_errors.labels(reason="contact_model").inc()
                log.error("contact model failed: %s", exc)
            self.metrics.inference_seconds.labels(model="contact").observe(
                time.perf_counter() - started
            )
        labels = list(ContactType)
        now = time.monotonic()
        results = {}
        row = 0
        for key, last_t, fired, has_window in pending:
            estimate, failed, p = None, False, None
            if has_window:
                p = None if probs is None else np.asarray(probs[row])
                if p is None or not np.isfinite(p).all():
                    failed = True
                    if p is not None:
                        self.metrics.tick_errors.labels(reason="contact_non_finite").inc()
                else:
                    best = int(np.argmax(p))
                    estimate = ContactEstimate(
                        label=labels[best], confidence=float(np.clip(p[best], 0.0, 1.0))
                    )
                row += 1
            if self.live is not None:
                shown = p if estimate is not None else None
                self.live.record_contact(*key, _decision(last_t, now, estimate, shown, fired))
            results[key] = ContactResult(key[0], key[1], last_t, now, estimate, fired, failed)
        with self._cond:
            for key, result in results.items():
                state = self._robots.get(key)
                if state is None:
                    continue  # expired meanwhile
                if result.estimate is not None:
                    state.resynced = False
                self._results[key] = result
        for (_, robot), result in results.items():  # counted once the results are visible
            self.metrics.contact_runs.labels(robot=robot).inc()
            if result.threshold:
                self.metrics.contact_threshold_fired.labels(robot=robot).inc()
        self.runs += len(results)
        return len(results)

    def _run(self) -> None:
        while True:
            self.heartbeat = time.monotonic()
            with self._cond:
                if not self._due and not self._stopping:
                    self._cond.wait(0.5)  # wakes to beat and to expire silent robots
                if self._stopping:
                    return
            try:
                self.expire()
                if self._due:
                    self.run_due()
            except Exception:  # a bug must not end contact detection: counted, traced, go on
                self.errors += 1
                self.metrics.tick_errors.labels(reason="contact_internal").inc()
                log.exception("contact thread: run failed")


_INCIDENTAL = (ContactType.INCIDENTAL_LINK5, ContactType.INCIDENTAL_LINK6)
_UNKNOWN_ORDER = [
    ContactUnknown.MODEL_FAILED,
    ContactUnknown.OUT_OF_ORDER,
    ContactUnknown.STALE,
    ContactUnknown.MISSING,
]


def _decision(
    sample_time: float,
    now: float,
    estimate: ContactEstimate | None,
    probs: np.ndarray | None,
    fired: bool,
) -> ContactDecision:
    return ContactDecision(
        sample_time=sample_time,
        received=now,
        label=None if estimate is None else estimate.label.value,
        confidence=None if estimate is None else estimate.confidence,
        probs=None if probs is None else tuple(float(v) for v in probs),
        threshold=fired,
    )
