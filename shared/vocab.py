"""Label vocabularies (DESIGN.md section 3): the single definition of every label on a wire.

Every enum is a ``StrEnum`` whose values are the snake_case wire strings. The order of the
members is the order of model outputs (``probs[:, i]`` is ``list(Enum)[i]``) and of the
manifest ``labels`` lists; do not reorder.
"""

from __future__ import annotations

import sys
from enum import Enum

if sys.version_info >= (3, 11):  # robot controllers may run 3.10
    from enum import StrEnum  # novm (vermin: 3.11 only, and only imported there)
else:

    class StrEnum(str, Enum):  # the stand-in for Python 3.10
        """Python 3.11's ``enum.StrEnum`` as far as these enums use it: members are strings
        and print as their value."""

        def __str__(self) -> str:
            return str(self.value)


__all__ = [
    "COMMUNICATION_ACTIONS",
    "NTU_CODES",
    "PAPER_CODES",
    "PRODUCTION_ACTIONS",
    "Action",
    "CommandKind",
    "ContactType",
    "ContactUnknown",
    "DailyAction",
    "DecidedBy",
    "ModelName",
    "Reason",
    "RobotPlan",
    "SafetyLevel",
    "SafetyState",
    "SeparationUnknown",
    "StrEnum",
    "labels_of",
]


class Action(StrEnum):
    """Operator actions of P1's assembly action dataset (AAD), A1..A5 in order."""

    PART_PICKING = "part_picking"  # A1
    BRACKET_FIXING = "bracket_fixing"  # A2
    ROBOT_GUIDING = "robot_guiding"  # A3
    ROBOT_LEAVING = "robot_leaving"  # A4
    STATION_CHANGING = "station_changing"  # A5


PRODUCTION_ACTIONS: frozenset[Action] = frozenset(
    {Action.PART_PICKING, Action.BRACKET_FIXING, Action.STATION_CHANGING}
)
COMMUNICATION_ACTIONS: frozenset[Action] = frozenset({Action.ROBOT_GUIDING, Action.ROBOT_LEAVING})

#: P1's codes (A1..A5) for each action, as the paper's tables print them.
PAPER_CODES: dict[Action, str] = {a: f"A{i + 1}" for i, a in enumerate(Action)}


class DailyAction(StrEnum):
    """NTU-like daily actions the digital twin performs: the transfer-learning source domain
    (P1 III.B.1 pre-trains on NTU RGB+D). Model-output order; ``NTU_CODES`` names the NTU RGB+D
    class each one imitates."""

    DRINK = "drink"
    WAVE = "wave"
    POINT = "point"
    SIT_DOWN = "sit_down"
    STAND_UP = "stand_up"
    WALK = "walk"
    CLAP = "clap"
    PICK_UP = "pick_up"
    PHONE_CALL = "phone_call"
    CHECK_WATCH = "check_watch"
    BOW = "bow"
    CROSS_HANDS = "cross_hands"


#: The NTU RGB+D 60 class each daily action imitates (``label_map_ntu60.txt`` line numbers);
#: ``walk`` has no single-person NTU class (A59/A60 are two-person walks), so it maps to None.
NTU_CODES: dict[DailyAction, str | None] = {
    DailyAction.DRINK: "A1",  # drink water
    DailyAction.WAVE: "A23",  # hand waving
    DailyAction.POINT: "A31",  # pointing to something with finger
    DailyAction.SIT_DOWN: "A8",  # sitting down
    DailyAction.STAND_UP: "A9",  # standing up (from sitting position)
    DailyAction.WALK: None,
    DailyAction.CLAP: "A10",  # clapping
    DailyAction.PICK_UP: "A6",  # pickup
    DailyAction.PHONE_CALL: "A28",  # make a phone call/answer phone
    DailyAction.CHECK_WATCH: "A33",  # check time (from watch)
    DailyAction.BOW: "A35",  # nod head/bow
    DailyAction.CROSS_HANDS: "A40",  # cross hands in front (say stop)
}


class SafetyState(StrEnum):
    """P2's human action recognition states (safety HAR model outputs, in order)."""

    PASSING = "passing"
    OBSERVATION = "observation"
    DANGEROUS_OBSERVATION = "dangerous_observation"
    INTERACTION = "interaction"
    FAIL = "fail"


