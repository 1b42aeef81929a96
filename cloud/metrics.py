"""Prometheus metrics of one app instance (a registry per app, so tests never collide)."""

from __future__ import annotations

from prometheus_client import CollectorRegistry, Counter, Gauge, Histogram, generate_latest

__all__ = ["Metrics"]


class Metrics:
    def __init__(self) -> None:
        self.registry = CollectorRegistry(auto_describe=True)
        r = self.registry
        self.predictions = Counter(
            "hrc_cloud_predictions",
            "Predictions received, by result: accepted (stored), duplicate (id seen before, "
            "ignored), late (stored but older than its camera's newest, not applied).",
            ["result"],
            registry=r,
        )
        self.rejected = Counter(
            "hrc_cloud_requests_rejected",
            "Requests refused before any work, by HTTP status (401/403/413/422/503).",
            ["status"],
            registry=r,
        )
        self.instructions = Counter(
            "hrc_cloud_instructions",
            "Instructions issued (seq increments), by reason.",
            ["reason"],
            registry=r,
        )
        self.engine_errors = Counter(
            "hrc_cloud_engine_errors", "Engine groups that failed (database errors).", registry=r
        )
        self.group_seconds = Histogram(
            "hrc_cloud_engine_group_seconds",
            "Time to process one engine group (one transaction).",
            buckets=(0.0005, 0.001, 0.002, 0.005, 0.01, 0.02, 0.05, 0.1, 0.2, 0.5, 1.0),
            registry=r,
        )
        self.queue_depth = Gauge(
            "hrc_cloud_engine_queue_depth", "Jobs waiting for the engine.", registry=r
        )
        self.cells = Gauge("hrc_cloud_cells", "Cells known to the engine.", registry=r)
        self.waiters = Gauge(
            "hrc_cloud_instruction_waiters", "Long-polls and SSE streams waiting.", registry=r
        )

    def render(self) -> bytes:
        return generate_latest(self.registry)
