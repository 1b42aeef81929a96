"""From a cell's state to its instruction (DESIGN.md section 8; semantics in docs/cloud.md).

``derive`` is a pure function of (state, context, now): the engine calls it after new input
and at the next freshness deadline it returns, so a cell degrades to a stop on time even
when nobody asks. Every time is a capture time on the server's clock (``cloud.clock``).
"""

from __future__ import annotations

from dataclasses import dataclass
from datetime import UTC, datetime
from typing import TYPE_CHECKING, Any

from cloud.cells import CellConfig, CellState, Observed
from cloud.decide.cameras import Coverage, coverage
from cloud.decide.cdm import RuleTable
from cloud.decide.planner import Planner
from cloud.decide.separation import freshest, merge, separation_basis, unknown_reason
from shared.messages import (
    Basis,
    CameraState,
    Command,
    Instruction,
    ModelRef,
    Pose2D,
    RobotState,
)
from shared.vocab import (
    CommandKind,
    ContactType,
    ContactUnknown,
    ModelName,
    Reason,
    RobotPlan,
    SafetyLevel,
    SafetyState,
)

if TYPE_CHECKING:
    from typing_extensions import TypeIs

__all__ = [
    "STATE_TIE_ORDER",
    "Context",
    "Derived",
    "derive",
    "fuse_cameras",
    "issue",
    "no_data_instruction",
    "not_owner_instruction",
    "same_decision",
]

#: Among fresh camera states of equal CDM level, the one reported first in this order (closer
#: to the robot first). Only the basis shows the difference: the level is the same.
STATE_TIE_ORDER: tuple[SafetyState, ...] = (
    SafetyState.DANGEROUS_OBSERVATION,
    SafetyState.INTERACTION,
    SafetyState.OBSERVATION,
    SafetyState.PASSING,
    SafetyState.FAIL,
)
_TIE_RANK = {s: i for i, s in enumerate(STATE_TIE_ORDER)}
_MODEL_ORDER = {name: i for i, name in enumerate(ModelName)}
_STOP = Command.stop()
_HOLD = Command(kind=CommandKind.HOLD, target=None, speed_scale=0.0)


@dataclass(frozen=True, kw_only=True)
class Context:
    """Everything besides the state that a decision depends on (built by keyword: seven
    fields of which four are floats or bools, easy to swap by position)."""

    rules: RuleTable
    planner: Planner
    cell: CellConfig
    stale_after: float
    communication_ttl: float
    caution_speed_scale: float
    contact_threshold_caution: bool


@dataclass(frozen=True)
class Derived:
    """An instruction without seq and issued_at. ``valid_until`` is None for stops that rest
    on no fresh perception (then it is issued_at + stale_after)."""

    safety_level: SafetyLevel
    plan: RobotPlan | None
    command: Command
    basis: Basis
    valid_until: float | None
    next_change: float | None


def _fresh(obs: Observed[Any] | None, now: float, window: float) -> TypeIs[Observed[Any]]:
    return obs is not None and now < obs.at + window


def fuse_cameras(
    cameras: dict[str, Observed[SafetyState]],
    contact: ContactType | None,
    rules: RuleTable,
    now: float,
    stale_after: float,
    expected: tuple[str, ...] = (),
) -> tuple[SafetyState, Observed[SafetyState] | None, dict[str, CameraState]]:
    """The cell's safety state from its cameras: ``fail`` is ignored while another camera is
    fresh and not failing; otherwise the most dangerous fresh state (highest CDM level under
    ``contact``, None = unknown; ties by ``STATE_TIE_ORDER``); no fresh state is ``fail``.
    The report lists every camera seen and every ``expected`` one (silent: state null)."""
    fresh = {cam: o for cam, o in cameras.items() if now < o.at + stale_after}
    working = {cam: o for cam, o in fresh.items() if o.value is not SafetyState.FAIL}
    candidates = working or fresh
    chosen = None
    if candidates:
        chosen = max(
            candidates.values(),
            key=lambda o: (rules.level(o.value, contact).rank, -_TIE_RANK[o.value]),
        )
    report = {cam: CameraState(state=None, fresh=False) for cam in expected}
    report.update(
        {
            cam: CameraState(
                state=o.value, fresh=cam in fresh, prediction_id=o.prediction_id, model=o.model
            )
            for cam, o in cameras.items()
        }
    )
    return (chosen.value if chosen else SafetyState.FAIL), chosen, dict(sorted(report.items()))


