"""The edge process assembled: models, spool, uplink, contact, ingest, worker, health.

Threads (all daemon; ``stop()`` ends them in order):

    zenoh callbacks  -> Ingest (histories, never block) ---> contact thread (1D-CNN, eq. 1)
                                                        +--> guard thread (separation per
                        frame -> hrc/{cell}/guard; edge.pipeline.guard: no model, no network)
    prepare thread   <- Ingest.take_due(): Predictor.prepare (decode, crops, clips)
                        -> handoff queue (bounded: ``pipeline_depth`` batches; full: blocks)
    inference thread <- handoff: Predictor.infer (one call per model) -> zenoh put + Uplink.put
    uplink thread    -> disk spool -> POST /v1/predictions
    health thread    -> /healthz /readyz /metrics (/live with --live: edge.service.live)
    supervisor       -> watches prepare, inference, contact, guard, uplink and the zenoh session
                        (``edge.service.supervisor``): a dead one sets ``failure``, and
                        ``wait()`` returns it so ``hrc edge`` exits non-zero

At start the edge logs the CPU, its vector extensions, the backend and the precision it chose
(``edge.inference.cpu``: int8 only on VNNI or AMX unless forced). The prepare stage's
housekeeping also asks ``edge.pipeline.keepup`` whether the models keep up with the cameras
and applies the strides its rule gives (``/readyz`` check ``keeping_up``, never failing).

Start-up refuses to run (``ManifestError``/``ConfigError``/``ModelError``) when the model
directory does not match what the edge feeds, the spool is locked by another edge, the HTTP
port is taken, the cloud refuses the token (``GET /v1/whoami``: 401/403, another role), the
incident directory cannot be created (``edge.incidents``) or the zenoh session cannot be
opened (within ``zenoh_open_timeout_s``). Both waits run on a helper thread, so a signal
while starting is honoured (``start(abort)``). Shutdown: stop taking samples, finish the tick
in progress, then flush the uplink's handoff into the spool (kept for the next run), write
the open incidents and close everything.

``pipeline_depth`` 0 runs both stages of a tick serially on one ``worker`` thread (as before
the split; for benchmarks). At depth d >= 1 the next take is prepared while the models run on
the last one: at most d prepared batches wait, and a prepare stage that finds the handoff full
blocks (``pipeline_blocked_seconds``) rather than drop a batch, so ticks that fall due
meanwhile coalesce in the ingest and are counted there (``ticks_skipped``), as with a busy
worker. One thread per stage and a FIFO between them keep each camera's predictions in order.
"""

from __future__ import annotations

import contextlib
import logging
import math
import queue
import secrets
import threading
import time
from collections.abc import Callable
from typing import Any

from edge.delivery.spool import Spool
from edge.delivery.uplink import TokenInfo, Uplink, UplinkConfig
from edge.errors import ConfigError, EdgeError, ZenohError
from edge.incidents.recorder import IncidentConfig, IncidentRecorder
from edge.incidents.store import list_incidents
from edge.inference.cpu import choose_precision, cpu_info
from edge.inference.models import ModelSet, int8_files
from edge.metrics import EdgeMetrics
from edge.pipeline.contact import ContactMonitor
from edge.pipeline.guard import GuardLoop, to_separation
from edge.pipeline.ingest import Ingest
from edge.pipeline.keepup import KeepUp
from edge.pipeline.live import LiveCapture
from edge.pipeline.predictor import Predictor, PreparedBatch
from edge.sampler import history_needed
from edge.separation.monitor import RobotPose, SeparationMonitor
from edge.separation.protective import ProtectiveParams
from edge.separation.robot import ArmModels
from edge.service.health import HealthServer, Reply, Request, json_reply
from edge.service.live import LiveImages, LiveRoutes, LiveState
from edge.service.supervisor import Supervisor, Watched
from edge.settings import EdgeSettings
from edge.zenoh_config import (
    build_zenoh_config,
    close_session,
    connected,
    declare_publisher,
    describe,
    open_session,
    put,
)
from shared.calibration import RobotCalibration, load_robot_calibration
from shared.keys import edge_prediction_key, guard_key
from shared.messages import Prediction, Separation
from shared.vocab import SafetyState