class ContactType(StrEnum):
    """P2's contact types (contact 1D-CNN outputs, in order)."""

    NO_CONTACT = "no_contact"
    INTENTIONAL_LINK5 = "intentional_link5"
    INTENTIONAL_LINK6 = "intentional_link6"
    INCIDENTAL_LINK5 = "incidental_link5"
    INCIDENTAL_LINK6 = "incidental_link6"


class ContactUnknown(StrEnum):
    """Why contact is unknown (``contact: null`` with this reason; DESIGN.md section 8).

    Not a class of the contact network: the state of a prediction or an instruction whose
    robot telemetry was expected but gave nothing usable. Unknown is never ``no_contact``."""

    MISSING = "missing"  # telemetry expected (configured or seen once) but none arrived
    STALE = "stale"  # the newest telemetry is older than allowed
    OUT_OF_ORDER = "out_of_order"  # robot sample times went backwards (a robot clock step)
    MODEL_FAILED = "model_failed"  # the contact model gave nothing usable (error, NaN)


class ModelName(StrEnum):
    """The edge's three networks, as a prediction's provenance names them (``ModelRef``)."""

    FUSION = "fusion"  # P1's fusion network: the action
    SAFETY = "safety"  # P2's safety 3D-CNN: the safety state
    CONTACT = "contact"  # P2's contact 1D-CNN: the contact type


class SafetyLevel(StrEnum):
    """CDM output levels, least to most dangerous."""

    SAFE = "safe"
    CAUTION = "caution"
    DANGER = "danger"

    @property
    def rank(self) -> int:
        return _LEVEL_RANK[self]


_LEVEL_RANK = {SafetyLevel.SAFE: 0, SafetyLevel.CAUTION: 1, SafetyLevel.DANGER: 2}


class RobotPlan(StrEnum):
    """P1 table V robot plans."""

    RP1 = "RP1"  # move away to the tool storage and pick a toolbox
    RP2 = "RP2"  # move to the operator and hand over the toolbox
    RP3 = "RP3"  # follow the operator and hold tools or parts


class CommandKind(StrEnum):
    """What a robot controller is told to do."""

    STOP = "stop"  # protective stop: no motion
    HOLD = "hold"  # stay where you are, no new motion
    MOVE = "move"  # drive the base to ``target``
    FOLLOW = "follow"  # keep the configured distance to the operator at ``target``


class Reason(StrEnum):
    """Why an instruction is what it is (``Instruction.basis.reason``)."""

    PLAN = "plan"  # a plan from fresh perception, at the speed the safety level allows
    NO_PLAN = "no_plan"  # perception fresh but no plan: production/communication unknown or old
    DANGER = "danger"  # the CDM says danger: protective stop
    STALE = "stale"  # no fresh prediction within stale_after: fail-safe stop
    NO_DATA = "no_data"  # the cell has never reported: fail-safe stop
    LATCHED = "latched"  # a danger stop held until acknowledged (cells with latched stops)
    NOT_OWNER = "not_owner"  # another engine decides this cell; this process only stops it
    #: the cell's edge sends separations but none is fresh: hold (Basis.separation_unknown)
    SEPARATION_UNKNOWN = "separation_unknown"
    #: an expected camera is fail or silent and none allowed to take over for it sees the
    #: cell: hold (Basis.camera_faults names it)
    CAMERA_FAULT = "camera_fault"
    #: no camera of the cell has a fresh state other than fail: stop (Basis.camera_faults)
    CAMERAS_FAILED = "cameras_failed"


class DecidedBy(StrEnum):
    """Which verdict set an instruction's level and speed (``Basis.decided_by``): the CDM
    table, the edge's separation monitor, or both alike (or each one of the two)."""

    CDM = "cdm"
    SEPARATION = "separation"
    BOTH = "both"


class SeparationUnknown(StrEnum):
    """Why a cell's separation is unknown although its edge sends separations."""

    MISSING = "missing"  # seen once, but no fresh prediction of the cell carries one
    STALE = "stale"  # the newest separation is older than stale_after


def labels_of(enum: type[StrEnum]) -> list[str]:
    """The wire labels of ``enum`` in model-output order."""
    return [m.value for m in enum]