def _contact(
    state: CellState, ctx: Context, now: float
) -> tuple[ContactType | None, ContactUnknown | None, Observed[Any] | None]:
    """(contact, why unknown, the observation used). Unknown when telemetry is expected
    (configured robots, or seen once) and the newest result is stale, missing or an
    unknown the edge reported; ``no_contact`` only when no telemetry is expected."""
    obs = state.contact
    if _fresh(obs, now, ctx.stale_after):
        if isinstance(obs.value, ContactUnknown):
            return None, obs.value, obs
        return obs.value, None, obs
    if ctx.cell.robots or state.telemetry_seen or obs is not None:
        return None, (ContactUnknown.STALE if obs is not None else ContactUnknown.MISSING), None
    return ContactType.NO_CONTACT, None, None


def derive(state: CellState, ctx: Context, now: float) -> Derived:
    """The cell's instruction content at ``now`` and when it must be derived again
    (the earliest future freshness deadline); the steps are listed in docs/cloud.md."""
    versions: dict[str, Any] = {
        "rules_version": ctx.rules.version,
        "tree_version": ctx.planner.version,
    }
    window = ctx.stale_after
    robots = {r: RobotState(fresh=False) for r in ctx.cell.robots}
    if state.last_at is None or now >= state.last_at + window:
        cams = fuse_cameras(state.cameras, None, ctx.rules, now, window, ctx.cell.cameras)[2]
        basis = Basis(reason=Reason.STALE, cameras=cams, robots=robots, **versions)
        return _latched(state, Derived(SafetyLevel.DANGER, None, _STOP, basis, None, None))

    used: list[Observed[Any]] = []
    deadlines = [state.last_at + window]

    contact, unknown, contact_obs = _contact(state, ctx, now)
    if contact_obs is not None:
        used.append(contact_obs)
        if contact is not None:
            robots = {
                r: RobotState(
                    fresh=True, prediction_id=contact_obs.prediction_id, model=contact_obs.model
                )
                for r in robots
            }
    threshold = None
    if _fresh(state.threshold, now, window):
        threshold = state.threshold.value
        used.append(state.threshold)

    safety, chosen, cameras = fuse_cameras(
        state.cameras, contact, ctx.rules, now, window, ctx.cell.cameras
    )
    if chosen is not None:
        used.append(chosen)
    level = ctx.rules.level(safety, contact)
    raised = False
    if (
        ctx.contact_threshold_caution
        and threshold is True
        and contact is ContactType.NO_CONTACT
        and level is SafetyLevel.SAFE
    ):
        level, raised = SafetyLevel.CAUTION, True

    # the edge's separation monitor (cloud/decide/separation.py): the more severe level,
    # the lower speed; expected but not fresh is unknown, and unknown holds
    separation = freshest(state.separations, now, window)
    separation_unknown = None
    if separation is None:
        expected = ctx.cell.separation or state.separation_seen
        separation_unknown = unknown_reason(state.separations, expected)
    else:
        used.append(separation)
    verdict = None
    if separation is not None:
        verdict = (separation.value.separation.level, separation.value.separation.speed_scale)
    merged = merge(level, ctx.caution_speed_scale, verdict, separation_unknown is not None)
    level = merged.level

    production = state.production.value if state.production else None
    communication = None
    if _fresh(state.communication, now, ctx.communication_ttl):
        communication = state.communication.value
        used.append(state.communication)
        deadlines.append(state.communication.at + ctx.communication_ttl)
    if state.production is not None:
        used.append(state.production)

    plan = None
    if production is not None and communication is not None:
        plan = ctx.planner.plan(production, communication)  # None: an unseen value, hold

    # cameras that fail or are silent: unseen parts hold, a blind cell stops
    cover = coverage(state.cameras, ctx.cell.cameras, ctx.cell.takeover, now, window)
    command, reason = _command(
        level, plan, state, ctx, now, used, merged.speed, separation_unknown is not None, cover
    )
    if reason is Reason.CAMERAS_FAILED:
        level = SafetyLevel.DANGER
    elif reason is Reason.CAMERA_FAULT and level is SafetyLevel.SAFE:
        level = SafetyLevel.CAUTION

    for obs in (
        state.contact,
        state.threshold,
        state.operator,
        *state.cameras.values(),
        *state.separations.values(),
    ):
        if _fresh(obs, now, window):
            deadlines.append(obs.at + window)
    basis = Basis(
        reason=reason,
        production_action=production,
        communication_action=communication,
        safety_state=safety,
        contact=contact,
        contact_unknown=unknown,
        contact_threshold=threshold,
        threshold_raised=raised,
        cameras=cameras,
        robots=robots,
        prediction_ids=sorted({o.prediction_id for o in used}),
        models=_models(used),
        unattributed=sorted({o.prediction_id for o in used if not o.attributed}),
        decided_by=merged.decided_by,
        separation=None if separation is None else separation_basis(separation),
        separation_unknown=separation_unknown,
        camera_faults=list(cover.faults),
        **versions,
    )
    future = [d for d in deadlines if d > now]
    derived = Derived(
        level, plan, command, basis, state.last_at + window, min(future) if future else None
    )
    return _latched(state, derived)


