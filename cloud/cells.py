"""Per-cell configuration (robot poses, expected sources, latching) and per-cell live state
(what the edges reported).

``CellState`` is owned by the decision engine's thread: only it mutates a state. Every time
here is a capture time on the server's clock (epoch seconds: ``captured_at`` mapped with
the edge's clock offset, ``cloud.clock``), never an edge's own clock.

The cells file (``HRC_CLOUD_CELLS_FILE``), JSON::

    {"default": {"tool_storage": {"x": 0, "y": 0, "theta": 0},
                 "handover": {"x": 1.5, "y": 0, "theta": 0}, "follow_distance": 1.0},
     "cells": {"cell-1": {"tool_storage": {...}, "handover": {...}, "follow_distance": 0.8,
                          "cameras": ["kinect-a", "kinect-b"],
                          "takeover": {"kinect-a": ["kinect-b"]}, "robots": ["panda"],
                          "latch_danger": true, "separation": true}}}

``cameras`` and ``robots`` are the cell's expected sources: a silent one shows in the
instruction's basis and in ``hrc_cloud_source_up``; an expected camera that is ``fail`` or
silent holds the cell unless one that ``takeover`` allows for it sees the cell
(``cloud.decide.cameras``; ``takeover`` names only ``cameras``); a configured robot makes
the cell's contact expected from its first prediction (missing telemetry is then unknown
contact, not ``no_contact``). ``latch_danger`` holds a danger stop until it is acknowledged.
``separation`` says the cell's edge sends its separation monitor's verdict: it is expected
from the first prediction (otherwise from the first prediction that carries one), and a
missing or stale one holds the robot (docs/cloud.md).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Generic, TypeVar

from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from cloud.errors import ConfigError
from shared.messages import Id, Instruction, ModelRef, Pose2D, Prediction, Separation
from shared.vocab import (
    COMMUNICATION_ACTIONS,
    Action,
    ContactType,
    ContactUnknown,
    ModelName,
    SafetyState,
)

__all__ = [
    "DEFAULT_CELL",
    "CellConfig",
    "CellState",
    "CellsConfig",
    "Observed",
    "SeparationSeen",
]


class CellConfig(BaseModel):
    """Where the robot of a cell goes for each plan (world frame, metres/radians)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    tool_storage: Pose2D = Field(description="RP1: where the toolboxes are.")
    handover: Pose2D = Field(description="RP2: where the robot hands the toolbox over.")
    follow_distance: float = Field(gt=0, le=20, description="RP3: distance kept to the operator.")
    cameras: tuple[Id, ...] = Field(
        default=(),
        description="Cameras expected in this cell: one that is fail or silent holds the robot "
        "unless a camera allowed to take over for it (takeover) sees the cell.",
    )
    takeover: dict[Id, tuple[Id, ...]] = Field(
        default_factory=dict,
        description="For a camera of cameras, the cameras that may take over for it when it "
        "is fail or silent (P2 fig. 5b); a camera not named has no substitute.",
    )
    robots: tuple[Id, ...] = Field(
        default=(), description="Robots of this cell: their telemetry (contact) is expected."
    )
    latch_danger: bool = Field(
        default=False,
        description="Hold a danger stop until POST /v1/cells/{cell}/acknowledge (off: the stop "
        "ends when perception says safe again).",
    )
    separation: bool = Field(
        default=False,
        description="The cell's edge sends separations: expected from the first prediction "
        "(off: from the first one that carries a separation).",
    )

    @model_validator(mode="after")
    def _takeover_names_cameras(self) -> CellConfig:
        known = set(self.cameras)
        listed = ", ".join(self.cameras) or "none"
        for cam, takers in self.takeover.items():
            if cam not in known:
                raise ValueError(f"takeover.{cam}: not one of the cell's cameras ({listed})")
            for taker in takers:
                if taker not in known:
                    raise ValueError(
                        f"takeover.{cam}: {taker!r} is not one of the cell's cameras ({listed})"
                    )
                if taker == cam:
                    raise ValueError(f"takeover.{cam}: a camera cannot take over for itself")
        return self


#: For cells the file does not name. Deployments should configure every cell.
DEFAULT_CELL = CellConfig(
    tool_storage=Pose2D(x=0.0, y=0.0, theta=0.0),
    handover=Pose2D(x=1.5, y=0.0, theta=0.0),
    follow_distance=1.0,
)


class _CellsFile(BaseModel):
    model_config = ConfigDict(extra="forbid")
    default: CellConfig = DEFAULT_CELL
    cells: dict[Id, CellConfig] = Field(default_factory=dict)


