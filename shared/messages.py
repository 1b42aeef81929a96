"""Messages that cross the edge/cloud/robot boundary, REST API version ``v1``.

These pydantic models are the contract of ``/v1`` (DESIGN.md section 8). Changing a
field here changes the wire.

Compatibility rule. Every model refuses unknown fields (``extra="forbid"``: a typo is an
error, not a silent default), so a message with a field its reader does not know is
refused. Hence:

- a new field is always optional (absent means what the message meant before it existed);
- it is added on the *reading* side before any writer sends it: first deploy the readers
  that accept it (the cloud for ``Prediction``/``PredictionBatch``; robot clients and other
  consumers for ``Instruction``/``Basis``), then the writers that send it (the edge; the
  cloud). A new enum value is the same kind of change;
- removing, renaming or retyping a field, or changing what absence means, needs ``/v2``.

Fields added this way: ``PredictionBatch.sent_at``, ``Prediction.contact_unknown``,
``IngestReply.old``, ``Basis.contact_unknown`` and ``Basis.robots``; reasons ``latched`` and
``not_owner``; the ``Hrc-Valid-For`` response header (``VALID_FOR_HEADER``); for provenance:
``Prediction.models`` (``ModelRef``), ``Basis.models``, ``Basis.unattributed``,
``CameraState.model`` and ``RobotState.model``. Separation monitoring:
``Prediction.separation`` (``Separation``, ``SeparationPair``); ``Basis.decided_by``,
``Basis.separation`` (``SeparationBasis``), ``Basis.separation_unknown`` and the reason
``separation_unknown``.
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
    model_validator,
)

from shared.vocab import (
    Action,
    CommandKind,
    ContactType,
    ContactUnknown,
    DecidedBy,
    ModelName,
    Reason,
    RobotPlan,
    SafetyLevel,
    SafetyState,
    SeparationUnknown,
)

__all__ = [
    "API_PREFIX",
    "API_VERSION",
    "MAX_BATCH",
    "SHA256_PREFIX",
    "VALID_FOR_HEADER",
    "ActionEstimate",
    "Basis",
    "CameraState",
    "Command",
    "ContactEstimate",
    "Estimate",
    "Id",
    "IngestReply",
    "Instruction",
    "ModelRef",
    "Pose2D",
    "Prediction",
    "PredictionBatch",
    "RobotState",
    "SafetyEstimate",
    "Separation",
    "SeparationBasis",
    "SeparationPair",
]

API_VERSION = "v1"
API_PREFIX = f"/{API_VERSION}"
#: Most predictions one POST may carry; more is 413.
MAX_BATCH = 1000
#: Response header of an instruction read: seconds it stays valid from the moment it was sent
#: (a robot keeps that deadline on its own monotonic clock, whatever its wall clock says).
VALID_FOR_HEADER = "Hrc-Valid-For"

#: Hex digits of a model file's sha256 that a ``ModelRef`` carries: 48 bits, enough to tell
#: apart every model a fleet will ever run, short enough for every prediction row.
SHA256_PREFIX = 12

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


class ModelRef(_Strict):
    """One model behind a prediction: which network, which build of it, which file."""

    name: ModelName
    version: Annotated[
        str, StringConstraints(min_length=1, max_length=64, pattern=r"^[A-Za-z0-9_.+-]+$")
    ] = Field(
        description="The build as its manifest states it, variant-v{architecture}-precision, "
        "e.g. edge-v1-int8."
    )
    sha256: Annotated[
        str, StringConstraints(pattern=rf"^[0-9a-f]{{{SHA256_PREFIX}}}$", strict=True)
    ] = Field(
        description=f"The first {SHA256_PREFIX} lowercase hex digits of the sha256 of the "
        "ONNX file the edge loaded (the int8 file has its own)."
    )


_CODE = r"^[a-z0-9_]{1,64}$"
_PART = r"^[A-Za-z0-9_.:-]{1,64}$"


class SeparationPair(_Strict):
    """The closest human body part and robot link (names as the edge's models have them)."""

    human_part: str = Field(pattern=_PART)
    robot_link: str = Field(pattern=_PART)


class Separation(_Strict):
    """The edge's separation monitor at the tick (the guard channel's verdict, docs/wire.md):
    distances in metres, null where unknown (no robot calibration, no fresh skeleton)."""

    level: SafetyLevel
    speed_scale: Finite = Field(ge=0.0, le=1.0)
    separation_m: Finite | None = Field(default=None, ge=0.0)
    protective_m: Finite | None = Field(default=None, ge=0.0)
    closest: SeparationPair | None = None
    reason: str = Field(pattern=_CODE)


class SeparationBasis(Separation):
    """The separation an instruction used (``Basis.separation``): the edge's verdict and
    which prediction carried it."""

    prediction_id: str
    camera_id: Id
    edge_id: Id


class Prediction(_Strict):
    """One edge prediction: what one camera (and the cell's robot telemetry) showed at one tick."""

    id: PredictionId = Field(description="Idempotency key: a repeated id changes nothing.")
    cell_id: Id
    camera_id: Id
    edge_id: Id
    captured_at: WireTime = Field(description="Capture time of the newest frame, RFC 3339.")
    action: ActionEstimate | None = None
    safety: SafetyEstimate | None = None
    contact: ContactEstimate | None = Field(
        default=None,
        description="The contact classifier's result; null when the cell has no robot "
        "telemetry or contact is unknown (then contact_unknown says why).",
    )
    contact_unknown: ContactUnknown | None = Field(
        default=None,
        description="Why contact is unknown: robot telemetry was expected but is missing, "
        "stale, out of order, or the contact model failed. Only with contact null; never "
        "read as no_contact.",
    )
    operator_position: tuple[Finite, Finite, Finite] | None = Field(
        default=None, description="Operator (SpineBase) in world coordinates, metres."
    )
    contact_threshold: bool | None = Field(
        default=None,
        strict=True,
        description="P2 eq. (1) on tau_ext fired (|tau_ext| > epsilon on some joint); null if "
        "no telemetry.",
    )

    separation: Separation | None = Field(
        default=None,
        description="The edge's separation monitor for the cell at this tick (distance "
        "between the person and the arm, ISO/TS 15066 protective distance); null: an edge "
        "without it.",
    )

    models: list[ModelRef] | None = Field(
        default=None,
        max_length=len(ModelName),
        description="The models whose outputs this prediction carries (provenance): fusion "
        "with an action, contact with a contact, safety with a safety state the network "
        "gave; [] when only rules spoke (nobody in view: safety fail). null: the edge named "
        "none (an older edge that names no models); the cloud stores and counts such a prediction "
        "as unattributed.",
    )

    @model_validator(mode="after")
    def _contact_or_reason(self) -> Prediction:
        if self.contact is not None and self.contact_unknown is not None:
            raise ValueError("contact and contact_unknown exclude each other")
        if self.models is not None:
            _check_models(self)
        return self

    def model(self, name: ModelName) -> ModelRef | None:
        """The model of ``name`` this prediction names, if any."""
        for ref in self.models or ():
            if ref.name is name:
                return ref
        return None


def _check_models(p: Prediction) -> None:
    # Provenance must match the outputs: a label without its model, or a model without its
    # output, would send an incident to the wrong file.
    names = [m.name for m in p.models or ()]
    if len(set(names)) != len(names):
        raise ValueError(f"models names a network twice: {[str(n) for n in names]}")
    outputs = {
        ModelName.FUSION: ("action", p.action is not None),
        ModelName.CONTACT: ("contact", p.contact is not None),
    }
    for name, (field, present) in outputs.items():
        if present and name not in names:
            raise ValueError(f"{field} is set but models names no {name} model")
        if name in names and not present:
            raise ValueError(f"models names the {name} model but {field} is null")
    if ModelName.SAFETY in names and p.safety is None:
        raise ValueError("models names the safety model but safety is null")
    if (
        p.safety is not None
        and p.safety.label is not SafetyState.FAIL
        and ModelName.SAFETY not in names
    ):
        # fail may be a rule (nobody in view); every other state is the network's
        raise ValueError(f"safety is {p.safety.label} but models names no safety model")


class PredictionBatch(_Strict):
    predictions: list[Prediction] = Field(min_length=1, max_length=MAX_BATCH)
    sent_at: WireTime | None = Field(
        default=None,
        description="The edge's clock when it sent this batch, RFC 3339. The cloud keeps a "
        "per-edge clock offset from it and judges captured_at on its own clock; without it "
        "the offset is taken as 0 (and counted).",
    )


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

    @classmethod
    def stop(cls) -> Command:
        """The stop command: no target, speed 0 (every stop of the cloud and of the robot
        client is this one)."""
        return cls(kind=CommandKind.STOP, target=None, speed_scale=0.0)


class CameraState(_Strict):
    """What one camera of the cell contributed to the fused safety state."""

    state: SafetyState | None
    fresh: bool
    prediction_id: str | None = None
    model: ModelRef | None = Field(
        default=None,
        description="The safety model that gave this state; null when a rule did (fail: "
        "nobody in view) or the prediction named no models (see Basis.unattributed).",
    )


class RobotState(_Strict):
    """A robot the cell is configured with: whether its telemetry (contact) is fresh."""

    fresh: bool
    prediction_id: str | None = None
    model: ModelRef | None = Field(
        default=None, description="The contact model whose result the decision used."
    )


class Basis(_Strict):
    """What an instruction rests on, for audit and for the robot's operator display."""

    reason: Reason
    production_action: Action | None = None
    communication_action: Action | None = None
    safety_state: SafetyState | None = None
    contact: ContactType | None = Field(
        default=None, description="Null when contact is unknown (contact_unknown) or unused."
    )
    contact_unknown: ContactUnknown | None = Field(
        default=None,
        description="Why contact is unknown: the cell's telemetry is expected (configured or "
        "seen once) but missing, stale, or reported unknown by the edge. The level is then "
        "at least caution, danger under interaction or dangerous_observation.",
    )
    contact_threshold: bool | None = None
    threshold_raised: bool = Field(
        default=False,
        description="P2 eq. (1) fired while the classifier said no_contact, so the level was "
        "raised to at least caution (fail toward stopping).",
    )
    cameras: dict[str, CameraState] = Field(
        default_factory=dict,
        description="Every camera seen or configured; a configured camera that is silent is "
        "listed with state null or fresh false.",
    )
    robots: dict[str, RobotState] = Field(
        default_factory=dict, description="The cell's configured robots and their telemetry."
    )
    prediction_ids: list[str] = Field(default_factory=list)
    models: list[ModelRef] = Field(
        default_factory=list,
        description="Every model whose output the decision used (the fusion model of the "
        "actions, the safety model of the chosen camera state, the contact model), each once: "
        "fusion, safety, contact, then by sha256.",
    )
    unattributed: list[str] = Field(
        default_factory=list,
        description="Of prediction_ids, those that named no models (an edge from before "
        "an older edge): their models are unknown, not absent.",
    )
    decided_by: DecidedBy | None = Field(
        default=None,
        description="Which verdict set the level and the speed: cdm (the table), separation "
        "(the edge's separation monitor, or its absence: separation_unknown) or both alike. "
        "Null: the cell's edge sends no separation, the CDM alone decided.",
    )
    separation: SeparationBasis | None = Field(
        default=None,
        description="The freshest separation among the cell's fresh predictions, which the "
        "decision merged with the CDM; null when none is fresh or the edge sends none.",
    )
    separation_unknown: SeparationUnknown | None = Field(
        default=None,
        description="The cell's edge sends separations (configured, or seen once) but none is "
        "fresh: missing or stale. The level is then at least caution and the command at most "
        "hold (reason separation_unknown).",
    )
    camera_faults: list[str] = Field(
        default_factory=list,
        description="No camera of the cell has a fresh state other than fail: all of them "
        "(reason cameras_failed, a stop, unless danger decided); otherwise the expected "
        "cameras that are fail or silent and that no camera allowed to take over for them "
        "covers (reason camera_fault, a hold, unless a stop decided). Empty: none.",
    )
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

    @classmethod
    def stop(
        cls, cell_id: str, *, seq: int, issued_at: datetime, valid_until: datetime, reason: Reason
    ) -> Instruction:
        """A stop that rests on no perception: level danger, no plan, ``Command.stop()``, a
        basis of ``reason`` only. The cloud answers it for a cell without data or without an
        owner; the robot client makes it itself when it has no valid instruction."""
        return cls(
            cell_id=cell_id,
            seq=seq,
            issued_at=issued_at,
            valid_until=valid_until,
            safety_level=SafetyLevel.DANGER,
            plan=None,
            command=Command.stop(),
            basis=Basis(reason=reason),
        )


class IngestReply(_Strict):
    accepted: int = Field(ge=0)
    duplicates: int = Field(ge=0)
    late: int = Field(
        default=0,
        ge=0,
        description="Of the accepted: stored but not applied, because their camera had "
        "already delivered a prediction captured later (a retry or spool replay).",
    )
    old: int = Field(
        default=0,
        ge=0,
        description="Of the accepted: stored but never applied, because they were captured "
        "more than stale_after before they arrived (on the server's clock): a spool backlog.",
    )
    instructions: list[Instruction]