def _models(used: list[Observed[Any]]) -> list[ModelRef]:
    """The networks behind the values the decision used, each once, in a stable order
    (fusion, safety, contact, then by sha256; the basis is compared to tell a new decision
    from a repeat)."""
    refs = {
        (_MODEL_ORDER[o.model.name], o.model.sha256, o.model.version): o.model
        for o in used
        if o.model is not None
    }
    return [refs[k] for k in sorted(refs)]


def _latched(state: CellState, derived: Derived) -> Derived:
    """While the cell's danger stop is latched, a stop whatever perception says (the basis
    still shows it), until an acknowledgement clears the latch."""
    if state.latched_seq is None:
        return derived
    basis = derived.basis.model_copy(update={"reason": Reason.LATCHED})
    return Derived(
        SafetyLevel.DANGER, derived.plan, _STOP, basis, derived.valid_until, derived.next_change
    )


def _command(
    level: SafetyLevel,
    plan: RobotPlan | None,
    state: CellState,
    ctx: Context,
    now: float,
    used: list[Observed[Any]],
    speed: float,
    separation_unknown: bool = False,
    cover: Coverage | None = None,
) -> tuple[Command, Reason]:
    """(command, reason) for the level, plan and speed (the merge's: the CDM level's speed
    or the separation's, the lower); appends the operator position it follows to ``used``
    (the basis' prediction ids)."""
    if level is SafetyLevel.DANGER:
        return _STOP, Reason.DANGER
    if cover is not None and cover.blind:
        return _STOP, Reason.CAMERAS_FAILED
    if separation_unknown:
        return _HOLD, Reason.SEPARATION_UNKNOWN
    if cover is not None and cover.faults:
        return _HOLD, Reason.CAMERA_FAULT
    if plan is None:
        return _HOLD, Reason.NO_PLAN
    moves = {RobotPlan.RP1: ctx.cell.tool_storage, RobotPlan.RP2: ctx.cell.handover}
    if plan in moves:
        return Command(kind=CommandKind.MOVE, target=moves[plan], speed_scale=speed), Reason.PLAN
    if plan is not RobotPlan.RP3 or not _fresh(state.operator, now, ctx.stale_after):
        return _HOLD, Reason.NO_PLAN  # follow whom? no fresh operator position
    used.append(state.operator)
    x, y, _z = state.operator.value
    command = Command(
        kind=CommandKind.FOLLOW,
        target=Pose2D(x=x, y=y, theta=0.0),
        speed_scale=speed,
        follow_distance=ctx.cell.follow_distance,
    )
    return command, Reason.PLAN


def _utc(t: float) -> datetime:
    return datetime.fromtimestamp(t, UTC)


def issue(cell_id: str, seq: int, derived: Derived, now: float, stale_after: float) -> Instruction:
    """The instruction for ``derived``, issued at ``now`` with number ``seq``."""
    valid_until = derived.valid_until if derived.valid_until is not None else now + stale_after
    return Instruction(
        cell_id=cell_id,
        seq=seq,
        issued_at=_utc(now),
        valid_until=_utc(valid_until),
        safety_level=derived.safety_level,
        plan=derived.plan,
        command=derived.command,
        basis=derived.basis,
    )


#: Reasons of stops that rest on no fresh perception (their valid_until is not compared).
_RESTING = (Reason.STALE, Reason.NO_DATA, Reason.LATCHED)


def same_decision(current: Instruction | None, derived: Derived) -> bool:
    """Whether ``derived`` would repeat ``current`` (then seq stays and nothing is sent)."""
    if current is None:
        return False
    if derived.valid_until is not None and current.valid_until != _utc(derived.valid_until):
        return False
    if derived.valid_until is None and current.basis.reason not in _RESTING:
        return False
    return (
        current.safety_level is derived.safety_level
        and current.plan == derived.plan
        and current.command == derived.command
        and current.basis == derived.basis
    )


def _stop(cell_id: str, reason: Reason, now: float, stale_after: float) -> Instruction:
    return Instruction.stop(
        cell_id, seq=0, issued_at=_utc(now), valid_until=_utc(now + stale_after), reason=reason
    )


def no_data_instruction(cell_id: str, now: float, stale_after: float) -> Instruction:
    """What a read of a cell that never reported gets: a stop, seq 0."""
    return _stop(cell_id, Reason.NO_DATA, now, stale_after)


def not_owner_instruction(cell_id: str, now: float, stale_after: float) -> Instruction:
    """What a process that cannot own the cell (another engine holds its lease) answers for
    it: a stop, seq 0, reason ``not_owner``."""
    return _stop(cell_id, Reason.NOT_OWNER, now, stale_after)
