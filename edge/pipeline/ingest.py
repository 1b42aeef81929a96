"""Ingest: zenoh samples -> per-camera bounded histories and per-robot telemetry buffers.

The callbacks run on zenoh's threads and never block: they decode the msgpack map
(``shared.wire``: validation, no image decoding), read the image header's size (a few bytes),
append to bounded deques and mark the camera due; JPEG decoding, cropping and inference
happen on the worker thread (``edge.pipeline.predictor``). Every accepted frame, telemetry
batch and robot calibration (``hrc/{cell}/robot/{robot}/calibration``) is also marked for the
guard thread (``edge.pipeline.guard``: its own bounded, non-blocking handoff). Anything
malformed is counted in
``frames_dropped{reason}`` / ``telemetry_dropped{reason}`` (the reason is the error's own
code, ``shared.wire.WireReason``) and dropped; good frames keep flowing.

Per camera two histories, because the two streams look back differently far (DESIGN.md
section 5): RGB keeps ``N * T`` frames (15 * 4 = 60), the skeleton ``N_s * T_s`` (50 * 6 =
300) bodies; older entries fall out (drop-oldest, counted as ``history_evicted``: that is
normal operation, not loss). A camera is due for a tick every ``stride`` frames (its own
while ``edge.pipeline.keepup`` slows it: ``set_stride``); a camera
whose previous tick has not been taken yet is not queued twice (the later tick covers it;
``ticks_skipped`` counts what was coalesced).

Bounds on what the network can make us hold: at most ``max_cameras`` cameras (further ids
are dropped, counted ``too_many_cameras``), ``max_calibrations`` calibrations per camera,
``history_max_bytes`` of encoded images per camera (the oldest frames leave first, counted
as ``history_evicted{stream="rgb"}``); robots are bounded by the contact monitor
(``edge.pipeline.contact``).

Old frames never mix with new (DESIGN.md section 9):
- a frame whose time is more than ``max_skew_s`` from the edge's clock (future or past) is
  dropped and counted (``frames_dropped{reason="clock"}``): the camera's clock is wrong or
  the frame is a replay; judging it would date the prediction wrongly;
- a frame more than ``gap_s`` after (or any time before) the camera's previous frame resets
  the camera's histories (``history_resets{camera}``): a tick never samples across a gap;
- a camera silent for ``expire_after_s`` loses its slot (``expire()``, called by the worker);
  ``frame_ages()`` feeds ``hrc_edge_camera_frame_age_seconds`` and ``/readyz``.
"""

from __future__ import annotations

import collections
import logging
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from edge.errors import ZenohError
from edge.images import image_size
from edge.metrics import EdgeMetrics
from edge.pipeline.contact import ContactMonitor
from edge.pipeline.guard import GuardLoop
from edge.zenoh_config import declare_subscriber, undeclare
from shared.calibration import Calibration
from shared.errors import KeyExprError
from shared.keys import Stream, parse_key, wildcard
from shared.wire import (
    Body,
    Image,
    WireError,
    WireReason,
    decode_calibration,
    decode_frame,
    decode_joints,
    decode_robot_calibration,
)

__all__ = ["CameraHistory", "FrameEntry", "Ingest", "LatestFrame", "TickRequest"]

log = logging.getLogger(__name__)


@dataclass(eq=False)
class FrameEntry:
    """One received frame in a camera's RGB history. ``cache`` belongs to the worker thread
    (crops and overlays computed once per frame, reused by later ticks)."""

    seq: int
    t: float
    rgb: Image
    bodies: tuple[Body, ...]
    calibration_id: str | None
    cache: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class TickRequest:
    """A snapshot of one camera at a tick, handed to the worker."""

    cell: str
    camera: str
    tick: int  # per-camera tick number in this run
    frames: list[FrameEntry]  # RGB history, oldest first
    skeletons: list[tuple[Body, ...]]  # skeleton history, oldest first
    calibration: Calibration | None  # the newest frame's calibration, if known
    due_at: float  # time.monotonic() when the tick became due


@dataclass(frozen=True)
class LatestFrame:
    """A camera's frame and its calibration (references, for the live view)."""

    cell: str
    camera: str
    frame: FrameEntry
    calibration: Calibration | None
    received_at: float  # time.monotonic() when the camera's newest frame arrived


