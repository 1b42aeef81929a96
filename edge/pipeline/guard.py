"""The guard thread: every camera frame -> the separation monitor -> ``hrc/{cell}/guard``.

It runs beside the tick (never behind it): the zenoh callbacks hand it what they decoded and
return, and this thread alone calls the monitor (``edge.separation``: skeletons, telemetry
and geometry only, no model and no network) and puts the verdict on zenoh
(``shared.guard.GuardMessage``). A robot follows it without the cloud.

Handoff (DESIGN.md section 9: callbacks never block, every queue bounded, drops counted):

- frames: the newest pending frame per camera (a dict, at most ``max_cameras``); a frame
  that replaces one not yet evaluated is counted ``guard_frames_skipped{reason="coalesced"}``
  (when the thread is behind it evaluates the newest view, not a backlog);
- telemetry: the newest sample per robot (a newer one supersedes it: nothing is lost that
  the monitor would use; it keeps the robot's state, not a history);
- robot calibrations: the newest per robot;
- the predictor's camera verdicts (``camera_verdict``: was the tick P2's ``fail``), the
  newest per camera: a camera whose view is ``fail`` and empty is a camera fault to the
  monitor (unknown, not "nobody there"; docs/separation.md).
Each is a short lock and a ``Condition.notify``.

Publishing: one message per evaluated frame (``why="frame"``), and for every known cell at
least every ``interval_s`` without one (``why="interval"``: ``monitor.evaluate(now)``), so a
robot sees the monitor's stop (no fresh view, stale telemetry) rather than silence. A
monitor that raises is counted and published as a stop (``guard_error``).

``seq`` starts from the boot's wall time in microseconds and each message takes
``max(previous + 1, now in microseconds)``: strictly increasing within a run and, while the
wall clock does not step back, across restarts (a client refuses a lower seq: after a step
back the robot stays stopped until the clock passes the old seq, which fails safe).

Times on the monitor's calls are the edge's monotonic clock: a capture time (Unix seconds,
the camera's or robot's clock) maps to ``received_mono - max(0, received_wall - t)``.
"""

from __future__ import annotations

import logging
import re
import threading
import time
from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol

from edge.errors import ZenohError
from edge.metrics import EdgeMetrics
from shared.calibration import Calibration, RobotCalibration
from shared.guard import DEFAULT_VALID_FOR_S, Closest, GuardMessage
from shared.messages import Separation, SeparationPair
from shared.wire import Body, JointSamples

__all__ = ["GuardLoop", "Monitor", "to_message", "to_separation"]

log = logging.getLogger(__name__)

_SEVERITY = {"safe": 0, "caution": 1, "danger": 2}
_NOT_A_CODE = re.compile(r"[^a-z0-9_]+")


class Monitor(Protocol):
    """What the guard needs of ``edge.separation.SeparationMonitor`` (one per cell)."""

    def set_robot(self, pose: Any) -> None: ...

    def update_robot(self, robot: str, t_monotonic: float, q: Any, dq: Any) -> None: ...

    def update_camera(
        self,
        camera: str,
        t_monotonic: float,
        captured_at_unix: float,
        bodies: Any,
        calibration: Calibration | None,
    ) -> Any: ...

    def evaluate(self, now_monotonic: float) -> Any: ...

    def camera_verdict(self, camera: str, captured_at_unix: float, failed: bool) -> None: ...


@dataclass
class _Frame:
    cell: str
    camera: str
    t: float  # capture, Unix seconds
    bodies: tuple[Body, ...]
    calibration: Calibration | None
    received_wall: float
    received_mono: float


@dataclass
class _Sample:
    t: float
    q: Any
    dq: Any
    received_wall: float
    received_mono: float


def _text(value: Any) -> str:
    return str(getattr(value, "value", value))


def _code(value: Any) -> str:
    code = _NOT_A_CODE.sub("_", _text(value).lower()).strip("_")[:64]
    return code or "unknown"


def _finite_or_none(value: Any) -> float | None:
    if value is None:
        return None
    value = float(value)
    return value if value == value and abs(value) != float("inf") and value >= 0 else None


def to_message(
    result: Any,
    *,
    cell: str,
    edge_id: str,
    seq: int,
    sent_at: float,
    valid_for_s: float,
    captured_at: float | None = None,
) -> GuardMessage:
    """A monitor's ``SeparationResult`` as the guard message (level and speed checked: a
    result that is not a clean verdict becomes a stop)."""
    level = _text(result.level)
    speed = float(result.speed_scale)
    if level not in _SEVERITY or not 0.0 <= speed <= 1.0:  # NaN fails this too
        level, speed = "danger", 0.0
    if level == "danger":
        speed = 0.0
    closest = getattr(result, "closest", None)
    if closest is not None:
        closest = Closest(_text(closest.human_part), _text(closest.robot_link))
    at = getattr(result, "captured_at", None)
    at = _finite_or_none(at if at is not None else captured_at)
    return GuardMessage(
        cell_id=cell,
        edge_id=edge_id,
        seq=seq,
        captured_at=at,
        sent_at=sent_at,
        level=level,
        speed_scale=speed,
        separation_m=_finite_or_none(result.separation_m),
        protective_m=_finite_or_none(result.protective_m),
        closest=closest,
        reason=_code(result.reason),
        valid_for_s=valid_for_s,
    )


