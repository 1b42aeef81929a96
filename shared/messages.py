"""Messages that cross the edge/cloud/robot boundary, REST API version ``v1``.

These pydantic models are the contract of ``/v1`` (issue 2, DESIGN.md section 8). Changing a
field here changes the wire: add optional fields freely, anything else needs ``/v2``.
"""

from __future__ import annotations

import math
from datetime import datetime
from typing import Annotated, Generic, TypeVar

from pydantic import (
    AfterValidator,
    AwareDatetime,
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Field,
    Strict,
    StringConstraints,
)

from shared.vocab import (
    Action,
    CommandKind,
    ContactType,
    Reason,
    RobotPlan,
    SafetyLevel,
    SafetyState,
)

__all__ = [
    "API_PREFIX",
    "API_VERSION",
    "MAX_BATCH",
    "ActionEstimate",
    "Basis",
    "CameraState",
    "Command",
    "ContactEstimate",
    "Estimate",
    "Id",
    "IngestReply",
    "Instruction",
    "Pose2D",
    "Prediction",
    "PredictionBatch",
    "SafetyEstimate",
]

API_VERSION = "v1"
API_PREFIX = f"/{API_VERSION}"
#: Most predictions one POST may carry; more is 413.
MAX_BATCH = 1000

#: Identifiers of cells, cameras, edges and robots: safe in URLs, zenoh keys and file names.
Id = Annotated[str, StringConstraints(min_length=1, max_length=64, pattern=r"^[A-Za-z0-9_.-]+$")]
#: Prediction ids are idempotency keys chosen by the edge. No control characters: they must be
#: storable in every database (PostgreSQL text refuses NUL) and printable in logs.
PredictionId = Annotated[
    str, StringConstraints(min_length=1, max_length=128, pattern=r"^[^\x00-\x1f\x7f]+$")
]


def _finite(v: float) -> float:
    if not math.isfinite(v):
        raise ValueError("must be a finite number")
    return v


# Strict: a JSON number only (no "0.5" strings, no booleans), as the schema says.
Finite = Annotated[float, Strict(), AfterValidator(_finite)]


def _time_text(v: object) -> object:
    # A wire time is RFC 3339 text (or a datetime from Python code), never a bare number.
    if isinstance(v, (str, datetime)):
        return v
    raise ValueError("must be an RFC 3339 date-time string")


#: A time on the wire: RFC 3339 with an offset.
WireTime = Annotated[AwareDatetime, BeforeValidator(_time_text)]

L = TypeVar("L", Action, SafetyState, ContactType)


class _Strict(BaseModel):
    # Unknown fields are refused so that a typo on the wire is an error, not a silent default.
    model_config = ConfigDict(extra="forbid", frozen=True)


class Estimate(_Strict, Generic[L]):
    """A classifier's top label and its confidence."""

    label: L
    confidence: float = Field(ge=0.0, le=1.0, strict=True)


ActionEstimate = Estimate[Action]
SafetyEstimate = Estimate[SafetyState]
ContactEstimate = Estimate[ContactType]


class Prediction(_Strict):
    """One edge prediction: what one camera (and the cell's robot telemetry) showed at one tick."""

    id: PredictionId = Field(description="Idempotency key: a repeated id changes nothing.")
    cell_id: Id
    camera_id: Id
    edge_id: Id
    captured_at: WireTime = Field(description="Capture time of the newest frame, RFC 3339.")
    action: ActionEstimate | None = None
    safety: SafetyEstimate | None = None
    contact: ContactEstimate | None = None
    operator_position: tuple[Finite, Finite, Finite] | None = Field(
        default=None, description="Operator (SpineBase) in world coordinates, metres."
    )
    contact_threshold: bool | None = Field(
        default=None,
        strict=True,
        description="P2 eq. (1) on tau_ext fired (|tau_ext| > epsilon on some joint); null if "
        "no telemetry.",
    )


class PredictionBatch(_Strict):
    predictions: list[Prediction] = Field(min_length=1, max_length=MAX_BATCH)


class Pose2D(_Strict):
    """A robot base pose in world coordinates: metres and radians."""

    x: Finite
    y: Finite
    theta: Finite = 0.0


class Command(_Strict):
    kind: CommandKind
    target: Pose2D | None = None
    speed_scale: float = Field(ge=0.0, le=1.0)
    follow_distance: float | None = Field(
        default=None,
        ge=0.0,
        allow_inf_nan=False,
        description="For kind follow: the distance (metres) to keep to the operator at target.",
    )


class CameraState(_Strict):
    """What one camera of the cell contributed to the fused safety state."""

    state: SafetyState | None
    fresh: bool
    prediction_id: str | None = None


class Basis(_Strict):
    """What an instruction rests on, for audit and for the robot's operator display."""

    reason: Reason
    production_action: Action | None = None
    communication_action: Action | None = None
    safety_state: SafetyState | None = None
    contact: ContactType | None = None
    contact_threshold: bool | None = None
    threshold_raised: bool = Field(
        default=False,
        description="P2 eq. (1) fired while the classifier said no_contact, so the level was "
        "raised to at least caution (fail toward stopping).",
    )
    cameras: dict[str, CameraState] = Field(default_factory=dict)
    prediction_ids: list[str] = Field(default_factory=list)
    rules_version: int | None = None
    tree_version: int | None = None


class Instruction(_Strict):
    """The current instruction of a cell. A robot must stop when ``valid_until`` has passed
    without a newer instruction (the cloud or the network may be gone)."""

    cell_id: Id
    seq: int = Field(ge=0, description="Increases on every change of the instruction.")
    issued_at: datetime
    valid_until: datetime
    safety_level: SafetyLevel
    plan: RobotPlan | None
    command: Command
    basis: Basis


class IngestReply(_Strict):
    accepted: int = Field(ge=0)
    duplicates: int = Field(ge=0)
    late: int = Field(
        default=0,
        ge=0,
        description="Of the accepted: stored but not applied, because their camera had "
        "already delivered a prediction captured later (a retry or spool replay).",
    )
    instructions: list[Instruction]
