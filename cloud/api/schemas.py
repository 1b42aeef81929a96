"""REST bodies that only the cloud API uses (CDM rules, planner, audit, errors).

Bodies that edges and robots exchange with the cloud live in ``shared.messages``. The CDM
table models are generated from the vocabularies, so the schema itself requires every
(contact, safety state) cell, allows only known labels, and no level below a cell's floor
(``cloud.decide.cdm.FLOORS``: incidental contact, the dangerous_observation and fail columns).
"""

from __future__ import annotations

from datetime import datetime
from typing import TYPE_CHECKING, Annotated, Any, Literal, Union

from pydantic import AfterValidator, BaseModel, ConfigDict, Field, create_model

from cloud.decide.cdm import FLOORS, floor_reason
from shared.messages import Prediction
from shared.vocab import (
    COMMUNICATION_ACTIONS,
    PRODUCTION_ACTIONS,
    ContactType,
    RobotPlan,
    SafetyLevel,
    SafetyState,
)

__all__ = [
    "AcknowledgementOut",
    "AcknowledgementPage",
    "AuditEntry",
    "AuditPage",
    "CdmRulesIn",
    "CdmRulesOut",
    "CdmTable",
    "DecideIn",
    "DecideOut",
    "ErrorBody",
    "EvaluateIn",
    "EvaluateOut",
    "Health",
    "PathStep",
    "PlannerExample",
    "PlannerExamplesIn",
    "PlannerTreeOut",
    "TreeLeaf",
    "TreeSplit",
    "WhoAmI",
]

_STRICT = ConfigDict(extra="forbid")


class _Body(BaseModel):
    model_config = _STRICT


class ErrorBody(_Body):
    detail: str


class WhoAmI(_Body):
    """``GET /v1/whoami``: what the caller's token may do."""

    role: Literal["admin", "edge", "robot", "viewer"]
    name: str = Field(description="The token's name in the tokens file (never the token).")
    cells: list[str] | None = Field(description="The cells it may access; null: every cell.")
    edge_id: str | None = Field(
        default=None, description="Edge tokens bound to one edge: the only edge_id it may send."
    )


class Health(_Body):
    status: str
    detail: str | None = None


# ---- CDM ------------------------------------------------------------------------------------


def _level_field(contact: ContactType, safety: SafetyState) -> tuple[Any, Any]:
    """A cell's level; below its floor is a validation error naming why (422 at this cell)."""
    floor = FLOORS.get((contact, safety))
    if floor is None:
        return SafetyLevel, Field(description=f"level when the state is {safety.value}")

    def at_floor(level: SafetyLevel) -> SafetyLevel:
        if level.rank < floor.rank:
            raise ValueError(f"{level.value} is below the floor: {floor_reason(contact, safety)}")
        return level

    allowed: list[Any] = [lvl.value for lvl in SafetyLevel if lvl.rank >= floor.rank]
    return Annotated[SafetyLevel, AfterValidator(at_floor)], Field(
        description=f"level when the state is {safety.value}: at least {floor.value}",
        json_schema_extra={"enum": allowed},
    )


def _row_model(contact: ContactType) -> type[BaseModel]:
    name = "Cdm" + "".join(part.title() for part in contact.value.split("_")) + "Row"
    row: type[BaseModel] = create_model(  # type: ignore[call-overload]  # see CdmTable
        name, __config__=_STRICT, **{s.value: _level_field(contact, s) for s in SafetyState}
    )
    row.__doc__ = f"Contact {contact.value}'s row: a level for every safety state."
    return row


CdmTable = create_model(  # type: ignore[call-overload]  # **fields: mypy also tries __base__
    "CdmTable",
    __config__=_STRICT,
    **{
        c.value: (
            _row_model(c),
            Field(description=f"row for contact {c.value}"),
        )
        for c in ContactType
    },
)
CdmTable.__doc__ = "The whole CDM table: a row for every contact type."


class CdmRulesIn(_Body):
    rules: CdmTable


class CdmRulesOut(_Body):
    version: int
    rules: CdmTable


class EvaluateIn(_Body):
    safety: SafetyState
    contact: ContactType | None = Field(
        description="Null: contact unknown (at least caution; danger under interaction or "
        "dangerous_observation)."
    )


class EvaluateOut(_Body):
    level: SafetyLevel
    rules_version: int


# ---- planner --------------------------------------------------------------------------------

if TYPE_CHECKING:  # a Literal built at run time is no type to a checker: labels are strings
    ProductionLabel = str
    CommunicationLabel = str
else:
    ProductionLabel = Literal[tuple(sorted(a.value for a in PRODUCTION_ACTIONS))]
    CommunicationLabel = Literal[tuple(sorted(a.value for a in COMMUNICATION_ACTIONS))]


class ExampleFeatures(_Body):
    production_action: ProductionLabel
    communication_action: CommunicationLabel


class DecideFeatures(_Body):
    """Either feature may be left out: the tree then takes the node's default."""

    production_action: ProductionLabel | None = None
    communication_action: CommunicationLabel | None = None


class PlannerExample(_Body):
    features: ExampleFeatures
    decision: RobotPlan


class PlannerExamplesIn(_Body):
    examples: list[PlannerExample] = Field(min_length=1, max_length=10_000)


class TreeLeaf(_Body):
    decision: str


class TreeSplit(_Body):
    attribute: str
    branches: dict[str, Union[TreeLeaf, TreeSplit]]  # noqa: UP007 (recursive forward ref)
    default: str


class PlannerTreeOut(_Body):
    version: int
    examples: list[PlannerExample]
    tree: TreeLeaf | TreeSplit


class DecideIn(_Body):
    features: DecideFeatures


class PathStep(_Body):
    attribute: str
    value: str | None
    matched: bool = Field(description="False: no branch for the value; the default decided.")


class DecideOut(_Body):
    decision: RobotPlan | None = Field(
        description="Null when the path met a value (or a missing feature) no example had at "
        "that node: no plan, the robot holds (the node's default would be a guess)."
    )
    path: list[PathStep]
    tree_version: int


# ---- audit ----------------------------------------------------------------------------------


class AuditEntry(_Body):
    prediction: Prediction
    received_at: datetime = Field(description="Server receive time.")
    applied: bool = Field(description="False: late or old (see status), never used.")
    status: Literal["applied", "late", "old"] | None = Field(
        default=None,
        description="applied; late (older than its camera's newest); old (captured more than "
        "stale_after before it arrived, on the server's clock). Null in older rows.",
    )
    captured_server_at: datetime | None = Field(
        default=None,
        description="captured_at on the server's clock (freshness is judged by it).",
    )


class AuditPage(_Body):
    cell_id: str
    predictions: list[AuditEntry]
    next_before: int | None = Field(
        default=None,
        description="Pass as ``before`` for the next (older) page; null on the last page.",
    )


class AcknowledgementOut(_Body):
    by: str = Field(description="The name of the token that acknowledged.")
    at: datetime
    latched_seq: int = Field(description="The seq of the danger stop that latched.")


class AcknowledgementPage(_Body):
    cell_id: str
    acknowledgements: list[AcknowledgementOut]
