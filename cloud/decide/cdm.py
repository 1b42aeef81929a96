"""P2's Central Decision Maker: (safety state, contact type) -> safety level (P2 fig. 3).

The paper's table, as DESIGN.md section 8 reads it (its second row "Intentional L5" is L6)::

                        passing  observation  interaction  dangerous_obs.  fail
    no_contact          safe     safe         safe         danger          caution
    intentional_link5   danger   caution      safe         danger          caution
    intentional_link6   danger   caution      safe         danger          caution
    incidental_link5    danger   danger       danger       danger          danger
    incidental_link6    danger   danger       danger       danger          danger

(P2's column "Danger Situation" is our ``dangerous_observation``.) A ``RuleTable`` is that
table or a replacement an admin PUT, with a version; every (contact, state) cell must be
filled with a known level, so a lookup can never miss, and no cell may be below its floor
(``FLOORS``, DESIGN.md section 8): incidental contact (a collision) is ``danger`` under every
state, the ``dangerous_observation`` column is ``danger`` and the ``fail`` column is the
paper's (``caution``, or ``danger`` where the paper says so). An admin may raise a floor,
never lower it.

Unknown contact (``contact=None``: the cell's telemetry is expected but missing, stale or
reported unknown) is not a row of the table, so no table can lower it: it is at least
``caution`` (the no_contact row or worse), and ``danger`` under ``interaction`` and
``dangerous_observation``, where the operator is at the robot and an unseen contact could be
a collision.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from enum import Enum
from typing import TypeVar

from shared.vocab import ContactType, SafetyLevel, SafetyState

__all__ = [
    "ALWAYS_DANGER",
    "FLOORS",
    "PAPER_RULES",
    "UNKNOWN_CONTACT_DANGER",
    "RuleTable",
    "floor_reason",
    "softened",
]

_S, _C, _D = SafetyLevel.SAFE, SafetyLevel.CAUTION, SafetyLevel.DANGER


def _row(
    passing: SafetyLevel,
    observation: SafetyLevel,
    interaction: SafetyLevel,
    dangerous: SafetyLevel,
    fail: SafetyLevel,
) -> dict[SafetyState, SafetyLevel]:
    return {
        SafetyState.PASSING: passing,
        SafetyState.OBSERVATION: observation,
        SafetyState.INTERACTION: interaction,
        SafetyState.DANGEROUS_OBSERVATION: dangerous,
        SafetyState.FAIL: fail,
    }


#: P2 fig. 3 with the L5/L6 fix; columns in the paper's order.
PAPER_RULES: dict[ContactType, dict[SafetyState, SafetyLevel]] = {
    ContactType.NO_CONTACT: _row(_S, _S, _S, _D, _C),
    ContactType.INTENTIONAL_LINK5: _row(_D, _C, _S, _D, _C),
    ContactType.INTENTIONAL_LINK6: _row(_D, _C, _S, _D, _C),
    ContactType.INCIDENTAL_LINK5: _row(_D, _D, _D, _D, _D),
    ContactType.INCIDENTAL_LINK6: _row(_D, _D, _D, _D, _D),
}


#: Contact types whose every cell must be danger (P2: an incidental contact is a collision).
ALWAYS_DANGER: tuple[ContactType, ...] = (
    ContactType.INCIDENTAL_LINK5,
    ContactType.INCIDENTAL_LINK6,
)


#: Safety states in which unknown contact is danger: the operator is at the robot.
UNKNOWN_CONTACT_DANGER: frozenset[SafetyState] = frozenset(
    {SafetyState.INTERACTION, SafetyState.DANGEROUS_OBSERVATION}
)


def _floors() -> dict[tuple[ContactType, SafetyState], SafetyLevel]:
    floors = {(c, s): SafetyLevel.DANGER for c in ALWAYS_DANGER for s in SafetyState}
    for c in ContactType:
        for s in (SafetyState.DANGEROUS_OBSERVATION, SafetyState.FAIL):
            floors.setdefault((c, s), PAPER_RULES[c][s])
    return floors


#: The lowest level a table may give a (contact, state) cell; cells not here may be any level.
FLOORS: dict[tuple[ContactType, SafetyState], SafetyLevel] = _floors()


def softened(
    rules: Mapping[ContactType, Mapping[SafetyState, SafetyLevel]],
) -> list[tuple[ContactType, SafetyState]]:
    """The cells below their floor (``FLOORS``; empty: the table is safe)."""
    return [
        (c, s)
        for (c, s), floor in FLOORS.items()
        if c in rules
        and isinstance(level := rules[c].get(s), SafetyLevel)
        and level.rank < floor.rank
    ]


@dataclass(frozen=True)
class RuleTable:
    """A complete CDM table and its version (1 = the paper's, +1 per replacement)."""

    version: int
    rules: Mapping[ContactType, Mapping[SafetyState, SafetyLevel]]

    def __post_init__(self) -> None:
        problems = _problems(self.rules)
        if problems:
            raise ValueError("CDM rules incomplete or invalid: " + "; ".join(problems))

    @classmethod
    def from_wire(cls, version: int, rules: Mapping[str, Mapping[str, str]]) -> RuleTable:
        """Parse labels (raises ValueError naming the unknown label or the missing cell)."""
        return cls(version, cls.parse_wire(rules))

    @staticmethod
    def parse_wire(
        rules: Mapping[str, Mapping[str, str]],
    ) -> dict[ContactType, dict[SafetyState, SafetyLevel]]:
        """The labels of a wire table as enums, not yet checked for completeness."""
        parsed: dict[ContactType, dict[SafetyState, SafetyLevel]] = {}
        for contact, row in rules.items():
            c = _label(ContactType, contact, "contact")
            parsed[c] = {
                _label(SafetyState, s, "safety state"): _label(SafetyLevel, lvl, "level")
                for s, lvl in row.items()
            }
        return parsed

    def level(self, safety: SafetyState, contact: ContactType | None) -> SafetyLevel:
        """The CDM level; ``contact=None`` is unknown contact (see the module docstring)."""
        if contact is not None:
            return self.rules[contact][safety]
        if safety in UNKNOWN_CONTACT_DANGER:
            return SafetyLevel.DANGER
        known = self.rules[ContactType.NO_CONTACT][safety]
        return known if known.rank >= SafetyLevel.CAUTION.rank else SafetyLevel.CAUTION

    @staticmethod
    def hardened(
        rules: Mapping[ContactType, Mapping[SafetyState, SafetyLevel]],
    ) -> dict[ContactType, dict[SafetyState, SafetyLevel]]:
        """``rules`` with every cell below its floor raised to it (for tables stored before
        the floors existed)."""
        fixed = {c: dict(row) for c, row in rules.items()}
        for c, s in softened(rules):
            fixed[c][s] = FLOORS[(c, s)]
        return fixed

    def to_wire(self) -> dict[str, dict[str, str]]:
        """Rows and columns in vocabulary order, labels as strings."""
        return {
            c.value: {s.value: self.rules[c][s].value for s in SafetyState} for c in ContactType
        }


def floor_reason(contact: ContactType, safety: SafetyState) -> str:
    """Why the cell may not be lower than its floor (for error messages)."""
    floor = FLOORS[(contact, safety)].value
    if contact in ALWAYS_DANGER:
        return f"incidental contact must be {floor}"
    return f"the {safety.value} column must be at least {floor} (its floor)"


_E = TypeVar("_E", bound=Enum)


def _label(enum: type[_E], value: str, what: str) -> _E:
    try:
        return enum(value)
    except ValueError:
        known = ", ".join(m.value for m in enum)
        raise ValueError(f"unknown {what} {value!r}; expected one of {known}") from None


def _problems(rules: Mapping[ContactType, Mapping[SafetyState, SafetyLevel]]) -> list[str]:
    problems = []
    for c in ContactType:
        row = rules.get(c)
        if row is None:
            problems.append(f"row {c.value} missing")
            continue
        for s in SafetyState:
            if not isinstance(row.get(s), SafetyLevel):
                problems.append(f"cell ({c.value}, {s.value}) missing or not a level")
    problems.extend(
        f"cell ({c.value}, {s.value}) is {rules[c][s].value}: {floor_reason(c, s)}"
        for c, s in softened(rules)
    )
    extra = [k for k in rules if not isinstance(k, ContactType)]
    if extra:
        problems.append(f"unknown rows {extra!r}")
    return problems