class CameraHistory:
    """The bounded histories and tick bookkeeping of one camera (thread-safe)."""

    def __init__(self, cell: str, camera: str, rgb_len: int, skeleton_len: int) -> None:
        self.cell, self.camera = cell, camera
        self.frames: collections.deque[FrameEntry] = collections.deque(maxlen=rgb_len)
        self.skeletons: collections.deque[tuple[Body, ...]] = collections.deque(maxlen=skeleton_len)
        self.since_tick = 0
        self.ticks = 0
        self.stride: int | None = None  # None: the ingest's; set while the models are behind
        self.received = 0  # frames accepted (the offered rate of edge.pipeline.keepup)
        self.due_at: float | None = None
        self.last_seq: int | None = None
        self.last_at: float | None = None  # time.monotonic() of the newest frame
        self.calibrations: collections.OrderedDict[str, Calibration] = collections.OrderedDict()
        self.bytes = 0  # encoded image bytes in ``frames``
        self.last_t: float | None = None  # the newest frame's time (Unix seconds)
        self.received_at = time.monotonic()  # when the newest frame arrived
        self.lock = threading.Lock()

    def reset(self) -> None:
        """Forget the histories (a gap or a time step): the next tick starts afresh."""
        self.frames.clear()
        self.skeletons.clear()
        self.bytes = 0
        self.since_tick = 0
        self.due_at = None


