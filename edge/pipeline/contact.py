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
model is not run (contact null) but eq. (1) is still reported. A result older than
``max_age`` is not used (telemetry stopped): the prediction then says contact null and
``contact_threshold`` null, never a stale "no contact".

Ring buffer drop policy: the oldest samples are overwritten (only the last W are ever used);
a batch whose first time is not after the previous sample is dropped and counted
(``telemetry_dropped{reason="out_of_order"}``).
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
from shared.vocab import ContactType
from shared.wire import JointSamples

__all__ = ["ContactMonitor", "ContactResult", "RobotBuffer", "normalise_window"]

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
    estimate: ContactEstimate | None  # None until W samples exist
    threshold: bool  # P2 eq. (1) fired on a sample of the window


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


class ContactMonitor:
    """Per-robot buffers, the contact thread, and the latest result per cell."""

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
        self._buffers: dict[tuple[str, str], RobotBuffer] = {}
        self._since: dict[tuple[str, str], int] = {}
        self._due: set[tuple[str, str]] = set()
        self._results: dict[tuple[str, str], ContactResult] = {}
        self._cond = threading.Condition()
        self._stopping = False
        self._thread: threading.Thread | None = None
        self.runs = 0
        self.errors = 0

    # --- zenoh callback side (never blocks beyond a short lock) -------------------------------
    def on_samples(self, cell: str, robot: str, samples: JointSamples) -> None:
        key = (cell, robot)
        with self._cond:
            buf = self._buffers.get(key)
            if buf is None:
                buf = self._buffers[key] = RobotBuffer(self.capacity, self.thresholds)
                self._since[key] = 0
        if samples.t[0] <= buf.last_t:
            self.metrics.telemetry_dropped.labels(reason="out_of_order").inc()
            return
        buf.append(samples)
        self.metrics.telemetry_samples.labels(robot=robot).inc(len(samples))
        with self._cond:
            self._since[key] += len(samples)
            if self._since[key] >= self.stride:
                self._since[key] = 0
                self._due.add(key)
                self._cond.notify()

    # --- results ------------------------------------------------------------------------------
    def latest(self, cell: str) -> tuple[ContactEstimate | None, bool | None]:
        """(contact estimate, eq. (1) fired) for ``cell`` from its robots' fresh results.

        Several robots in one cell: a contact label other than ``no_contact`` wins over
        ``no_contact`` (the most confident one), and eq. (1) counts if it fired for any.
        ``(None, None)`` when no robot of the cell has a fresh result.
        """
        now = time.monotonic()
        with self._cond:
            fresh = [
                r
                for (c, _), r in self._results.items()
                if c == cell and now - r.received <= self.max_age_s
            ]
        if not fresh:
            return None, None
        threshold = any(r.threshold for r in fresh)
        estimates = [r.estimate for r in fresh if r.estimate is not None]
        if not estimates:
            return None, threshold

        def severity(e: ContactEstimate) -> tuple[bool, float]:
            return (e.label != ContactType.NO_CONTACT, e.confidence)

        return max(estimates, key=severity), threshold

    def result(self, cell: str, robot: str) -> ContactResult | None:
        with self._cond:
            return self._results.get((cell, robot))

    def buffers(self) -> dict[tuple[str, str], RobotBuffer]:
        """Every robot's ring buffer by (cell, robot) (a new dict; the buffers are shared)."""
        with self._cond:
            return dict(self._buffers)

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
            buffers = [(key, self._buffers[key]) for key in due]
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
            estimate = None
            if has_window and probs is not None:
                best = int(np.argmax(probs[row]))
                estimate = ContactEstimate(
                    label=labels[best], confidence=float(np.clip(probs[row][best], 0.0, 1.0))
                )
            if self.live is not None:
                row_probs = probs[row] if estimate is not None and probs is not None else None
                self.live.record_contact(*key, _decision(last_t, now, estimate, row_probs, fired))
            if has_window:
                row += 1
            results[key] = ContactResult(key[0], key[1], last_t, now, estimate, fired)
        with self._cond:
            self._results.update(results)
        for (_, robot), result in results.items():  # counted once the results are visible
            self.metrics.contact_runs.labels(robot=robot).inc()
            if result.threshold:
                self.metrics.contact_threshold_fired.labels(robot=robot).inc()
        self.runs += len(results)
        return len(results)

    def _run(self) -> None:
        while True:
            with self._cond:
                while not self._due and not self._stopping:
                    self._cond.wait()
                if self._stopping:
                    return
            self.run_due()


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
