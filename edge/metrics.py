"""Prometheus metrics of one edge process (served on ``/metrics`` by ``edge.service.health``).

Each ``EdgeMetrics`` owns its own ``CollectorRegistry``, so several runtimes (tests) never
collide in prometheus-client's global registry. Every counter of dropped or refused input
has a ``reason`` label: nothing is dropped without being counted here.
"""

from __future__ import annotations

from typing import Any

from prometheus_client import CollectorRegistry, Counter, Gauge, Histogram, Info, generate_latest

__all__ = ["LATENCY_BUCKETS", "EdgeMetrics"]

#: Seconds; from a 1 ms contact model up to a multi-second full fusion network on 2 cores.
LATENCY_BUCKETS = (
    0.001,
    0.0025,
    0.005,
    0.01,
    0.025,
    0.05,
    0.1,
    0.25,
    0.5,
    1.0,
    2.5,
    5.0,
    10.0,
)


class EdgeMetrics:
    """All counters, gauges and histograms of the edge, in one registry."""

    def __init__(self) -> None:
        r = self.registry = CollectorRegistry(auto_describe=True)
        p = "hrc_edge_"
        # --- ingest ------------------------------------------------------------------------
        self.frames_received = Counter(
            p + "frames_received", "Camera frames decoded from zenoh.", ["camera"], registry=r
        )
        self.frames_dropped = Counter(
            p + "frames_dropped",
            "Camera frames refused or discarded, by reason.",
            ["reason"],
            registry=r,
        )
        self.history_evicted = Counter(
            p + "history_evicted",
            "Frames pushed out of a per-camera history (drop-oldest), by stream.",
            ["camera", "stream"],
            registry=r,
        )
        self.history_resets = Counter(
            p + "history_resets",
            "Camera histories cleared because of a gap or a step back in frame times.",
            ["camera"],
            registry=r,
        )
        self.camera_frame_age = Gauge(
            p + "camera_frame_age_seconds",
            "Seconds since the camera's newest frame arrived (cameras with a slot).",
            ["cell", "camera"],
            registry=r,
        )
        self.images_decoded = Counter(
            p + "images_decoded", "Camera images decoded (JPEG/PNG/raw).", ["camera"], registry=r
        )
        self.calibrations = Counter(
            p + "calibrations_received", "Calibration messages accepted.", ["camera"], registry=r
        )
        self.telemetry_samples = Counter(
            p + "telemetry_samples", "Robot telemetry samples accepted.", ["robot"], registry=r
        )
        self.telemetry_dropped = Counter(
            p + "telemetry_dropped",
            "Telemetry messages refused, by reason.",
            ["reason"],
            registry=r,
        )
        self.telemetry_resyncs = Counter(
            p + "telemetry_resyncs",
            "Robot telemetry buffers restarted after the robot's clock stepped back.",
            ["robot"],
            registry=r,
        )
        # --- ticks and models --------------------------------------------------------------
        self.model_info = Info(
            p + "model",
            "The loaded models: variant, version, precision, inference backend and hint.",
            ["model"],
            registry=r,
        )
        self.cpu_info = Info(
            p + "cpu",
            "The CPU, its vector extensions and the precision the edge chose for it (and why).",
            registry=r,
        )
        self.ticks = Counter(p + "ticks", "Camera ticks processed.", ["camera"], registry=r)
        self.ticks_skipped = Counter(
            p + "ticks_skipped",
            "Camera ticks not run because the worker was behind (coalesced into a later one).",
            ["camera"],
            registry=r,
        )
        self.tick_errors = Counter(
            p + "tick_errors", "Ticks that failed, by reason.", ["reason"], registry=r
        )
        self.inference_seconds = Histogram(
            p + "inference_seconds",
            "Model run time per call (one call may carry several cameras).",
            ["model"],
            buckets=LATENCY_BUCKETS,
            registry=r,
        )
        self.preprocess_seconds = Histogram(
            p + "preprocess_seconds",
            "Decode + crop + normalise time per camera tick.",
            buckets=LATENCY_BUCKETS,
            registry=r,
        )
        self.tick_seconds = Histogram(
            p + "tick_seconds",
            "Time both stages spent on one batch of due camera ticks, preprocess to "
            "prediction (not the wait between them).",
            buckets=LATENCY_BUCKETS,
            registry=r,
        )
        self.keep_up_ratio = Gauge(
            p + "models_keep_up_ratio",
            "Videos/s the models serve (model time only) over videos/s the cameras offer at "
            "the configured stride; below 1 the models cannot keep up (NaN: not measured yet).",
            registry=r,
        )
        self.keep_up_ratio.set(float("nan"))
        self.camera_stride = Gauge(
            p + "camera_stride",
            "Frames between two ticks of a camera now (above the configured stride while the "
            "models cannot keep up).",
            ["cell", "camera"],
            registry=r,
        )
        self.pipeline_blocked_seconds = Counter(
            p + "pipeline_blocked_seconds",
            "Seconds the prepare stage waited on a full handoff to the inference stage "
            "(nothing is dropped; ticks coalesce in the ingest meanwhile: ticks_skipped).",
            registry=r,
        )
        self.contact_runs = Counter(
            p + "contact_runs", "Contact model runs.", ["robot"], registry=r
        )
        self.contact_threshold_fired = Counter(
            p + "contact_threshold_fired",
            "Contact runs where P2 eq. (1) fired on tau_ext.",
            ["robot"],
            registry=r,
        )
        self.predictions = Counter(p + "predictions", "Predictions built.", ["camera"], registry=r)
        # --- uplink -----------------------------------------------------------------------
        self.uplink_sent = Counter(
            p + "uplink_sent", "Predictions the cloud acknowledged (new).", registry=r
        )
        self.uplink_duplicates = Counter(
            p + "uplink_duplicates",
            "Predictions the cloud already had (a retry after a lost reply).",
            registry=r,
        )
        self.uplink_posts = Counter(
            p + "uplink_posts",
            "POST /v1/predictions attempts, by outcome.",
            ["outcome"],
            registry=r,
        )
        self.uplink_errors = Counter(
            p + "uplink_errors", "Failed uplink attempts, by kind.", ["kind"], registry=r
        )
        self.uplink_refusals = Counter(
            p + "uplink_refusals",
            "Uploads the cloud answered but did not take, by status: 401, 403, 4xx (others), "
            "5xx, bad_reply (a 2xx that is not an ingest reply for the batch, or cannot be "
            "decoded).",
            ["status"],
            registry=r,
        )
        self.uplink_verdicts = Counter(
            p + "uplink_verdicts",
            "The cloud's verdict on each prediction it took (the ingest reply's counts): "
            "applied, late (its camera had a later one), old (captured more than stale_after "
            "before it arrived: never applied), duplicate.",
            ["verdict"],
            registry=r,
        )
        self.uplink_old_fraction = Gauge(
            p + "uplink_old_fraction",
            "Of the recent live predictions the cloud took, the fraction it judged old.",
            registry=r,
        )
        self.uplink_post_seconds = Histogram(
            p + "uplink_post_seconds",
            "Round trip of one POST.",
            buckets=LATENCY_BUCKETS,
            registry=r,
        )
        self.uplink_handoff_dropped = Counter(
            p + "uplink_handoff_dropped",
            "Predictions dropped from the in-memory handoff queue (oldest first) because the "
            "uplink thread was behind.",
            registry=r,
        )
        self.spool_dropped = Counter(
            p + "spool_dropped",
            "Predictions dropped from the full disk spool (oldest first).",
            registry=r,
        )
        self.spool_errors = Counter(
            p + "spool_errors",
            "SQLite errors of the disk spool, by kind (disk_full, io, corrupt, locked, ...).",
            ["kind"],
            registry=r,
        )
        self.spool_recovered = Counter(
            p + "spool_recovered",
            "Unusable spool files moved aside at start (a new spool was opened).",
            registry=r,
        )
        self.parked = Counter(
            p + "predictions_parked",
            "Predictions the cloud refused (4xx), set aside in the spool's parked table.",
            ["status"],
            registry=r,
        )
        self.spool_depth = Gauge(
            p + "spool_depth", "Predictions waiting in the disk spool.", registry=r
        )
        self.spool_bytes = Gauge(p + "spool_bytes", "Bytes waiting in the spool.", registry=r)
        self.handoff_depth = Gauge(
            p + "uplink_handoff_depth", "Predictions in the in-memory handoff.", registry=r
        )
        # --- guard (edge.pipeline.guard) --------------------------------------------------
        self.guard_published = Counter(
            p + "guard_published",
            "Guard messages put on hrc/{cell}/guard, by why (frame, interval).",
            ["cell", "why"],
            registry=r,
        )
        self.guard_seconds = Histogram(
            p + "guard_seconds",
            "Time the guard thread spent on one frame or evaluation, monitor to publish.",
            buckets=(0.0001, 0.00025, *LATENCY_BUCKETS),
            registry=r,
        )
        # --- incident recorder (edge.incidents) ------------------------------------------
        self.incidents_written = Counter(
            p + "incidents_written",
            "Incident files written (one per danger or stop, docs/incidents.md).",
            ["trigger"],
            registry=r,
        )
        self.incidents_dropped = Counter(
            p + "incidents_dropped",
            "Messages the incident recorder did not keep, by reason: queue (its queue was "
            "full), buffer (evicted by the byte bound before the seconds bound), bad "
            "(undecodable), write (an incident file could not be written).",
            ["reason"],
            registry=r,
        )
        self.incidents_removed = Counter(
            p + "incidents_removed",
            "Incident files removed, by why: size (the directory cap), age (the retention), "
            "part (a write that died).",
            ["why"],
            registry=r,
        )
        self.guard_level = Gauge(
            p + "guard_level",
            "The cell's last published guard level: 0 safe, 1 caution, 2 danger.",
            ["cell"],
            registry=r,
        )
        self.guard_frames_skipped = Counter(
            p + "guard_frames_skipped",
            "Frames the guard did not evaluate, by reason (coalesced: a newer frame of the "
            "camera came first; too_many_cells).",
            ["reason"],
            registry=r,
        )
        self.guard_errors = Counter(
            p + "guard_errors",
            "Guard failures, by reason (monitor, publish, robot_model, robot_id); each monitor "
            "failure is published as a stop.",
            ["reason"],
            registry=r,
        )
        # --- live view (edge.service.live) ------------------------------------------------
        self.live_requests = Counter(
            p + "live_requests",
            "Live view requests answered, by what (page, static, state, image).",
            ["what"],
            registry=r,
        )
        self.live_refused = Counter(
            p + "live_refused",
            "Live view requests refused, by reason (off, remote, host, busy).",
            ["reason"],
            registry=r,
        )
        self.live_render_seconds = Histogram(
            p + "live_render_seconds",
            "Time to decode, draw and encode one live view picture (on the viewer's thread).",
            ["kind"],
            buckets=LATENCY_BUCKETS,
            registry=r,
        )

    def describe_cpu(self, cpu: Any, precision: Any) -> None:
        """Fill ``hrc_edge_cpu_info`` from ``edge.inference.cpu``'s ``CpuInfo`` and
        ``PrecisionChoice``."""
        self.cpu_info.info(
            {
                "model": cpu.model,
                "vector": ",".join(cpu.vector_extensions) or "none",
                "precision": precision.precision,
                "precision_reason": precision.reason,
            }
        )

    def describe_models(self, models: Any) -> None:
        """Fill ``hrc_edge_model_info{model,...}`` from an ``edge.inference.models.ModelSet``."""
        for m in (models.fusion, models.safety, models.contact):
            self.model_info.labels(model=m.name).info(
                {
                    "variant": m.manifest.variant,
                    "architecture_version": str(m.manifest.architecture_version),
                    "precision": m.manifest.precision,
                    "backend": m.session.backend,
                    "hint": m.session.hint or "none",
                    "trained": str(m.manifest.trained).lower(),
                }
            )

    def render(self) -> bytes:
        """The Prometheus text exposition of every metric."""
        return generate_latest(self.registry)