class Ingest:
    """Subscribers and the state they fill; the worker takes ``TickRequest`` s from it."""

    def __init__(
        self,
        *,
        metrics: EdgeMetrics,
        contact: ContactMonitor | None,
        cells: list[str],
        rgb_history: int,
        skeleton_history: int,
        stride: int,
        max_cameras: int = 32,
        max_calibrations: int = 4,
        history_max_bytes: int = 256 * 1024 * 1024,
        max_skew_s: float = 5.0,
        gap_s: float = 2.0,
        expire_after_s: float = 60.0,
        clock: Callable[[], float] = time.time,
        guard: GuardLoop | None = None,
    ) -> None:
        self.metrics = metrics
        self.contact = contact
        #: The guard thread's handoff: every accepted frame, telemetry batch and robot
        #: calibration is marked there too (non-blocking; ``edge.pipeline.guard``).
        self.guard = guard
        self.cells = cells
        self.rgb_history = rgb_history
        self.skeleton_history = skeleton_history
        self.stride = stride
        self.max_cameras = max_cameras
        self.max_calibrations = max_calibrations
        self.history_max_bytes = history_max_bytes
        self.max_skew_s = max_skew_s
        self.gap_s = gap_s
        self.expire_after_s = expire_after_s
        self.clock = clock  # the edge's wall clock, that frame times are judged against
        self.cameras: dict[tuple[str, str], CameraHistory] = {}
        self._due: collections.OrderedDict[tuple[str, str], None] = collections.OrderedDict()
        self._cond = threading.Condition()
        self._subscribers: list[Any] = []
        self.frames_received = 0
        self.frames_dropped = 0

    # --- zenoh wiring -------------------------------------------------------------------------
    def subscribe(self, session: Any) -> None:
        """Declare the frame, calibration and joints subscribers for every configured cell."""
        for cell in self.cells:
            c = None if cell == "*" else cell
            self._subscribers += [
                declare_subscriber(session, wildcard(Stream.FRAME, c), self._on_frame_sample),
                declare_subscriber(
                    session, wildcard(Stream.CALIBRATION, c), self._on_calibration_sample
                ),
                declare_subscriber(
                    session,
                    wildcard(Stream.CALIBRATION, c, kind="robot"),
                    self._on_calibration_sample,
                ),
                declare_subscriber(session, wildcard(Stream.JOINTS, c), self._on_joints_sample),
            ]

    def close(self) -> None:
        for sub in self._subscribers:
            try:
                undeclare(sub)
            except ZenohError as exc:  # the session may already be closed
                log.debug("undeclare failed: %s", exc)
        self._subscribers.clear()
        with self._cond:
            self._cond.notify_all()

    def _on_frame_sample(self, sample: Any) -> None:
        self.on_frame(str(sample.key_expr), sample.payload.to_bytes())

    def _on_calibration_sample(self, sample: Any) -> None:
        self.on_calibration(str(sample.key_expr), sample.payload.to_bytes())

    def _on_joints_sample(self, sample: Any) -> None:
        self.on_joints(str(sample.key_expr), sample.payload.to_bytes())

    # --- callbacks (also called directly by tests) ------------------------------------------
    def _drop_frame(self, reason: str, detail: object) -> None:
        self.frames_dropped += 1
        self.metrics.frames_dropped.labels(reason=reason).inc()
        log.debug("frame dropped (%s): %s", reason, detail)

    def on_frame(self, key_expr: str, payload: bytes) -> None:
        """A frame sample: decode the map, append to the camera's histories, mark due."""
        try:
            key = parse_key(key_expr)
            frame = decode_frame(payload)
            # The image header's own size must be the declared one (a few bytes read; a
            # 60000x60000 JPEG declared as 10x10 is refused here, not when the worker decodes).
            if image_size(frame.rgb) != (frame.rgb.width, frame.rgb.height):
                raise WireError(
                    f"frame.rgb: declared {frame.rgb.width}x{frame.rgb.height}, the "
                    f"{frame.rgb.encoding} header says {image_size(frame.rgb)}",
                    WireReason.BAD_SHAPE,
                )
        except KeyExprError as exc:
            self._drop_frame("bad_key", exc)
            return
        except WireError as exc:
            self._drop_frame(exc.reason.value, exc)
            return
        skew = frame.t - self.clock()
        if abs(skew) > self.max_skew_s:
            self._drop_frame("clock", f"{key_expr} seq {frame.seq}: {skew:+.1f} s from the edge")
            return
        camera = self._camera(key.cell, key.node)
        if camera is None:
            self._drop_frame("too_many_cameras", key_expr)
            return
        now = time.monotonic()
        with camera.lock:
            if camera.last_seq is not None and frame.seq == camera.last_seq:
                duplicate = True
            else:
                duplicate = False
                camera.last_seq = frame.seq
                camera.last_at = now
                if camera.last_t is not None and not (
                    camera.last_t <= frame.t <= camera.last_t + self.gap_s
                ):
                    camera.reset()  # a gap or a step back: never sample across it
                    self.metrics.history_resets.labels(key.node).inc()
                camera.last_t, camera.received_at = frame.t, now
                size = len(frame.rgb.data)
                while camera.frames and (
                    len(camera.frames) == camera.frames.maxlen
                    or camera.bytes + size > self.history_max_bytes
                ):
                    camera.bytes -= len(camera.frames.popleft().rgb.data)
                    self.metrics.history_evicted.labels(key.node, "rgb").inc()
                if len(camera.skeletons) == camera.skeletons.maxlen:
                    self.metrics.history_evicted.labels(key.node, "skeleton").inc()
                entry = FrameEntry(
                    frame.seq, frame.t, frame.rgb, frame.bodies, frame.calibration_id
                )
                camera.frames.append(entry)
                calibration = _calibration_of(camera, entry) if self.guard is not None else None
                camera.bytes += size
                camera.skeletons.append(frame.bodies)
                camera.received += 1
                camera.since_tick += 1
                stride = camera.stride or self.stride
                due = camera.since_tick >= stride
                if due:
                    skipped = camera.since_tick // stride - 1
                    if camera.due_at is not None:
                        skipped += 1  # the previous tick was never taken: coalesced
                    if skipped:
                        self.metrics.ticks_skipped.labels(key.node).inc(skipped)
                    camera.since_tick = 0
                    if camera.due_at is None:
                        camera.due_at = now
        if duplicate:
            self._drop_frame("duplicate", f"{key_expr} seq {frame.seq}")
            return
        self.frames_received += 1
        self.metrics.frames_received.labels(key.node).inc()
        if self.guard is not None:
            self.guard.on_frame(key.cell, key.node, frame.t, frame.bodies, calibration)
        if due:
            with self._cond:
                self._due[(key.cell, key.node)] = None
                self._cond.notify()

    def on_calibration(self, key_expr: str, payload: bytes) -> None:
        try:
            key = parse_key(key_expr)
            if key.kind == "robot":
                self.on_robot_calibration(key.cell, key.node, payload)
                return
            calibration = decode_calibration(payload)
        except (KeyExprError, WireError) as exc:
            self.metrics.frames_dropped.labels(reason="bad_calibration").inc()
            log.warning("calibration on %s dropped: %s", key_expr, exc)
            return
        camera = self._camera(key.cell, key.node)
        if camera is None:
            self.metrics.frames_dropped.labels(reason="too_many_cameras").inc()
            return
        with camera.lock:
            camera.calibrations.pop(calibration.id, None)
            camera.calibrations[calibration.id] = calibration
            while len(camera.calibrations) > self.max_calibrations:
                camera.calibrations.popitem(last=False)
        self.metrics.calibrations.labels(key.node).inc()

    def on_robot_calibration(self, cell: str, robot: str, payload: bytes) -> None:
        """A robot's ``world_from_robot_base``: to the guard (nothing else here uses it)."""
        try:
            calibration = decode_robot_calibration(payload)
            if calibration.robot_id != robot:
                raise WireError(f"robot_id {calibration.robot_id!r} on robot {robot!r}'s key")
        except WireError as exc:
            self.metrics.frames_dropped.labels(reason="bad_robot_calibration").inc()
            log.warning("robot calibration of %s/%s dropped: %s", cell, robot, exc)
            return
        self.metrics.calibrations.labels(robot).inc()
        if self.guard is not None:
            self.guard.on_robot_calibration(cell, robot, calibration)

    def on_joints(self, key_expr: str, payload: bytes) -> None:
        try:
            key = parse_key(key_expr)
            samples = decode_joints(payload)
        except (KeyExprError, WireError) as exc:
            reason = "bad_key" if isinstance(exc, KeyExprError) else exc.reason.value
            self.metrics.telemetry_dropped.labels(reason=reason).inc()
            log.debug("telemetry on %s dropped: %s", key_expr, exc)
            return
        if self.contact is not None:
            self.contact.on_samples(key.cell, key.node, samples)
        if self.guard is not None:
            self.guard.on_joints(key.cell, key.node, samples)

    def _camera(self, cell: str, camera: str) -> CameraHistory | None:
        key = (cell, camera)
        history = self.cameras.get(key)
        if history is None:
            with self._cond:
                history = self.cameras.get(key)
                if history is None:
                    if len(self.cameras) >= self.max_cameras:
                        return None
                    history = CameraHistory(cell, camera, self.rgb_history, self.skeleton_history)
                    self.cameras[key] = history
                    log.info("new camera %s/%s", cell, camera)
        return history

    # --- worker side --------------------------------------------------------------------------
    def wait_due(self, timeout: float | None) -> bool:
        """Block the worker until some camera is due (or ``timeout``); True if one is."""
        with self._cond:
            if not self._due:
                self._cond.wait(timeout)
            return bool(self._due)

    def take_due(self) -> list[TickRequest]:
        """Snapshots of every due camera (oldest due first); clears their due marks."""
        with self._cond:
            keys = list(self._due)
            self._due.clear()
        requests = []
        for key in keys:
            camera = self.cameras.get(key)
            if camera is None:
                continue  # expired meanwhile
            with camera.lock:
                if camera.due_at is None or not camera.frames:
                    continue
                calibration = _calibration_of(camera, camera.frames[-1])
                requests.append(
                    TickRequest(
                        cell=camera.cell,
                        camera=camera.camera,
                        tick=camera.ticks,
                        frames=list(camera.frames),
                        skeletons=list(camera.skeletons),
                        calibration=calibration,
                        due_at=camera.due_at,
                    )
                )
                camera.ticks += 1
                camera.due_at = None
        return requests

    def latest(self) -> list[LatestFrame]:
        """Every camera's newest frame (references taken under each camera's short lock;
        nothing is copied or decoded). For the live view, read on its own thread."""
        with self._cond:
            keys = list(self.cameras)
        return [frame for key in keys if (frame := self.frame_of(*key)) is not None]

    def frame_of(self, cell: str, camera: str, seq: int | None = None) -> LatestFrame | None:
        """The camera's frame ``seq`` while its history still holds it, else its newest;
        None for a camera without frames. ``received_at`` is the newest frame's."""
        history = self.cameras.get((cell, camera))
        if history is None:
            return None
        with history.lock:
            if not history.frames or history.last_at is None:
                return None
            entry = history.frames[-1]
            if seq is not None and entry.seq != seq:
                entry = next((e for e in reversed(history.frames) if e.seq == seq), entry)
            calibration = _calibration_of(history, entry)
            at = history.last_at
        return LatestFrame(cell, camera, entry, calibration, at)

    def frame_ages(self) -> dict[tuple[str, str], float]:
        """Seconds since each camera's newest frame arrived (edge monotonic clock)."""
        now = time.monotonic()
        return {key: now - c.received_at for key, c in list(self.cameras.items())}

    def expire(self) -> list[tuple[str, str]]:
        """Forget cameras silent for ``expire_after_s`` (frees their slots); their keys."""
        now = time.monotonic()
        with self._cond:
            gone = [k for k, c in self.cameras.items() if now - c.received_at > self.expire_after_s]
            for key in gone:
                del self.cameras[key]
                self._due.pop(key, None)
        for cell, camera in gone:
            log.warning(
                "camera %s/%s silent for %.0f s: slot expired", cell, camera, self.expire_after_s
            )
        return gone

    def frame_counts(self) -> dict[tuple[str, str], int]:
        """Frames accepted per camera since its slot opened, in the order first heard."""
        return {key: c.received for key, c in list(self.cameras.items())}

    def set_stride(self, cell: str, camera: str, stride: int) -> None:
        """Tick ``camera`` every ``stride`` frames from now on (the ingest's own stride
        again when it is that)."""
        history = self.cameras.get((cell, camera))
        if history is None:
            return
        with history.lock:
            history.stride = None if stride == self.stride else stride
            # a tick already owed falls due at the next frame, not as a skipped one
            history.since_tick = min(history.since_tick, stride - 1)

    def depth(self) -> dict[str, int]:
        """Frames held per camera (for /readyz and logs)."""
        return {f"{c.cell}/{c.camera}": len(c.frames) for c in self.cameras.values()}


def _calibration_of(camera: CameraHistory, frame: FrameEntry) -> Calibration | None:
    """The frame's calibration: the one it names, else the camera's newest (lock held)."""
    if frame.calibration_id is not None:
        return camera.calibrations.get(frame.calibration_id)
    if camera.calibrations:
        return next(reversed(camera.calibrations.values()))
    return None
