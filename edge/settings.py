"""Settings of the edge process (``hrc edge``): one pydantic-settings class, ``HRC_`` env prefix.

Every ``hrc edge`` flag has an environment twin (``--cloud-url`` <-> ``HRC_CLOUD_URL``, ...);
a flag wins over the environment. Lists (endpoints, cells, thresholds) are given in the
environment comma-separated: ``HRC_ZENOH_CONNECT=tcp/10.0.0.5:7447,tcp/10.0.0.6:7447``.
Nothing is built at import time: the CLI calls ``EdgeSettings(**flags)`` or ``get_settings()``,
tests build ``EdgeSettings(...)`` explicitly.
"""

from __future__ import annotations

import re
from functools import lru_cache
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import Field, SecretStr, field_validator, model_validator
from pydantic_settings import BaseSettings, NoDecode, SettingsConfigDict

__all__ = ["DEFAULT_CONTACT_THRESHOLDS", "EdgeSettings", "get_settings"]

#: P2 eq. (1) epsilon per joint (Nm): the lower nominal torque thresholds of Franka Robotics'
#: default robot behaviour (franka_ros2). Tune per robot, payload and tool.
DEFAULT_CONTACT_THRESHOLDS: tuple[float, ...] = (25.0, 25.0, 22.0, 20.0, 19.0, 17.0, 14.0)
_ID = re.compile(r"^[A-Za-z0-9_.-]{1,64}$")


def split_comma_list(value: Any) -> Any:
    """Accept ``"a,b"`` (environment) as well as a list (flags, tests)."""
    if isinstance(value, str):
        return [part.strip() for part in value.split(",") if part.strip()]
    return value