__all__ = ["EdgeRuntime"]

log = logging.getLogger(__name__)

#: What the prepare stage hands on when it ends: the inference stage ends after taking it.
_END = None


class EdgeRuntime:
    """One edge process. ``start()``, then ``stop()``; ``run(stop_event)`` does both."""

    def __init__(self, settings: EdgeSettings) -> None:
        self.settings = s = settings
        self.metrics = EdgeMetrics()
        #: The CPU and the precision chosen for it (``edge.inference.cpu``: int8 only where
        #: VNNI or AMX multiply it, unless the operator forces one).
        self.cpu = cpu_info()
        self.precision = choose_precision(
            s.precision, self.cpu, int8_available=int8_files(s.models, s.variants)
        )
        # Model-shaped settings are optional overrides that must agree with the manifests.
        self.models = ModelSet.load(
            s.models,
            variants=s.variants,
            frames=s.frames,
            skeleton_frames=s.skeleton_frames,
            max_bodies=s.max_bodies,
            contact_window=s.contact_window,
            sample_rate_hz=s.telemetry_rate_hz,
            threads=s.ort_threads,
            contact_threads=s.contact_ort_threads,
            precision=self.precision.precision,
            backend=s.backend,
            ov_hint=s.ov_hint,
            require_trained=not s.allow_untrained,
        )
        self.metrics.describe_models(self.models)
        # after the models load: a start refused on them stays one line on stderr
        log.info(
            "cpu %s, vector extensions %s; inference backend %s (%s); precision %s (%s)",
            self.cpu.model,
            ", ".join(self.cpu.vector_extensions) or "none of AVX2/AVX-512/VNNI/AMX",
            s.backend if s.backend == "onnxruntime" else f"{s.backend} hint {s.ov_hint}",
            "set by the operator" if "backend" in s.model_fields_set else "the default",
            self.precision.precision,
            self.precision.reason,
        )
        self.metrics.describe_cpu(self.cpu, self.precision)
        shapes = self.models.shapes
        #: Frames between two ticks of one camera (DESIGN.md section 5: default N).
        self.stride = s.stride if s.stride is not None else shapes.fusion.frames
        #: What the live view shows; None (off, the default) and the pipeline records nothing.
        self.live: LiveCapture | None = None
        if s.live:
            runs = math.ceil(s.live_seconds * s.telemetry_rate_hz / s.contact_stride)
            self.live = LiveCapture(decisions=runs + 1)
        self.contact = ContactMonitor(
            self.models.contact,
            mean=shapes.contact.mean,
            std=shapes.contact.std,
            thresholds=s.contact_thresholds,
            window=shapes.contact.window,
            stride=s.contact_stride,
            capacity=max(s.telemetry_buffer, shapes.contact.window),
            max_age_s=s.contact_max_age_s,
            metrics=self.metrics,
            live=self.live,
            expected=[tuple(name.split("/", 1)) for name in s.robots],
            resync_step_s=s.telemetry_resync_step_s,
            expire_after_s=s.robot_expire_s,
        )
        try:
            self._calibration_files = [
                (cell, load_robot_calibration(path)) for cell, path in s.robot_calibration_files()
            ]
        except ValueError as exc:
            raise ConfigError(str(exc)) from None
        self._arms = ArmModels(s.robot_model_files())
        self.guard = GuardLoop(
            monitor_for=self._monitor_for,
            pose_for=self._pose_for,
            publish=self._publish_guard,
            metrics=self.metrics,
            edge_id=s.edge_id,
            cells=s.cells,
            valid_for_s=s.guard_valid_for_s,
            interval_s=s.guard_interval_s,
            max_cameras=s.max_cameras,
        )
        self.ingest = Ingest(
            guard=self.guard,
            metrics=self.metrics,
            contact=self.contact,
            cells=s.cells,
            rgb_history=history_needed(shapes.fusion.frames) + s.frame_history_extra,
            skeleton_history=history_needed(shapes.fusion.skeleton_frames) + s.frame_history_extra,
            stride=self.stride,
            max_cameras=s.max_cameras,
            history_max_bytes=s.history_max_bytes,
            max_skew_s=s.frame_max_skew_s,
            gap_s=s.camera_gap_s,
            expire_after_s=s.camera_expire_s,
        )
        self.keep_up = KeepUp(
            stride=self.stride,
            priority=s.camera_priority,
            degrade=s.keep_up_degrade,
            max_tick_s=s.keep_up_max_tick_s,
            interval_s=s.keep_up_interval_s,
        )
        self.spool = Spool(
            s.spool,
            max_items=s.spool_max_items,
            max_bytes=s.spool_max_bytes,
            parked_max_items=s.parked_max_items,
        )
        if self.spool.recovered:
            self.metrics.spool_recovered.inc()
        #: The incident recorder (docs/incidents.md); None with ``incidents`` off.
        self.incidents: IncidentRecorder | None = None
        if s.incidents:
            self.incidents = IncidentRecorder(
                IncidentConfig(
                    directory=s.incidents_directory(),
                    before_s=s.incidents_before_s,
                    after_s=s.incidents_after_s,
                    max_s=s.incidents_max_s,
                    buffer_bytes=s.incidents_buffer_bytes,
                    queue=s.incidents_queue,
                    max_bytes=s.incidents_max_bytes,
                    retention_s=s.incidents_retention_days * 86400.0,
                ),
                edge_id=s.edge_id,
                metrics=self.metrics,
            )
        self.uplink = Uplink(
            UplinkConfig(
                cloud_url=s.cloud_url,
                token=s.cloud_token.get_secret_value(),
                batch=s.uplink_batch,
                linger_s=s.uplink_linger_ms / 1000.0,
                timeout_s=s.uplink_timeout_s,
                backoff_base_s=s.uplink_backoff_base_s,
                backoff_max_s=s.uplink_backoff_max_s,
                handoff_max=s.uplink_queue,
                live_s=s.uplink_live_s,
            ),
            self.spool,
            self.metrics,
            on_instructions=None if self.incidents is None else self.incidents.instructions,
        )
        self.predictor = Predictor(
            self.models,
            contact=self.contact,
            metrics=self.metrics,
            edge_id=s.edge_id,
            boot=self.spool.boot,
            nonce=secrets.token_hex(4),  # ids stay unique across spool wipes and shared ids
            decode_reduce=s.decode_reduce,
            live=self.live,
            separation=self._separation,
            on_models=self.keep_up.observe_models,
        )
        self.health: HealthServer | None = None
        self.session: Any = None
        self._publishers: dict[str, Any] = {}
        self._stopping = threading.Event()
        #: The tick's threads: one serial ``worker``, or ``prepare`` and ``inference``.
        self.stages = ("worker",) if s.pipeline_depth == 0 else ("prepare", "inference")
        self._handoff: queue.Queue[PreparedBatch | None] = queue.Queue(maxsize=s.pipeline_depth)
        self._threads: dict[str, threading.Thread] = {}
        self._beats = dict.fromkeys(self.stages, time.monotonic())
        self.started_at: float | None = None
        self.supervisor = Supervisor(stall_after_s=s.stall_after_s)
        stage_parts = [
            Watched(name, lambda n=name: self._stage_alive(n), lambda n=name: self._beats[n])
            for name in self.stages
        ]
        for part in (
            *stage_parts,
            Watched("contact", lambda: self.contact.alive, lambda: self.contact.heartbeat),
            Watched("guard", lambda: self.guard.alive, lambda: self.guard.heartbeat),
            Watched("uplink", lambda: self.uplink.alive, lambda: self.uplink.heartbeat),
            Watched("zenoh", self._session_open),
        ):
            self.supervisor.watch(part)

    # --- lifecycle ----------------------------------------------------------------------------
    def start(self, abort: threading.Event | None = None) -> bool:
        """Open the zenoh session, subscribe, start every thread. False (and nothing left
        running) when ``abort`` is set before the edge runs: a SIGTERM while it starts."""
        s = self.settings
        if abort is not None and abort.is_set():
            self._close_partial()
            return False
        try:
            finished, token = self._abortable(self.uplink.check_token, abort, math.inf)
            if not finished:
                self._close_partial()
                return False
            self._check_token(token)
            if self.incidents is not None:
                try:
                    self.incidents.prepare()
                except OSError as exc:
                    raise ConfigError(
                        f"incident directory {s.incidents_directory()}: {exc} (incidents_dir)"
                    ) from None
            self.health = HealthServer(
                s.http_host,
                s.http_port,
                self.metrics,
                self.readiness,
                routes=self._routes(),
                liveness=self.supervisor.liveness,
            )
            config = build_zenoh_config(
                connect=s.zenoh_connect,
                listen=s.zenoh_listen,
                mode=s.zenoh_mode,
                config_file=s.zenoh_config,
                multicast_scouting=s.zenoh_multicast_scouting,
            )
            self.session = self._open_zenoh(config, abort)
        except EdgeError:
            self._close_partial()
            raise
        if self.session is None:
            self._close_partial()
            return False
        self.uplink.start()
        self.contact.start()
        for cell, calibration in self._calibration_files:
            self.guard.on_robot_calibration(cell, calibration.robot_id, calibration)
        if self.incidents is not None:
            self.incidents.start()
        self.guard.start()
        loops = {"worker": self._work, "prepare": self._prepare_loop, "inference": self._infer_loop}
        for name in self.stages:
            thread = self._threads[name] = threading.Thread(
                target=loops[name], name=name, daemon=True
            )
            thread.start()
        self.ingest.subscribe(self.session)
        self.health.start()
        self.supervisor.start()
        self.started_at = time.monotonic()
        log.info(
            "edge %s (boot %d) running: models %s; untrained: %s; pipeline depth %d; http %s",
            s.edge_id,
            self.spool.boot,
            self.models.describe(),
            self.models.untrained or "none",
            s.pipeline_depth,
            self.health.url,
        )
        return True

    def _open_zenoh(self, config: Any, abort: threading.Event | None) -> Any:
        """The zenoh session, opened on a helper thread so that a signal (``abort``) and
        ``zenoh_open_timeout_s`` are honoured while zenoh waits for its router: a client
        told to keep trying blocks inside zenoh, where no Python signal handler runs. None
        when aborted; ``ZenohError`` when it fails or is not open in time."""
        timeout = self.settings.zenoh_open_timeout_s
        what = describe(config)
        log.info("opening the zenoh session (%s)", what)

        def close_late(session: Any) -> None:
            with contextlib.suppress(ZenohError):
                close_session(session)

        finished, session = self._abortable(
            lambda: open_session(config), abort, timeout, late=close_late
        )
        if finished:
            return session
        if abort is not None and abort.is_set():
            return None
        raise ZenohError(
            f"cannot open a zenoh session ({what}): not open after {timeout:g} s "
            "(is the router up? zenoh_open_timeout_s)"
        )

    @staticmethod
    def _abortable(
        call: Callable[[], Any],
        abort: threading.Event | None,
        timeout: float,
        late: Callable[[Any], None] | None = None,
    ) -> tuple[bool, Any]:
        """``call()`` on a helper thread, waited for here so that signals are handled:
        (True, its result; its exception raised here), or (False, None) once ``abort`` is
        set or ``timeout`` passed; a result that comes after that goes to ``late``."""
        done: list[tuple[bool, Any]] = []
        given_up = threading.Event()

        def calling() -> None:
            try:
                result = call()
            except Exception as exc:  # raised in the waiting thread
                done.append((False, exc))
                return
            done.append((True, result))
            if given_up.is_set() and late is not None:  # nobody waits for it any more
                late(result)

        thread = threading.Thread(target=calling, name="start-step", daemon=True)
        thread.start()
        deadline = time.monotonic() + timeout
        while thread.is_alive():
            if (abort is not None and abort.is_set()) or time.monotonic() >= deadline:
                given_up.set()
                return False, None
            thread.join(0.1)
        ok, value = done[0]
        if not ok:
            raise value
        return True, value

    def _check_token(self, token: TokenInfo | None) -> None:
        """A token the cloud knows but that cannot do this edge's work: refused at start."""
        if token is None:
            return
        s = self.settings
        if token.role not in ("edge", "admin"):
            raise ConfigError(
                f"the cloud token {token.name!r} has role {token.role}; the edge needs role "
                "edge (or admin)"
            )
        if token.edge_id is not None and token.edge_id != s.edge_id:
            raise ConfigError(
                f"the cloud token {token.name!r} is bound to edge {token.edge_id}, "
                f"this edge is {s.edge_id}"
            )
        if token.cells is not None and s.cells:
            foreign = sorted(set(s.cells) - set(token.cells))
            if foreign:
                raise ConfigError(
                    f"the cloud token {token.name!r} may not send for cells {foreign} "
                    f"(it may for {token.cells})"
                )
        log.info("cloud token %r accepted (role %s)", token.name, token.role)

    def _routes(self) -> Callable[[Request], Reply | None]:
        """The live view's routes and ``GET /incidents`` (the incident files, no content)."""
        live = self._live_routes()

        def routes(request: Request) -> Reply | None:
            if request.path in ("/incidents", "/incidents/"):
                return self._incidents_reply()
            return live(request)

        return routes

    def _incidents_reply(self) -> Reply:
        if self.incidents is None:
            return json_reply(404, {"detail": "the incident recorder is off (incidents)"})
        # the newest only: each file's summary is read, and the directory may hold thousands
        infos, problems = list_incidents(self.incidents.config.directory, newest=100)
        return json_reply(
            200,
            {
                "directory": str(self.incidents.config.directory),
                "incidents": [info.to_json() for info in reversed(infos)],  # newest first
                "unreadable": problems,
                "recorder": self.incidents.snapshot(),
            },
        )

    def _live_routes(self) -> LiveRoutes:
        s = self.settings
        if self.live is None:
            return LiveRoutes(None, None, self.metrics)
        images = LiveImages(self.ingest, self.live, self.metrics)
        state = LiveState(
            self.ingest,
            self.live,
            self.contact,
            images,
            edge_id=s.edge_id,
            seconds=s.live_seconds,
            sample_rate_hz=s.telemetry_rate_hz,
            guard=self.guard,
        )
        if s.live_allow_remote:
            log.warning("live view: other machines may open /live (live_allow_remote)")
        return LiveRoutes(state, images, self.metrics, allow_remote=s.live_allow_remote)

    @property
    def live_url(self) -> str | None:
        """The live view's address when it is on and the server runs."""
        if self.live is None or self.health is None:
            return None
        host = self.health.host
        if host in ("", "0.0.0.0", "::"):  # every address: this machine's loopback is one
            host = "127.0.0.1"
        return f"http://{host}:{self.health.port}/live/"

    def stop(self, timeout: float = 5.0) -> None:
        """Stop in order; the uplink's handoff ends up in the spool for the next run."""
        self._stopping.set()
        self.supervisor.stop()
        self.ingest.close()
        # In order: the prepare stage ends after handing on its batch, then the inference
        # stage after the batches queued before its end marker (nothing prepared is lost).
        for name in self.stages:
            thread = self._threads.get(name)
            if thread is not None:
                thread.join(timeout)
        self.contact.stop()
        self.guard.stop()
        self.uplink.stop(timeout)
        if self.incidents is not None:  # after the producers: open incidents are written
            self.incidents.stop(timeout)
        if self.session is not None:
            try:
                close_session(self.session)
            except ZenohError as exc:  # an already broken session
                log.warning("closing the zenoh session: %s", exc)
            self.session = None
        if self.health is not None:
            self.health.stop()
            self.health = None
        log.info(
            "edge %s stopped; %d predictions wait in the spool",
            self.settings.edge_id,
            self.spool.depth,
        )

    def run(self, stop: threading.Event) -> str | None:
        """Start, ``wait(stop)``, stop; returns the failure that ended it, if any."""
        if not self.start(abort=stop):
            return None
        try:
            return self.wait(stop)
        finally:
            self.stop()

    def wait(self, stop: threading.Event) -> str | None:
        """Block until ``stop`` is set (None) or a critical part died (its failure)."""
        while not stop.wait(0.2):
            if self.supervisor.failed.is_set():
                return self.supervisor.failure
        return None

    def _stage_alive(self, name: str) -> bool:
        thread = self._threads.get(name)
        return thread is not None and thread.is_alive()

    def _session_open(self) -> bool:
        return self.session is not None and not self.session.is_closed()

    def _close_partial(self) -> None:
        if self.health is not None:
            self.health.stop()
            self.health = None
        self.uplink.stop(0.1)

    # --- the tick's stages --------------------------------------------------------------------
    def _work(self) -> None:
        """``pipeline_depth`` 0: both stages on this one thread, one take after the other."""
        while not self._stopping.is_set():
            self._beats["worker"] = time.monotonic()
            batch = self._prepare_next()
            if batch is not None:
                self._infer(batch)

    def _prepare_loop(self) -> None:
        try:
            while not self._stopping.is_set():
                self._beats["prepare"] = time.monotonic()
                batch = self._prepare_next()
                if batch is not None:
                    self._hand_on(batch)
        finally:  # also when this thread dies: the inference stage finishes what it has
            self._hand_on(_END)

    def _infer_loop(self) -> None:
        while True:
            self._beats["inference"] = time.monotonic()
            try:
                batch = self._next_batch(0.25)
            except queue.Empty:
                if self._stopping.is_set() and not self._stage_alive("prepare"):
                    return  # the prepare stage ended without handing on its end marker
                continue
            if batch is _END:
                return
            self._infer(batch)

    def _next_batch(self, timeout: float) -> PreparedBatch | None:
        """The oldest prepared batch; ``queue.Empty`` after ``timeout`` s without one."""
        return self._handoff.get(timeout=timeout)

    def _hand_on(self, batch: PreparedBatch | None) -> None:
        """Queue ``batch`` for the inference stage; while the queue is full, block (counted in
        ``pipeline_blocked_seconds``) and keep beating: waiting is not a stall."""
        try:
            self._handoff.put_nowait(batch)
            return
        except queue.Full:
            pass
        started = time.monotonic()
        try:
            while True:
                try:
                    self._handoff.put(batch, timeout=0.25)
                    return
                except queue.Full:
                    self._beats["prepare"] = time.monotonic()
                    if not self._stage_alive("inference"):  # supervision fails the edge
                        log.error("inference stage gone: %s not inferred", _cameras(batch))
                        return
        finally:
            self.metrics.pipeline_blocked_seconds.inc(time.monotonic() - started)

    def _prepare_next(self) -> PreparedBatch | None:
        """Housekeeping, then the next take of due ticks prepared (None: nothing due)."""
        self._housekeeping()
        if not self.ingest.wait_due(0.25):
            return None
        requests = self.ingest.take_due()
        if not requests:
            return None
        try:
            return self.predictor.prepare(requests)
        except Exception:  # per camera it never raises; a bug must not stop the edge
            self.metrics.tick_errors.labels(reason="internal").inc()
            log.exception("tick of %s failed", [r.camera for r in requests])
            return None

    def _infer(self, batch: PreparedBatch) -> None:
        try:
            predictions = self.predictor.infer(batch)
        except EdgeError as exc:
            self.metrics.tick_errors.labels(reason=type(exc).__name__).inc()
            log.error("tick of %s failed: %s", batch.cameras, exc)
            return
        except Exception:  # a bug must not stop the edge: counted, logged with its trace
            self.metrics.tick_errors.labels(reason="internal").inc()
            log.exception("tick of %s failed", batch.cameras)
            return
        for prediction in predictions:
            self._publish(prediction)
            self.uplink.put(prediction)
            if self.incidents is not None:  # queued, never blocking
                self.incidents.prediction(prediction)
            # the guard reads skeletons only: a fail tells it an empty view is not "nobody"
            failed = prediction.safety is None or prediction.safety.label is SafetyState.FAIL
            self.guard.camera_verdict(
                prediction.cell_id,
                prediction.camera_id,
                prediction.captured_at.timestamp(),
                failed,
            )

    def _housekeeping(self) -> None:
        """Expire silent cameras, refresh ``hrc_edge_camera_frame_age_seconds``, and check
        whether the models keep up (``edge.pipeline.keepup``: strides, the ratio gauge)."""
        for cell, camera in self.ingest.expire():
            self.predictor.forget(cell, camera)
            self.metrics.camera_frame_age.remove(cell, camera)
            self.metrics.camera_stride.remove(cell, camera)
        for (cell, camera), age in self.ingest.frame_ages().items():
            self.metrics.camera_frame_age.labels(cell, camera).set(age)
        for change in self.keep_up.update(self.ingest.frame_counts()):
            self.ingest.set_stride(change.cell, change.camera, change.stride)
        self.metrics.keep_up_ratio.set(self.keep_up.ratio())
        for name, stride in self.keep_up.snapshot()["strides"].items():
            self.metrics.camera_stride.labels(*name.split("/", 1)).set(stride)

    def _publish(self, prediction: Prediction) -> None:
        """The local copy on zenoh, ``hrc/{cell}/edge/{edge}/prediction`` (JSON)."""
        if self.session is None:
            return
        key = edge_prediction_key(prediction.cell_id, prediction.edge_id)
        try:
            publisher = self._publishers.get(key)
            if publisher is None:
                publisher = self._publishers[key] = declare_publisher(self.session, key)
            put(publisher, prediction.model_dump_json().encode(), key)
        except ZenohError as exc:  # the cloud copy still goes out
            self.metrics.tick_errors.labels(reason="zenoh_publish").inc()
            log.warning("publishing %s on zenoh failed: %s", prediction.id, exc)

    # --- the guard ----------------------------------------------------------------------------
    def _monitor_for(self, cell: str) -> SeparationMonitor:
        return separation_monitor(cell, self.settings)

    def _pose_for(self, calibration: RobotCalibration) -> RobotPose:
        """The monitor's robot from a calibration: ``panda`` built in, other models from
        ``robot_models`` (``LookupError`` for a name not configured)."""
        model = self._arms.get(calibration.model)
        return RobotPose(calibration.robot_id, calibration.world_from_robot_base_array(), model)

    def _publish_guard(self, cell: str, payload: bytes) -> None:
        """``hrc/{cell}/guard``: dropped rather than queued when the link is congested (a
        late verdict is worth less than the next one), at the highest priority. ``ZenohError``
        when zenoh refuses (the guard loop counts it and tries again)."""
        import zenoh

        if self.session is None:
            return
        key = guard_key(cell)
        publisher = self._publishers.get(key)
        if publisher is None:
            publisher = self._publishers[key] = declare_publisher(
                self.session,
                key,
                encoding=zenoh.Encoding("application/json"),
                congestion_control=zenoh.CongestionControl.DROP,
                priority=zenoh.Priority.REAL_TIME,
                express=True,
            )
        put(publisher, payload, key)
        if self.incidents is not None:  # what was sent; queued, never blocking
            self.incidents.guard(cell, payload)

    def _separation(self, cell: str) -> Separation | None:
        message = self.guard.evaluate(cell)
        return None if message is None else to_separation(message)

    # --- readiness ----------------------------------------------------------------------------
    def readiness(self) -> dict[str, tuple[bool, Any]]:
        depth = self.uplink.pending
        threads = self.supervisor.states()
        return {
            "models": (True, self.models.describe()),
            "zenoh": self._zenoh_readiness(),
            "cameras": self._camera_readiness(),
            # visible, never failing: a slow edge still judges every camera (some less
            # often), and the guard channel does not wait for the models
            "keeping_up": (True, self.keep_up.snapshot()),
            # visible, never failing: the recorder is a record, not a safety function
            "incidents": (
                True,
                "off"
                if self.incidents is None
                else {"thread": self.incidents.alive(), **self.incidents.snapshot()},
            ),
            **{name: threads[name] for name in (*self.stages, "contact", "guard")},
            "cloud": self._cloud_readiness(),
            "uplink": (
                threads["uplink"][0]
                and depth <= self.settings.ready_max_spool
                and self.uplink.spool_error is None,
                {
                    "thread": threads["uplink"][1],
                    "waiting": depth,
                    "max": self.settings.ready_max_spool,
                    "last_error": self.uplink.last_error,
                    "spool_error": self.uplink.spool_error,
                    "spool_recovered": self.spool.recovered,
                },
            ),
        }

    def _cloud_readiness(self) -> tuple[bool, Any]:
        """The cloud takes the uploads (no run of refusals; a 401/403 at once) and does not
        judge most recent live predictions ``old`` (overload, a clock far off)."""
        s, up = self.settings, self.uplink
        last, in_row = up.last_refusal, up.refusals_in_row
        auth = last is not None and last["status"] in ("401", "403")
        refusing = in_row >= s.ready_max_refusals or (auth and in_row > 0)
        fraction = up.old_fraction
        old = fraction is not None and fraction > s.ready_max_old_fraction
        return not refusing and not old, {
            "refusals_in_a_row": in_row,
            "max_refusals": s.ready_max_refusals,
            "last_refusal": last,
            "old_fraction": None if fraction is None else round(fraction, 3),
            "max_old_fraction": s.ready_max_old_fraction,
        }

    def _camera_readiness(self) -> tuple[bool, Any]:
        """Every camera with a slot sent a frame within ``camera_stale_s`` (ages in seconds)."""
        ages = {f"{c}/{k}": round(a, 3) for (c, k), a in self.ingest.frame_ages().items()}
        stale = sorted(name for name, age in ages.items() if age > self.settings.camera_stale_s)
        return not stale, {"frame_age_s": ages, "stale": stale}

    def _zenoh_readiness(self) -> tuple[bool, Any]:
        """Open, and connected to a router or peer when endpoints to connect to are given."""
        if not self._session_open():
            return False, "closed"
        if not self.settings.zenoh_connect:
            return True, "open"
        try:
            routers, peers = connected(self.session)
        except ZenohError as exc:  # a session going down
            return False, f"info failed: {exc}"
        up = bool(routers or peers)
        return up, {"routers": routers, "peers": peers, "connected": up}


def _cameras(batch: PreparedBatch | None) -> list[str]:
    return [] if batch is None else batch.cameras


def separation_monitor(cell: str, settings: EdgeSettings) -> SeparationMonitor:
    """A cell's separation monitor as the edge's settings configure it."""
    return SeparationMonitor(
        cell,
        ProtectiveParams(v_h_floor=settings.v_h_floor),
        takeover=settings.takeover_for(cell),
    )
