"""Per-cell configuration (robot poses) and per-cell live state (what the edges reported).

``CellState`` is owned by the decision engine's thread: only it mutates a state, and it
mutates a clone first so that a failed database commit leaves the live state untouched.
Every time here is the server's receive time (epoch seconds), never an edge's clock.

The cells file (``HRC_CLOUD_CELLS_FILE``), JSON::

    {"default": {"tool_storage": {"x": 0, "y": 0, "theta": 0},
                 "handover": {"x": 1.5, "y": 0, "theta": 0}, "follow_distance": 1.0},
     "cells": {"cell-1": {"tool_storage": {...}, "handover": {...}, "follow_distance": 0.8}}}
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field, replace
from datetime import datetime
from pathlib import Path
from typing import Generic, TypeVar

from pydantic import BaseModel, ConfigDict, Field, ValidationError

from cloud.errors import ConfigError
from shared.messages import Id, Instruction, Pose2D, Prediction
from shared.vocab import COMMUNICATION_ACTIONS, Action, ContactType, SafetyState

__all__ = ["DEFAULT_CELL", "CellConfig", "CellState", "CellsConfig", "Observed"]


class CellConfig(BaseModel):
    """Where the robot of a cell goes for each plan (world frame, metres/radians)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    tool_storage: Pose2D = Field(description="RP1: where the toolboxes are.")
    handover: Pose2D = Field(description="RP2: where the robot hands the toolbox over.")
    follow_distance: float = Field(gt=0, le=20, description="RP3: distance kept to the operator.")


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

    def names(self) -> list[str]:
        """The cells the file names (sorted)."""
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
    """A value some prediction reported, when the server received it, and which one."""

    value: T
    received: float
    prediction_id: str


@dataclass
class CellState:
    """What the cloud currently knows of one cell."""

    cell_id: str
    last_received: float | None = None  # newest applied prediction, any camera
    production: Observed[Action] | None = None
    communication: Observed[Action] | None = None
    cameras: dict[str, Observed[SafetyState]] = field(default_factory=dict)
    contact: Observed[ContactType] | None = None
    threshold: Observed[bool] | None = None
    operator: Observed[tuple[float, float, float]] | None = None
    #: newest captured_at applied per camera: an older one is late (a retry or a spool replay)
    last_captured: dict[str, datetime] = field(default_factory=dict)
    instruction: Instruction | None = None
    #: when derivation must run again even without new input (a freshness deadline)
    next_change: float | None = None

    def clone(self) -> CellState:
        return replace(self, cameras=dict(self.cameras), last_captured=dict(self.last_captured))

    def apply(self, p: Prediction, received: float) -> bool:
        """Fold one prediction in. Returns False (and changes nothing) when it is late: its
        camera already delivered a prediction captured after it. Comparing captured_at only
        within one camera keeps edge clock offsets out of it."""
        newest = self.last_captured.get(p.camera_id)
        if newest is not None and p.captured_at < newest:
            return False
        self.last_captured[p.camera_id] = p.captured_at
        self.last_received = (
            received if self.last_received is None else max(self.last_received, received)
        )
        if p.action is not None:
            obs = Observed(p.action.label, received, p.id)
            if p.action.label in COMMUNICATION_ACTIONS:
                self.communication = obs
            else:
                self.production = obs
        if p.safety is not None:
            self.cameras[p.camera_id] = Observed(p.safety.label, received, p.id)
        if p.contact is not None:
            self.contact = Observed(p.contact.label, received, p.id)
        if p.contact_threshold is not None:
            self.threshold = Observed(p.contact_threshold, received, p.id)
        if p.operator_position is not None:
            self.operator = Observed(tuple(p.operator_position), received, p.id)
        return True