class CellsConfig:
    """Look-up of a cell's configuration, falling back to the file's (or built-in) default."""

    def __init__(
        self, cells: dict[str, CellConfig] | None = None, default: CellConfig = DEFAULT_CELL
    ):
        self._cells = dict(cells or {})
        self.default = default

    def for_cell(self, cell_id: str) -> CellConfig:
        return self._cells.get(cell_id, self.default)

    @property
    def named(self) -> list[str]:
        """The cells the file names (the engine claims them at start)."""
        return sorted(self._cells)

    @classmethod
    def from_file(cls, path: Path | None) -> CellsConfig:
        if path is None:
            return cls()
        try:
            parsed = _CellsFile.model_validate(json.loads(Path(path).read_text(encoding="utf-8")))
        except OSError as exc:
            raise ConfigError(f"cells file {path}: cannot read it ({exc.strerror})") from exc
        except json.JSONDecodeError as exc:
            raise ConfigError(f"cells file {path}: not JSON ({exc})") from exc
        except ValidationError as exc:
            first = exc.errors()[0]
            where = ".".join(str(p) for p in first["loc"])
            raise ConfigError(f"cells file {path}: {where}: {first['msg']}") from exc
        return cls(parsed.cells, parsed.default)


T = TypeVar("T")


@dataclass(frozen=True)
class Observed(Generic[T]):
    """A value some prediction reported, when it was captured (server clock), and which one;
    ``model``: the network that gave the value (None: a rule, or no network for this kind of
    value); ``attributed``: the prediction named its models (False: an edge from before
    an older edge, its models unknown)."""

    value: T
    at: float
    prediction_id: str
    model: ModelRef | None = None
    attributed: bool = True


@dataclass(frozen=True)
class SeparationSeen:
    """A prediction's separation (a cell-level verdict of the edge) and where it came from."""

    separation: Separation
    camera_id: str
    edge_id: str


@dataclass
class CellState:
    """What the cloud currently knows of one cell."""

    cell_id: str
    last_at: float | None = None  # newest applied capture time, any camera
    production: Observed[Action] | None = None
    communication: Observed[Action] | None = None
    cameras: dict[str, Observed[SafetyState]] = field(default_factory=dict)
    #: the newest contact result: a type, or why it is unknown (the edge said so)
    contact: Observed[ContactType | ContactUnknown] | None = None
    threshold: Observed[bool] | None = None
    operator: Observed[tuple[float, float, float]] | None = None
    #: per camera, the newest separation its predictions carried
    separations: dict[str, Observed[SeparationSeen]] = field(default_factory=dict)
    #: a prediction of this cell carried a separation once (in memory): expected from now on
    separation_seen: bool = False
    #: newest capture time applied per camera: an older one is late (a retry, a replay)
    last_captured: dict[str, float] = field(default_factory=dict)
    #: robot telemetry was reported once for this cell (persisted): it is expected from now on
    telemetry_seen: bool = False
    #: a danger stop held until acknowledged (cells with ``latch_danger``); the seq it began
    latched_seq: int | None = None
    instruction: Instruction | None = None
    #: when derivation must run again even without new input (a freshness deadline)
    next_change: float | None = None

    def apply(self, p: Prediction, at: float) -> bool:
        """Fold one prediction captured at ``at`` (server clock) in. Returns False (and
        changes nothing) when it is late: its camera already delivered a prediction
        captured after it."""
        newest = self.last_captured.get(p.camera_id)
        if newest is not None and at < newest:
            return False
        self.last_captured[p.camera_id] = at
        self.last_at = at if self.last_at is None else max(self.last_at, at)
        named = p.models is not None
        if p.action is not None:
            obs = Observed(p.action.label, at, p.id, p.model(ModelName.FUSION), named)
            if p.action.label in COMMUNICATION_ACTIONS:
                self.communication = obs
            else:
                self.production = obs
        if p.safety is not None:
            self.cameras[p.camera_id] = Observed(
                p.safety.label, at, p.id, p.model(ModelName.SAFETY), named
            )
        if p.contact is not None:
            self.contact = Observed(p.contact.label, at, p.id, p.model(ModelName.CONTACT), named)
        elif p.contact_unknown is not None:
            self.contact = Observed(p.contact_unknown, at, p.id, None, named)
        if p.contact_threshold is not None:
            self.threshold = Observed(p.contact_threshold, at, p.id, None, named)
        if p.operator_position is not None:
            self.operator = Observed(p.operator_position, at, p.id, None, named)
        if p.separation is not None:
            seen = SeparationSeen(p.separation, p.camera_id, p.edge_id)
            self.separations[p.camera_id] = Observed(seen, at, p.id, None, named)
            self.separation_seen = True
        return True

    @staticmethod
    def carries_telemetry(p: Prediction) -> bool:
        """Whether ``p`` says the cell has robot telemetry (a contact result or its absence
        with a reason, or P2 eq. (1))."""
        return (
            p.contact is not None
            or p.contact_unknown is not None
            or p.contact_threshold is not None
        )
