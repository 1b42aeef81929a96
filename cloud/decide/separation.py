"""Merging the edge's separation verdict with the CDM (DESIGN.md section 13; docs/cloud.md).

Pure rules, no I/O. A prediction may carry ``separation``: the edge's separation monitor for
the whole cell at that tick (computed from every camera, so one per cell counts, not one per
camera). The decision takes:

- **which separation**: the freshest (latest capture time) among the cell's fresh ones,
  fresh by the same rule as everything else (captured within ``stale_after``); a stale one
  is never used;
- **level** = the more severe of the CDM's level and the separation's;
- **speed cap** = the minimum of the CDM's speed (danger 0, caution ``caution_speed_scale``,
  safe 1) and the separation's ``speed_scale``. A separation is normalised first, toward
  stopping: ``danger`` has speed 0 whatever its ``speed_scale`` says, and ``speed_scale`` 0
  is ``danger`` whatever its level says (the monitor's own definition: danger at 0);
- **unknown** (the cell's edge sends separations, by configuration or seen once, and none is
  fresh) is not safe: the separation's verdict is taken as ``caution`` at speed 0, so the
  level is at least caution and the robot holds (it is not a protective stop: nothing was
  seen close, the distance is just not known); a cell that never sent one keeps the CDM
  alone;
- **decided_by**: ``separation`` when the separation is strictly more severe in level or
  lower in speed (and the CDM is not, in the other), ``cdm`` the other way round, ``both``
  when they agree (or each is the stricter in one of the two).
"""

from __future__ import annotations

from dataclasses import dataclass

from cloud.cells import Observed, SeparationSeen
from shared.messages import SeparationBasis
from shared.vocab import DecidedBy, SafetyLevel, SeparationUnknown

__all__ = [
    "UNKNOWN_LEVEL",
    "Merged",
    "cdm_speed",
    "freshest",
    "merge",
    "separation_basis",
    "separation_verdict",
    "unknown_reason",
]

#: The separation's verdict when it is expected but unknown: at least caution, and hold.
UNKNOWN_LEVEL = SafetyLevel.CAUTION


@dataclass(frozen=True)
class Merged:
    """The cell's level and speed cap after the merge, and which verdict set them."""

    level: SafetyLevel
    speed: float
    decided_by: DecidedBy | None  # None: no separation is expected, the CDM alone


def cdm_speed(level: SafetyLevel, caution_speed_scale: float) -> float:
    """The speed the CDM's level allows (DESIGN.md section 8)."""
    if level is SafetyLevel.DANGER:
        return 0.0
    return caution_speed_scale if level is SafetyLevel.CAUTION else 1.0


def separation_verdict(level: SafetyLevel, speed_scale: float) -> tuple[SafetyLevel, float]:
    """A separation's (level, speed), normalised toward stopping (see the module doc)."""
    if level is SafetyLevel.DANGER or speed_scale <= 0.0:
        return SafetyLevel.DANGER, 0.0
    return level, min(max(speed_scale, 0.0), 1.0)


def freshest(
    separations: dict[str, Observed[SeparationSeen]], now: float, stale_after: float
) -> Observed[SeparationSeen] | None:
    """The separation with the latest capture time among the fresh ones (ties: the more
    severe, then the camera id); None when none is fresh."""
    fresh = [o for o in separations.values() if now < o.at + stale_after]
    if not fresh:
        return None

    def key(o: Observed[SeparationSeen]) -> tuple[float, int, float, str]:
        s = o.value.separation
        level, speed = separation_verdict(s.level, s.speed_scale)
        return (o.at, level.rank, -speed, o.value.camera_id)

    return max(fresh, key=key)


def unknown_reason(
    separations: dict[str, Observed[SeparationSeen]], expected: bool
) -> SeparationUnknown | None:
    """Why no fresh separation is at hand, for a cell that expects one; None: not expected
    (a cell whose edge never sent one, and not configured to)."""
    if separations:
        return SeparationUnknown.STALE
    return SeparationUnknown.MISSING if expected else None


def merge(
    cdm_level: SafetyLevel,
    caution_speed_scale: float,
    separation: tuple[SafetyLevel, float] | None,
    unknown: bool = False,
) -> Merged:
    """The more severe level, the lower speed and who decided. ``separation``: the used
    separation's (level, speed_scale), or None; ``unknown``: one is expected but none is
    fresh (then ``separation`` is ignored)."""
    c_level, c_speed = cdm_level, cdm_speed(cdm_level, caution_speed_scale)
    if unknown:
        s_level, s_speed = UNKNOWN_LEVEL, 0.0
    elif separation is not None:
        s_level, s_speed = separation_verdict(*separation)
    else:
        return Merged(c_level, c_speed, None)
    level = c_level if c_level.rank >= s_level.rank else s_level
    speed = min(c_speed, s_speed)
    sep_stricter = s_level.rank > c_level.rank or s_speed < c_speed
    cdm_stricter = c_level.rank > s_level.rank or c_speed < s_speed
    if sep_stricter and not cdm_stricter:
        by = DecidedBy.SEPARATION
    elif cdm_stricter and not sep_stricter:
        by = DecidedBy.CDM
    else:
        by = DecidedBy.BOTH
    return Merged(level, speed, by)


def separation_basis(obs: Observed[SeparationSeen]) -> SeparationBasis:
    """The basis' record of the separation used."""
    s = obs.value.separation
    return SeparationBasis(
        **s.model_dump(),
        prediction_id=obs.prediction_id,
        camera_id=obs.value.camera_id,
        edge_id=obs.value.edge_id,
    )
