"""Prometheus metrics of one app instance (a registry per app, so tests never collide)."""

from __future__ import annotations

from prometheus_client import CollectorRegistry, Counter, Gauge, Histogram, generate_latest

from cloud.cells import CellConfig
from shared.messages import CameraState, Instruction, RobotState

__all__ = ["Metrics"]


class Metrics:
    def __init__(self) -> None:
        self.registry = CollectorRegistry(auto_describe=True)
        r = self.registry
        self.predictions = Counter(
            "hrc_cloud_predictions",
            "Predictions received, by result: accepted (stored), duplicate (id seen before, "
            "ignored), late (stored but older than its camera's newest, not applied), old "
            "(stored, captured more than stale_after before it arrived: never applied).",
            ["result"],
            registry=r,
        )
        self.rejected = Counter(
            "hrc_cloud_requests_rejected",
            "Requests refused before any work, by HTTP status (401/403/413/422/503).",
            ["status"],
            registry=r,
        )
        self.refused = Counter(
            "hrc_cloud_predictions_refused",
            "Predictions refused one by one (422 naming them), by reason: future (captured "
            "after it was received, beyond the tolerance), cell (a cell the token may not "
            "post for), edge (another edge_id than the token's), time (no UTC form).",
            ["reason"],
            registry=r,
        )
        self.without_sent_at = Counter(
            "hrc_cloud_batches_without_sent_at",
            "Prediction batches without sent_at: their edge clock offset is taken as 0.",
            registry=r,
        )
        self.unattributed = Counter(
            "hrc_cloud_predictions_unattributed",
            "Predictions received that name no models (no models field: an edge from "
            "an older edge), by edge. Accepted and stored with models NULL; an "
            "instruction resting on one lists it in basis.unattributed.",
            ["edge"],
            registry=r,
        )
        self.edge_offset = Gauge(
            "hrc_cloud_edge_clock_offset_seconds",
            "Per edge: seconds added to its times to put them on the server's clock.",
            ["edge"],
            registry=r,
        )
        self.ingest_timeouts = Counter(
            "hrc_cloud_ingest_timeouts",
            "Requests answered 503 because the engine did not commit them within ingest_timeout.",
            registry=r,
        )
        self.write_failures = Counter(
            "hrc_cloud_write_failures", "Database write batches that failed.", registry=r
        )
        self.writes_owed = Gauge(
            "hrc_cloud_writes_owed",
            "Instructions published but not yet stored (the database is slow or failing).",
            registry=r,
        )
        self.cells_not_owned = Gauge(
            "hrc_cloud_cells_not_owned",
            "Known cells another engine owns (answered here only with not_owner stops).",
            registry=r,
        )
        self.source_up = Gauge(
            "hrc_cloud_source_up",
            "Configured sources of a cell: 1 while fresh, 0 while silent.",
            ["cell", "kind", "source"],
            registry=r,
        )
        self.write_timeouts = Counter(
            "hrc_cloud_write_timeouts",
            "Responses (long-polls, SSE streams) dropped because the client did not read "
            "within write_timeout.",
            registry=r,
        )
        self.instructions = Counter(
            "hrc_cloud_instructions",
            "Instructions issued (seq increments), by reason.",
            ["reason"],
            registry=r,
        )
        self.pruned = Counter(
            "hrc_cloud_pruned_rows",
            "Rows deleted by retention (older than retention_days), by table: predictions, "
            "instruction_history.",
            ["table"],
            registry=r,
        )
        self.prune_failures = Counter(
            "hrc_cloud_prune_failures",
            "Pruning passes that stopped on a database error (the next pass goes on).",
            registry=r,
        )
        self.engine_errors = Counter(
            "hrc_cloud_engine_errors", "Unexpected errors in the engine thread.", registry=r
        )
        self.group_seconds = Histogram(
            "hrc_cloud_engine_group_seconds",
            "Time from handing a write batch to the writer to its commit (or failure).",
            buckets=(0.0005, 0.001, 0.002, 0.005, 0.01, 0.02, 0.05, 0.1, 0.2, 0.5, 1.0),
            registry=r,
        )
        self.queue_depth = Gauge(
            "hrc_cloud_engine_queue_depth", "Jobs waiting for the engine.", registry=r
        )
        self.cells = Gauge("hrc_cloud_cells", "Cells known to the engine.", registry=r)
        self.relay_messages = Counter(
            "hrc_cloud_relay_messages",
            "Notifications between replicas (PostgreSQL LISTEN/NOTIFY), by direction: sent, "
            "received (from other replicas), invalid (ignored).",
            ["direction"],
            registry=r,
        )
        self.relay_superseded = Counter(
            "hrc_cloud_relay_superseded",
            "Instructions not sent to the other replicas because a newer one of their cell "
            "replaced them in the queue first.",
            registry=r,
        )
        self.relay_references = Counter(
            "hrc_cloud_relay_references",
            "Instructions too long for a notification, sent as a reference to the stored row.",
            registry=r,
        )
        self.relay_failures = Counter(
            "hrc_cloud_relay_failures",
            "Failures of the relay's connections (each retried with a backoff).",
            registry=r,
        )
        self.forwarded = Counter(
            "hrc_cloud_forwarded",
            "Requests for cells another replica owns, sent on to it, by result: ok, refused "
            "(it answered 4xx), failed (unreachable, 5xx or no address: 503 here).",
            ["result"],
            registry=r,
        )
        self.waiters = Gauge(
            "hrc_cloud_instruction_waiters", "Long-polls and SSE streams waiting.", registry=r
        )

    def observe_sources(self, inst: Instruction, cell: CellConfig) -> None:
        """Set ``source_up`` of the cell's configured cameras and robots from ``inst``."""
        for cam in cell.cameras:
            state: CameraState | RobotState | None = inst.basis.cameras.get(cam)
            self.source_up.labels(inst.cell_id, "camera", cam).set(int(bool(state and state.fresh)))
        for robot in cell.robots:
            state = inst.basis.robots.get(robot)
            self.source_up.labels(inst.cell_id, "robot", robot).set(
                int(bool(state and state.fresh))
            )

    def render(self) -> bytes:
        return generate_latest(self.registry)