class EdgeSettings(BaseSettings):
    """Configuration of one edge process. Secrets (the cloud token) have no default."""

    model_config = SettingsConfigDict(env_prefix="HRC_", extra="ignore", frozen=True)

    # --- models and cloud -------------------------------------------------------------------
    models: Path = Field(
        description="Model repository: NAME/VARIANT/model.onnx + model.json and "
        "repository.json naming each model's default variant (docs/models.md)."
    )
    variants: Annotated[list[str], NoDecode] = Field(
        default_factory=list,
        description="NAME=VARIANT items: load these variants instead of the repository's "
        "defaults (HRC_VARIANTS=safety=edge,contact=tiny).",
    )
    allow_untrained: bool = Field(
        default=False,
        description="Run models whose manifests say training: null (random weights: their "
        "labels mean nothing). Off: such a directory is refused. For tests and smoke runs.",
    )
    cloud_url: str = Field(description="Base URL of the decision service, e.g. http://host:8000")
    cloud_token: SecretStr = Field(description="Bearer token with role edge (or admin).")
    cloud_token_file: Path | None = Field(
        default=None,
        description="File holding the cloud token (a container secret); read when cloud_token "
        "is not given, so the token need not sit in the environment.",
    )

    # --- zenoh ------------------------------------------------------------------------------
    zenoh_listen: Annotated[list[str], NoDecode] = Field(default_factory=list)
    zenoh_connect: Annotated[list[str], NoDecode] = Field(default_factory=list)
    zenoh_config: Path | None = Field(default=None, description="zenoh JSON5 config file.")
    zenoh_mode: Literal["peer", "client", "router"] = "peer"
    zenoh_multicast_scouting: bool | None = Field(
        default=None, description="None: off when endpoints are given, else on."
    )
    zenoh_open_timeout_s: float = Field(
        default=10.0,
        gt=0,
        le=3600,
        description="Start-up gives up (exit 1, one line) when the zenoh session is not open "
        "after this long (a client whose config tells zenoh to keep trying its router).",
    )

    # --- identity ---------------------------------------------------------------------------
    edge_id: str = "edge-1"
    cells: Annotated[list[str], NoDecode] = Field(
        default_factory=lambda: ["*"],
        description="Cells whose cameras and robots this edge serves; '*' is every cell.",
    )

    # --- local files and ports --------------------------------------------------------------
    spool: Path = Field(default=Path("var/edge/spool"), description="Disk spool directory.")
    http_host: str = "127.0.0.1"
    http_port: int = Field(default=9107, ge=0, le=65535, description="0 picks a free port.")

    # --- live view (docs/live.md): operators' images, so off and local by default ----------
    live: bool = Field(
        default=False, description="Serve /live on the HTTP port (frames, crops, telemetry)."
    )
    live_allow_remote: bool = Field(
        default=False,
        description="Let other machines than this one open /live (default: loopback only).",
    )
    live_seconds: float = Field(
        default=5.0, gt=0, le=60, description="Seconds of telemetry and decisions shown."
    )

    # --- incident recorder (edge.incidents, docs/incidents.md): no images, ever ----------
    incidents: bool = Field(
        default=True,
        description="Keep the last seconds of predictions, guard messages and instructions "
        "and write an MCAP file around every danger or stop.",
    )
    incidents_dir: Path | None = Field(
        default=None,
        description="Directory of the incident files (default: 'incidents' beside the spool).",
    )
    incidents_before_s: float = Field(
        default=10.0,
        gt=0,
        le=300,
        description="Seconds before the trigger in a file (the ring buffer's seconds bound).",
    )
    incidents_after_s: float = Field(
        default=5.0,
        ge=0,
        le=300,
        description="Seconds after the last stop message of an incident before it is written.",
    )
    incidents_max_s: float = Field(
        default=60.0, gt=0, le=3600, description="Longest incident after its trigger (seconds)."
    )
    incidents_buffer_bytes: int = Field(
        default=16 * 1024 * 1024,
        ge=64 * 1024,
        description="The ring buffer's byte bound (payload, all cells; also the most an "
        "incident keeps after its trigger).",
    )
    incidents_queue: int = Field(
        default=10_000, ge=10, description="Messages waiting for the recorder (full: dropped)."
    )
    incidents_max_bytes: int = Field(
        default=1024 * 1024 * 1024,
        ge=1024 * 1024,
        description="Size cap of the incident directory (oldest files removed first).",
    )
    incidents_retention_days: float = Field(
        default=30.0, gt=0, description="Incident files older than this are removed."
    )

    # --- Algorithm 1 (DESIGN.md section 5) --------------------------------------------------
    # Model-shaped values come from the manifests (edge.inference.shapes); these settings are
    # optional overrides that must agree with them (None: take the manifest's).
    frames: int | None = Field(
        default=None, ge=1, le=256, description="N: RGB frames per fusion input (manifest's)."
    )
    skeleton_frames: int | None = Field(
        default=None, ge=1, le=1024, description="N_s: skeleton frames (manifest's)."
    )
    stride: int | None = Field(
        default=None, ge=1, le=10_000, description="Frames between ticks per camera; None = N."
    )
    max_bodies: int | None = Field(
        default=None, ge=1, le=6, description="M: bodies per skeleton input (manifest's)."
    )

    # --- keeping up (edge.pipeline.keepup, docs/edge.md "When the models cannot keep up") ---
    camera_priority: Annotated[list[str], NoDecode] = Field(
        default_factory=list,
        description="Cameras (cell/camera or camera), most important first: while the models "
        "cannot keep up the last slows down first. Unlisted cameras follow, in the order the "
        "edge first heard them.",
    )
    keep_up_degrade: bool = Field(
        default=True,
        description="While the models cannot keep up, give the lowest-priority cameras a "
        "larger stride (restored when load falls); off: ticks only coalesce.",
    )
    keep_up_max_tick_s: float = Field(
        default=1.0,
        gt=0,
        le=60,
        description="A slowed camera's ticks stay at most this far apart (the cloud's "
        "stale_after is 2 s by default).",
    )
    keep_up_interval_s: float = Field(
        default=2.0, gt=0, le=600, description="Seconds between two stride steps at least."
    )

    history_max_bytes: int = Field(
        default=256 * 1024 * 1024, ge=1024, description="Encoded image bytes kept per camera."
    )
    frame_max_skew_s: float = Field(
        default=5.0, gt=0, description="Frames timed farther than this from the edge are dropped."
    )
    camera_gap_s: float = Field(
        default=2.0, gt=0, description="A gap in frame times this long resets the history."
    )
    camera_expire_s: float = Field(
        default=60.0, gt=0, description="A camera silent this long loses its slot."
    )
    camera_stale_s: float = Field(
        default=2.0, gt=0, description="/readyz fails while a camera's newest frame is older."
    )
    max_cameras: int = Field(default=32, ge=1, le=1024, description="Cameras tracked at most.")

    # --- contact (P2 2.3, 2.4.2) ------------------------------------------------------------
    telemetry_rate_hz: float = Field(
        default=200.0, gt=0, description="Robot sample rate the contact model expects."
    )
    contact_window: int | None = Field(
        default=None, ge=1, le=10_000, description="W samples (the contact manifest's)."
    )
    contact_stride: int = Field(default=10, ge=1, le=10_000, description="Samples between runs.")
    contact_thresholds: Annotated[list[float], NoDecode] = Field(
        default_factory=lambda: list(DEFAULT_CONTACT_THRESHOLDS),
        description="P2 eq. (1) epsilon per joint, Nm (7 values).",
    )
    contact_max_age_s: float = Field(
        default=1.0,
        gt=0,
        description="Telemetry or a contact result older than this makes contact unknown.",
    )
    robots: Annotated[list[str], NoDecode] = Field(
        default_factory=list,
        description="Robots whose telemetry is expected from the start, as cell/robot: their "
        "cell's contact is unknown (missing) until they are heard.",
    )
    telemetry_resync_step_s: float = Field(
        default=1.0, gt=0, description="A robot clock step back this large restarts its buffer."
    )
    robot_expire_s: float = Field(
        default=60.0, gt=0, description="A robot silent this long loses its buffer slot."
    )

    # --- the guard (edge.pipeline.guard, docs/separation.md) --------------------------------
    guard_valid_for_s: float = Field(
        default=0.2,
        gt=0,
        le=5.0,
        description="How long a robot may follow one guard message (its valid_for_s): a few "
        "frames at 30 fps, so a dead edge stops the robot within it.",
    )
    guard_interval_s: float = Field(
        default=0.1,
        gt=0,
        le=1.0,
        description="Longest gap between two guard messages of a cell when no frame comes "
        "(each then carries the monitor's verdict: no fresh view, stale telemetry).",
    )
    v_h_floor: Literal["approaching", "always"] = Field(
        default="approaching",
        description="The separation monitor's reading of ISO 13855's 1.6 m/s in S_p: while the "
        "person approaches (default), or in every frame (more conservative: it stops the robot "
        "for anyone watching within about a metre; docs/separation.md).",
    )
    guard_takeover: Annotated[list[str], NoDecode] = Field(
        default_factory=list,
        description="Which camera may take over for one the predictor says fail (the guard's "
        "camera fault, docs/separation.md), as CELL/CAMERA=OTHER, one pair each: in a cell "
        "named here only the cameras given cover a camera; in other cells any camera does.",
    )
    robot_calibrations: Annotated[list[str], NoDecode] = Field(
        default_factory=list,
        description="Robot calibration files (JSON, or YAML with pyyaml) read at start, as "
        "CELL=FILE (FILE alone when the edge serves one cell); the wire's "
        "hrc/{cell}/robot/{robot}/calibration replaces them when it comes.",
    )
    robot_models: Annotated[list[str], NoDecode] = Field(
        default_factory=list,
        description="Arm models other than the built-in panda, as NAME=URDF: a robot "
        "calibration naming model NAME uses that URDF's kinematics and collision capsules.",
    )

    decode_reduce: Literal[1, 2, 4, 8] | None = Field(
        default=None,
        description="Decode frames at 1/f size; None: chosen per frame from the model sizes.",
    )

    pipeline_depth: int = Field(
        default=1,
        ge=0,
        le=8,
        description="Prepared batches that may wait for the models: the next tick is decoded "
        "while the models run (a full queue blocks the prepare stage, nothing is dropped); "
        "0: prepare and infer serially on one worker thread.",
    )

    # --- inference --------------------------------------------------------------------------
    precision: Literal["auto", "fp32", "int8"] = Field(
        default="auto",
        description="Which exported files to load: model.json (fp32) or model.int8.json; "
        "auto: int8 where the CPU has VNNI or AMX and the models have int8 files, else fp32 "
        "(edge.inference.cpu).",
    )
    backend: Literal["onnxruntime", "openvino"] = Field(
        default="onnxruntime",
        description="Inference backend: onnxruntime (default, portable) or openvino (extra).",
    )
    ov_hint: Literal["fp32", "bf16"] = Field(
        default="fp32",
        description="openvino only: precision of float layers; bf16 needs a bf16-capable CPU.",
    )
    ort_threads: int = Field(
        default=2, ge=1, le=256, description="Intra-op threads of either backend."
    )
    contact_ort_threads: int = Field(default=1, ge=1, le=256)

    # --- queues and uplink ------------------------------------------------------------------
    frame_history_extra: int = Field(
        default=0, ge=0, le=10_000, description="Frames kept beyond what Algorithm 1 needs."
    )
    telemetry_buffer: int = Field(
        default=2000, ge=1, le=1_000_000, description="Samples kept per robot (ring buffer)."
    )
    uplink_queue: int = Field(default=1000, ge=1, le=1_000_000, description="In-memory handoff.")
    uplink_batch: int = Field(default=200, ge=1, le=1000, description="Predictions per POST.")
    uplink_linger_ms: float = Field(default=20.0, ge=0, le=60_000)
    uplink_timeout_s: float = Field(default=5.0, gt=0, le=600)
    uplink_live_s: float = Field(
        default=2.0, gt=0, le=3600, description="Predictions this young go before the backlog."
    )
    uplink_backoff_base_s: float = Field(default=0.2, gt=0, le=60)
    uplink_backoff_max_s: float = Field(default=5.0, gt=0, le=600)
    spool_max_items: int = Field(default=200_000, ge=1)
    spool_max_bytes: int = Field(default=256 * 1024 * 1024, ge=1024)
    parked_max_items: int = Field(default=10_000, ge=1)
    ready_max_spool: int = Field(
        default=10_000, ge=1, description="/readyz fails while more items than this wait."
    )
    ready_max_refusals: int = Field(
        default=3,
        ge=1,
        description="/readyz fails while this many uploads in a row were refused (4xx, 5xx or "
        "a reply that is not an ingest reply); at once on 401/403.",
    )
    ready_max_old_fraction: float = Field(
        default=0.5,
        ge=0,
        le=1,
        description="/readyz fails while more than this fraction of the recent live "
        "predictions came back 'old' from the cloud (captured too long before they arrived).",
    )
    stall_after_s: float = Field(
        default=30.0, gt=0, description="/healthz fails when a thread has not looped this long."
    )
    log_level: Literal["DEBUG", "INFO", "WARNING", "ERROR"] = "INFO"

    @model_validator(mode="before")
    @classmethod
    def _token_from_file(cls, data: Any) -> Any:
        if not isinstance(data, dict) or data.get("cloud_token"):
            return data
        if not data.get("cloud_token_file"):
            return data
        path = Path(data["cloud_token_file"])
        try:
            token = path.read_text(encoding="utf-8").strip()
        except (OSError, UnicodeDecodeError) as exc:
            raise ValueError(f"cloud_token_file {path}: cannot read it ({exc})") from exc
        return {**data, "cloud_token": token}

    @field_validator(
        "zenoh_listen",
        "zenoh_connect",
        "cells",
        "contact_thresholds",
        "robots",
        "robot_calibrations",
        "robot_models",
        "guard_takeover",
        "variants",
        "camera_priority",
        mode="before",
    )
    @classmethod
    def _lists(cls, value: Any) -> Any:
        return split_comma_list(value)

    @field_validator("edge_id")
    @classmethod
    def _edge_id(cls, value: str) -> str:
        if not _ID.match(value):
            raise ValueError(f"got {value!r}, expected 1..64 characters of [A-Za-z0-9_.-]")
        return value

    @field_validator("cells")
    @classmethod
    def _cells(cls, value: list[str]) -> list[str]:
        if not value:
            raise ValueError("got no cells, expected at least one cell id or '*'")
        for cell in value:
            if cell != "*" and not _ID.match(cell):
                raise ValueError(f"got cell {cell!r}, expected '*' or [A-Za-z0-9_.-]{{1,64}}")
        return value

    @field_validator("robots")
    @classmethod
    def _robots(cls, value: list[str]) -> list[str]:
        for name in value:
            cell, _, robot = name.partition("/")
            if not (_ID.match(cell) and _ID.match(robot)):
                raise ValueError(f"got robot {name!r}, expected cell/robot ids")
        return value

    @field_validator("robot_models")
    @classmethod
    def _robot_models(cls, value: list[str]) -> list[str]:
        for item in value:
            name, sep, path = item.partition("=")
            if not sep or not _ID.match(name) or not path:
                raise ValueError(f"got robot model {item!r}, expected NAME=URDF")
        return value

    @field_validator("guard_takeover")
    @classmethod
    def _guard_takeover(cls, value: list[str]) -> list[str]:
        for item in value:
            where, sep, other = item.partition("=")
            cell, _, camera = where.partition("/")
            if not sep or not all(_ID.match(x) for x in (cell, camera, other)) or camera == other:
                raise ValueError(f"got guard takeover {item!r}, expected CELL/CAMERA=OTHER")
        return value

    def takeover_for(self, cell: str) -> dict[str, list[str]] | None:
        """The cell's ``guard_takeover`` as camera -> the cameras that may take over for it;
        None when the settings name none for the cell (any camera covers another)."""
        out: dict[str, list[str]] = {}
        for item in self.guard_takeover:
            where, _, other = item.partition("=")
            name, _, camera = where.partition("/")
            if name == cell:
                out.setdefault(camera, []).append(other)
        return out or None

    def incidents_directory(self) -> Path:
        """Where incident files go: ``incidents_dir``, else ``incidents`` beside the spool."""
        return (
            self.incidents_dir
            if self.incidents_dir is not None
            else self.spool.parent / "incidents"
        )

    def robot_calibration_files(self) -> list[tuple[str, Path]]:
        """``robot_calibrations`` as (cell, file); ``ValueError`` when a file names no cell
        and the edge does not serve exactly one."""
        out = []
        for item in self.robot_calibrations:
            cell, sep, path = item.partition("=")
            if not sep:
                served = [c for c in self.cells if c != "*"]
                if len(served) != 1:
                    raise ValueError(
                        f"robot calibration {item!r}: give CELL=FILE (the edge serves {self.cells})"
                    )
                cell, path = served[0], item
            if not _ID.match(cell):
                raise ValueError(f"robot calibration {item!r}: bad cell id {cell!r}")
            out.append((cell, Path(path)))
        return out

    def robot_model_files(self) -> dict[str, Path]:
        return {name: Path(path) for name, _, path in (m.partition("=") for m in self.robot_models)}

    @field_validator("contact_thresholds")
    @classmethod
    def _thresholds(cls, value: list[float]) -> list[float]:
        if len(value) != 7 or not all(v > 0 and v < float("inf") for v in value):
            raise ValueError(f"got {value}, expected 7 finite positive thresholds (Nm)")
        return value

    @field_validator("cloud_url")
    @classmethod
    def _url(cls, value: str) -> str:
        if not re.match(r"^https?://[^/\s]+", value):
            raise ValueError(f"got {value!r}, expected http(s)://host[:port][/prefix]")
        return value.rstrip("/")

    @field_validator("cloud_token")
    @classmethod
    def _token(cls, value: SecretStr) -> SecretStr:
        if not value.get_secret_value().strip():
            raise ValueError("the cloud token is empty")
        return value

    @model_validator(mode="after")
    def _checks(self) -> EdgeSettings:
        from edge.zenoh_config import listen_or_connect  # it imports this module

        if problem := listen_or_connect(self.zenoh_listen, self.zenoh_connect):
            raise ValueError(problem)
        if self.uplink_backoff_max_s < self.uplink_backoff_base_s:
            raise ValueError("uplink_backoff_max_s is smaller than uplink_backoff_base_s")
        if self.guard_valid_for_s <= self.guard_interval_s:
            raise ValueError(
                f"guard_valid_for_s {self.guard_valid_for_s} must exceed guard_interval_s "
                f"{self.guard_interval_s} (else a robot stops between two interval messages)"
            )
        if self.ov_hint != "fp32" and self.backend != "openvino":
            raise ValueError(f"ov_hint {self.ov_hint} is given, but the backend is {self.backend}")
        return self


@lru_cache(maxsize=1)
def get_settings() -> EdgeSettings:
    """The process's settings from the environment (cached; tests build their own)."""
    return EdgeSettings()  # required fields come from the env
