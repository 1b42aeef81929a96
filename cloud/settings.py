"""The cloud service's settings: one pydantic-settings class, read from ``HRC_CLOUD_*``.

Built explicitly (``Settings(...)`` in tests) or once per process via ``get_settings()``;
never at import time. ``HRC_DATABASE_URL`` keeps the name the issue gives it (no ``CLOUD_``).
"""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path
from typing import Literal

from pydantic import (
    AliasChoices,
    Field,
    SecretStr,
    ValidationError,
    field_validator,
    model_validator,
)
from pydantic_settings import BaseSettings, SettingsConfigDict

from cloud.errors import ConfigError

__all__ = ["DEFAULT_DATABASE_URL", "Settings", "get_settings"]

#: Relative to the working directory; the parent folder is created on start.
DEFAULT_DATABASE_URL = "sqlite:///var/hrc-cloud.db"


class Settings(BaseSettings):
    """Every knob of ``hrc cloud``. Times are seconds, judged by the server's clock."""

    model_config = SettingsConfigDict(
        env_prefix="HRC_CLOUD_", populate_by_name=True, extra="ignore", frozen=True
    )

    database_url: str = Field(
        default=DEFAULT_DATABASE_URL,
        validation_alias=AliasChoices("HRC_DATABASE_URL", "database_url"),
        description="Any SQLAlchemy URL; SQLite (WAL) by default, PostgreSQL via psycopg.",
    )
    tokens_file: Path | None = Field(
        default=None, description='JSON {"tokens": [{"token", "role", "cells"}]}.'
    )
    dev: bool = Field(default=False, description="Accept dev_token as an admin token.")
    dev_token: SecretStr | None = Field(
        default=None, description="The dev admin token (only used with dev); no default."
    )
    cells_file: Path | None = Field(default=None, description="Per-cell poses, JSON.")

    stale_after: float = Field(default=2.0, gt=0, le=3600)
    communication_ttl: float = Field(default=10.0, gt=0, le=86400)
    caution_speed_scale: float = Field(default=0.3, ge=0, le=1)
    contact_threshold_caution: bool = Field(
        default=True,
        description="P2 eq. (1) fired but the classifier says no_contact -> at least caution.",
    )

    # PostgreSQL sessions (cloud.store.SessionLimits; seconds, 0: off): a hung statement,
    # lock wait or replica, or a peer that vanished, must not keep locks.
    database_statement_timeout: float = Field(
        default=30.0, ge=0, le=3600, description="PostgreSQL statement_timeout."
    )
    database_lock_timeout: float = Field(
        default=5.0, ge=0, le=3600, description="PostgreSQL lock_timeout."
    )
    database_idle_in_transaction_timeout: float = Field(
        default=30.0, ge=0, le=3600, description="PostgreSQL idle_in_transaction_session_timeout."
    )
    database_keepalives_idle: int = Field(
        default=10,
        ge=0,
        le=3600,
        description="TCP keepalives, both ends: idle seconds before the first probe (0: the "
        "system's, and libpq's keepalives off).",
    )
    database_keepalives_interval: int = Field(
        default=5, ge=0, le=600, description="TCP keepalives: seconds between probes."
    )
    database_keepalives_count: int = Field(
        default=3, ge=0, le=100, description="TCP keepalives: probes lost before it is dead."
    )
    database_lease_idle_timeout: float | None = Field(
        default=None,
        ge=0,
        le=3600,
        description="The cell lease connection's idle_session_timeout (PostgreSQL 14+): a "
        "replica that stops pinging it (hung, stopped) loses its session and its cells' "
        "advisory locks. 0: off; at least stale_after (the keeper pings it 4 times within "
        "that); None: 2 x stale_after, at least 10 s.",
    )

    host: str = "127.0.0.1"
    port: int = Field(default=8080, ge=0, le=65535)
    access_log: bool = False
    tls_certfile: Path | None = Field(
        default=None, description="PEM certificate (chain) to serve HTTPS; with tls_keyfile."
    )
    tls_keyfile: Path | None = Field(default=None, description="PEM private key of tls_certfile.")
    advertise_url: str | None = Field(
        default=None,
        description="Replicas on PostgreSQL: the URL the other replicas reach this one at "
        "(forwarded predictions); None: the URL it listens on.",
    )
    replica_ca_file: Path | None = Field(
        default=None,
        description="The CA of the other replicas' HTTPS certificates (None: the system's).",
    )
    replica_tls_name: str | None = Field(
        default=None,
        description="The name the other replicas' certificates are checked against when "
        "their advertise_url is an address the certificate does not name (a pod IP); None: "
        "the URL's host.",
    )
    metrics_open: bool = Field(
        default=False,
        description="Serve /metrics without a token (it names edges, cells and clock "
        "offsets); by default it needs an admin or metrics token.",
    )
    docs: bool | None = Field(
        default=None,
        description="Serve /docs, /redoc and /openapi.json; None: only in dev mode.",
    )

    max_body_bytes: int = Field(default=4 * 1024 * 1024, ge=1024)
    long_poll_max: float = Field(
        default=30.0, gt=0, le=30, description="Upper bound of ?wait= (the API allows 30)."
    )
    stream_max_seconds: float = Field(
        default=300.0, gt=0, description="An SSE stream ends after this; clients reconnect."
    )
    queue_size: int = Field(
        default=50_000, ge=1, description="Predictions waiting for the engine; more -> 503."
    )
    group_max_predictions: int = Field(
        default=5000, ge=1, description="Most predictions committed in one transaction."
    )
    ingest_timeout: float = Field(
        default=4.0,
        gt=0,
        le=60,
        description="A POST not committed within this gets 503 (retry; ids make it safe). "
        "Below the edge uplink's own timeout (5 s), so the edge hears a clear answer.",
    )
    future_tolerance: float = Field(
        default=1.0,
        ge=0,
        le=60,
        description="A capture time (on the server's clock) later than its arrival by more "
        "than this is refused (422, counted).",
    )
    max_waiters: int = Field(
        default=1000, ge=1, description="Long-polls and SSE streams at once; more get 503."
    )
    max_waiters_per_token: int = Field(
        default=16,
        ge=1,
        description="Long-polls and SSE streams one token holds at once; more get 429 (so one "
        "token, e.g. a robot stuck in a retry loop, cannot take every slot from the others).",
    )
    write_timeout: float = Field(
        default=10.0,
        gt=0,
        le=300,
        description="A response the client does not read within this is dropped (a stalled "
        "long-poll or SSE reader must not hold a slot or memory).",
    )
    engine_stall_after: float = Field(
        default=10.0,
        gt=0,
        le=3600,
        description="/healthz answers 503 when the engine thread has not come round its loop "
        "for this long (a hang: the liveness probe then restarts the process). A dead engine "
        "thread ends the process (non-zero) whatever this is.",
    )
    acknowledge_roles: tuple[Literal["admin", "robot", "edge"], ...] = Field(
        default=("admin",),
        description="Roles that may acknowledge a latched stop (admin always; robot and edge "
        "tokens only for their own cells).",
    )

    # ---- retention (docs/cloud.md, "Retention") ----------------------------------------------
    retention_days: float = Field(
        default=30.0,
        ge=0,
        le=36500,
        description="Predictions and instruction history older than this are pruned by a "
        "background job (0: keep everything). Days, the one setting not in seconds.",
    )
    retention_batch: int = Field(
        default=1000, ge=1, le=100_000, description="Most rows deleted in one transaction."
    )
    retention_pause: float = Field(
        default=0.05,
        ge=0,
        le=10,
        description="Seconds between two pruning transactions (the engine's writes go between).",
    )
    retention_every: float = Field(
        default=3600.0, gt=0, le=86400, description="Seconds between two pruning passes."
    )

    # ---- the dashboard (/dashboard, docs/dashboard.md) --------------------------------------
    history_seconds: float = Field(
        default=600.0,
        ge=0,
        le=86400,
        description="Instructions kept for the dashboard's timeline (0: none are kept).",
    )
    history_max_rows: int = Field(
        default=100_000, ge=1, description="Upper bound of the instruction history, all cells."
    )
    dashboard_session_idle: float = Field(
        default=3600.0, gt=0, description="A dashboard session unused this long ends."
    )
    dashboard_session_max: float = Field(
        default=12 * 3600.0, gt=0, description="A dashboard session ends this long after sign-in."
    )
    dashboard_max_sessions: int = Field(
        default=1000, ge=1, description="Sessions kept; signing in beyond ends the least recent."
    )
    dashboard_max_streams: int = Field(
        default=50, ge=1, description="Open dashboard event streams; more get 503."
    )
    dashboard_secure_cookie: bool = Field(
        default=False,
        description="Mark the session cookie Secure even when the request is plain HTTP (set it "
        "behind a TLS-terminating proxy); HTTPS requests always get it.",
    )

    @field_validator("database_url")
    @classmethod
    def _sqlalchemy_url(cls, v: str) -> str:
        v = v.strip()
        if not v:
            raise ValueError("must be a SQLAlchemy URL, e.g. sqlite:///var/hrc-cloud.db")
        # psycopg (3) is the driver we ship; a bare postgresql:// would ask for psycopg2.
        if v.startswith(("postgresql://", "postgres://")):
            v = "postgresql+psycopg://" + v.split("://", 1)[1]
        return v

    @model_validator(mode="after")
    def _tls_pair(self) -> Settings:
        if (self.tls_certfile is None) != (self.tls_keyfile is None):
            raise ValueError("give tls_certfile and tls_keyfile together (or neither)")
        return self

    @model_validator(mode="after")
    def _lease_idle_timeout(self) -> Settings:
        t = self.database_lease_idle_timeout
        if t is not None and 0 < t < self.stale_after:
            raise ValueError(
                f"database_lease_idle_timeout ({t}) must be 0 (off) or at least stale_after "
                f"({self.stale_after}): the lease keeper pings every stale_after / 4"
            )
        return self

    @property
    def lease_idle_timeout(self) -> float:
        """``database_lease_idle_timeout``, its default worked out (seconds, 0: off)."""
        t = self.database_lease_idle_timeout
        return max(10.0, 2 * self.stale_after) if t is None else t

    @property
    def docs_enabled(self) -> bool:
        """The API docs are off in production unless asked for; on by default with --dev."""
        return self.docs if self.docs is not None else self.dev


@lru_cache(maxsize=1)
def get_settings() -> Settings:
    """The process's settings from the environment, built on first use.

    Raises ``ConfigError`` naming the variable when one is invalid."""
    try:
        return Settings()
    except ValidationError as exc:
        first = exc.errors()[0]
        field = str(first["loc"][0]) if first["loc"] else "?"
        name = "HRC_DATABASE_URL" if field == "database_url" else f"HRC_CLOUD_{field.upper()}"
        raise ConfigError(f"{name}: {first['msg']} (got {first.get('input')!r})") from exc