def to_separation(message: GuardMessage) -> Separation:
    """The verdict as a prediction's ``separation`` field."""
    closest = message.closest
    return Separation(
        level=message.level,
        speed_scale=message.speed_scale,
        separation_m=message.separation_m,
        protective_m=message.protective_m,
        reason=message.reason,
        closest=None
        if closest is None
        else SeparationPair(human_part=closest.human_part, robot_link=closest.robot_link),
    )


class GuardLoop:
    """The guard's handoff and thread (see the module doc).

    ``monitor_for(cell)`` makes a cell's monitor (called once per cell, on this thread);
    ``pose_for(calibration)`` turns a robot calibration into what ``set_robot`` takes (raises
    ``ValueError`` or ``LookupError`` for a model it cannot resolve); ``publish(cell,
    payload)`` puts a message on the cell's guard key and must not block.
    """

    def __init__(
        self,
        *,
        monitor_for: Callable[[str], Monitor],
        pose_for: Callable[[RobotCalibration], Any],
        publish: Callable[[str, bytes], None],
        metrics: EdgeMetrics,
        edge_id: str,
        cells: list[str],
        valid_for_s: float = DEFAULT_VALID_FOR_S,
        interval_s: float = 0.1,
        max_cameras: int = 32,
        max_robots: int = 32,
        max_cells: int = 16,
        wall: Callable[[], float] = time.time,
        mono: Callable[[], float] = time.monotonic,
    ) -> None:
        self.monitor_for = monitor_for
        self.pose_for = pose_for
        self.publish = publish
        self.metrics = metrics
        self.edge_id = edge_id
        self.valid_for_s = valid_for_s
        self.interval_s = interval_s
        self.max_cameras, self.max_robots, self.max_cells = max_cameras, max_robots, max_cells
        self.wall, self.mono = wall, mono
        self._cond = threading.Condition()
        self._frames: OrderedDict[tuple[str, str], _Frame] = OrderedDict()
        self._samples: dict[tuple[str, str], _Sample] = {}
        self._calibrations: dict[tuple[str, str], RobotCalibration] = {}
        self._verdicts: dict[tuple[str, str], tuple[float, bool]] = {}
        self._monitors: dict[str, Monitor | None] = {}  # None: its factory failed
        #: Held around every monitor call: the guard thread and ``evaluate`` (the tick's
        #: thread) share the monitors; a call is geometry only, so the hold is short.
        self._monitor_lock = threading.Lock()
        #: cell -> monotonic time of its last published message (cells known to the guard)
        self._last_sent: dict[str, float] = {}
        for cell in cells:
            if cell != "*":
                self._last_sent[cell] = float("-inf")
        self._seq = int(self.wall() * 1e6) - 1
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.heartbeat = self.mono()
        self.published = 0
        self.last: dict[str, GuardMessage] = {}
        #: cell -> (monotonic time, the monitor's result) of its last published message:
        #: a reference for viewers (the edge's ``/live``), nothing is copied
        self.results: dict[str, tuple[float, Any]] = {}

    # --- the callbacks' side: a short lock, never a wait ---------------------------------
    def on_frame(
        self,
        cell: str,
        camera: str,
        t: float,
        bodies: tuple[Body, ...],
        calibration: Calibration | None,
    ) -> None:
        entry = _Frame(cell, camera, t, bodies, calibration, self.wall(), self.mono())
        key = (cell, camera)
        with self._cond:
            if key in self._frames:
                self.metrics.guard_frames_skipped.labels(reason="coalesced").inc()
                del self._frames[key]  # re-insert: oldest pending first
            elif len(self._frames) >= self.max_cameras:
                self.metrics.guard_frames_skipped.labels(reason="too_many_cameras").inc()
                return
            self._frames[key] = entry
            self._cond.notify()

    def on_joints(self, cell: str, robot: str, samples: JointSamples) -> None:
        key = (cell, robot)
        sample = _Sample(
            float(samples.t[-1]), samples.q[-1], samples.dq[-1], self.wall(), self.mono()
        )
        with self._cond:
            pending = self._samples.get(key)
            if pending is None and len(self._samples) >= self.max_robots:
                self.metrics.guard_errors.labels(reason="too_many_robots").inc()
                return
            if pending is None or sample.t > pending.t:  # a late batch never rolls it back
                self._samples[key] = sample

    def on_robot_calibration(self, cell: str, robot: str, calibration: RobotCalibration) -> None:
        key = (cell, robot)
        with self._cond:
            if key not in self._calibrations and len(self._calibrations) >= self.max_robots:
                self.metrics.guard_errors.labels(reason="too_many_robots").inc()
                return
            self._calibrations[key] = calibration
            self._cond.notify()

    def camera_verdict(self, cell: str, camera: str, captured_at: float, failed: bool) -> None:
        """The predictor's verdict on one tick of a camera (``captured_at``: Unix capture
        time of its newest frame; ``failed``: the tick's safety state is ``fail``)."""
        key = (cell, camera)
        with self._cond:
            pending = self._verdicts.get(key)
            if pending is None and len(self._verdicts) >= self.max_cameras:
                self.metrics.guard_frames_skipped.labels(reason="too_many_cameras").inc()
                return
            if pending is None or captured_at >= pending[0]:
                self._verdicts[key] = (captured_at, failed)

    # --- lifecycle ----------------------------------------------------------------------
    def start(self) -> None:
        self._thread = threading.Thread(target=self._run, name="guard", daemon=True)
        self._thread.start()

    def stop(self, timeout: float = 2.0) -> None:
        self._stop.set()
        with self._cond:
            self._cond.notify_all()
        if self._thread is not None:
            self._thread.join(timeout)

    @property
    def alive(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    # --- the guard thread ---------------------------------------------------------------
    def _run(self) -> None:
        while not self._stop.is_set():
            self.heartbeat = self.mono()
            self.step(wait_s=self._wait_s())

    def _wait_s(self) -> float:
        if not self._last_sent:
            return self.interval_s
        due = min(self._last_sent.values()) + self.interval_s - self.mono()
        return min(max(due, 0.0), self.interval_s)

    def step(self, wait_s: float = 0.0) -> int:
        """One round: wait up to ``wait_s`` for input, apply calibrations, camera verdicts
        and telemetry, evaluate and publish every pending frame, then the cells due for an interval
        message. Returns the messages published (tests drive it directly)."""
        with self._cond:
            if not self._frames and not self._calibrations and wait_s > 0:
                self._cond.wait(wait_s)
            frames, self._frames = list(self._frames.values()), OrderedDict()
            samples, self._samples = self._samples, {}
            calibrations, self._calibrations = self._calibrations, {}
            verdicts, self._verdicts = self._verdicts, {}
        for (cell, robot), calibration in calibrations.items():
            self._set_robot(cell, robot, calibration)
        for (cell, camera), (at, failed) in verdicts.items():
            monitor = self._monitor(cell)
            if monitor is not None:
                self._guarded(
                    cell,
                    lambda m=monitor, c=camera, a=at, f=failed: m.camera_verdict(c, a, f),
                )
        for (cell, robot), s in samples.items():
            monitor = self._monitor(cell)
            if monitor is not None:
                t = s.received_mono - max(0.0, s.received_wall - s.t)
                self._guarded(
                    cell, lambda m=monitor, r=robot, t=t, s=s: m.update_robot(r, t, s.q, s.dq)
                )
        sent = 0
        for f in frames:
            monitor = self._monitor(f.cell)
            if monitor is None:
                if f.cell not in self._monitors:
                    self.metrics.guard_frames_skipped.labels(reason="too_many_cells").inc()
                else:
                    sent += self._send(f.cell, None, f.t, "frame", time.perf_counter())
                continue
            started = time.perf_counter()
            t = f.received_mono - max(0.0, f.received_wall - f.t)
            result = self._guarded(
                f.cell,
                lambda m=monitor, f=f, t=t: m.update_camera(
                    f.camera, t, f.t, f.bodies, f.calibration
                ),
            )
            sent += self._send(f.cell, result, f.t, "frame", started)
        now = self.mono()
        for cell, last in list(self._last_sent.items()):
            if now - last >= self.interval_s:
                monitor = self._monitor(cell)
                if monitor is None:
                    if cell in self._monitors:  # its factory failed: a stop, every interval
                        sent += self._send(cell, None, None, "interval", time.perf_counter())
                    else:  # more cells than max_cells: never evaluated
                        del self._last_sent[cell]
                    continue
                started = time.perf_counter()
                result = self._guarded(cell, lambda m=monitor, n=now: m.evaluate(n))
                sent += self._send(cell, result, None, "interval", started)
        return sent

    def _monitor(self, cell: str) -> Monitor | None:
        if cell in self._monitors:
            return self._monitors[cell]
        if len(self._monitors) >= self.max_cells:
            return None
        try:
            monitor = self.monitor_for(cell)
        except Exception:  # a configuration the monitor refuses: that cell's guard says stop
            self.metrics.guard_errors.labels(reason="monitor").inc()
            log.exception("no separation monitor for cell %s", cell)
            monitor = None
        self._monitors[cell] = monitor
        self._last_sent.setdefault(cell, float("-inf"))
        return monitor

    def evaluate(self, cell: str) -> GuardMessage | None:
        """The cell's verdict now, from any thread (the tick's ``Prediction.separation``);
        None for a cell the guard has not seen yet."""
        monitor = self._monitors.get(cell)
        if monitor is None:
            return None
        result = self._guarded(cell, lambda: monitor.evaluate(self.mono()))
        if result is None:
            return None
        return to_message(
            result,
            cell=cell,
            edge_id=self.edge_id,
            seq=0,
            sent_at=self.wall(),
            valid_for_s=self.valid_for_s,
        )

    def latest(self, cell: str) -> tuple[float, Any] | None:
        """(monotonic time, the monitor's ``SeparationResult``) of the cell's last published
        message, None before the first; for viewers, from any thread."""
        return self.results.get(cell)

    def latest_cells(self) -> list[str]:
        """The cells with a result (``dict.copy`` is one step under the GIL: no lock)."""
        return sorted(self.results.copy())

    def robot_capsules(self, cell: str) -> list:
        """The cell's robots' capsules in the world frame at their newest telemetry (the
        monitor's ``robot_capsules``), computed on the caller's thread; [] for a cell
        without a monitor (or a monitor that cannot say)."""
        monitor = self._monitors.get(cell)
        capsules = getattr(monitor, "robot_capsules", None)
        if capsules is None:
            return []
        try:
            return capsules()
        except Exception:  # a viewer's question never fails the guard
            log.exception("robot capsules of %s", cell)
            return []

    def _set_robot(self, cell: str, robot: str, calibration: RobotCalibration) -> None:
        if calibration.robot_id != robot:
            self.metrics.guard_errors.labels(reason="robot_id").inc()
            log.warning(
                "robot calibration on %s/%s names robot %r: ignored",
                cell,
                robot,
                calibration.robot_id,
            )
            return
        monitor = self._monitor(cell)
        if monitor is None:
            return
        try:
            pose = self.pose_for(calibration)
        except (ValueError, LookupError, OSError) as exc:
            self.metrics.guard_errors.labels(reason="robot_model").inc()
            log.warning("robot calibration %s/%s: %s", cell, robot, exc)
            return
        self._guarded(cell, lambda: monitor.set_robot(pose))

    def _guarded(self, cell: str, call: Callable[[], Any]) -> Any:
        """``call()`` under the monitors' lock; an exception is counted, logged and answered
        with None (a stop)."""
        try:
            with self._monitor_lock:
                return call()
        except Exception:  # a monitor bug must stop the robot, not the guard thread
            self.metrics.guard_errors.labels(reason="monitor").inc()
            log.exception("separation monitor of %s failed", cell)
            return None

    def _send(
        self, cell: str, result: Any, captured_at: float | None, why: str, started: float
    ) -> int:
        self._seq = max(self._seq + 1, int(self.wall() * 1e6))
        try:
            if result is None:
                raise ValueError("no result")
            message = to_message(
                result,
                cell=cell,
                edge_id=self.edge_id,
                seq=self._seq,
                sent_at=self.wall(),
                valid_for_s=self.valid_for_s,
                captured_at=captured_at,
            )
        except Exception as exc:  # a result that is not a verdict: publish a stop instead
            if result is not None:
                self.metrics.guard_errors.labels(reason="monitor").inc()
                log.warning("guard result of %s unusable: %s", cell, exc)
            message = GuardMessage(
                cell_id=cell,
                edge_id=self.edge_id,
                seq=self._seq,
                captured_at=None,
                sent_at=self.wall(),
                level="danger",
                speed_scale=0.0,
                separation_m=None,
                protective_m=None,
                closest=None,
                reason="guard_error",
                valid_for_s=self.valid_for_s,
            )
        self._last_sent[cell] = self.mono()  # also on failure: retried next interval, no spin
        try:
            self.publish(cell, message.encode())
        except ZenohError as exc:  # the next frame tries again
            self.metrics.guard_errors.labels(reason="publish").inc()
            log.warning("publishing the guard of %s failed: %s", cell, exc)
            return 0
        self.last[cell] = message
        if result is not None:
            self.results[cell] = (self._last_sent[cell], result)
        self.published += 1
        self.metrics.guard_published.labels(cell, why).inc()
        self.metrics.guard_level.labels(cell).set(_SEVERITY[message.level])
        self.metrics.guard_seconds.observe(time.perf_counter() - started)
        return 1
