"""P1's robot planner: ID3 over (production action, communication action) -> RP1..RP3.

The built-in examples are P1 table V, with its row 3 "Bracket fixing (A3)" read as A2
(DESIGN.md section 8; A3 is a communication action). An admin may replace the examples
(``PUT /v1/planner/examples``); each replacement is retrained into a new tree version. A
path that ends in a value the examples never had at that node gives no plan (``hold``).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from cloud.decide import id3
from shared.vocab import Action, RobotPlan

__all__ = ["FEATURES", "TABLE_V", "Planner"]

PRODUCTION = "production_action"
COMMUNICATION = "communication_action"
#: The planner's features, in ID3's tie-break order.
FEATURES: tuple[str, ...] = (PRODUCTION, COMMUNICATION)

_A1, _A2, _A3, _A4, _A5 = (a.value for a in Action)

#: P1 table V (row 3 fixed: bracket fixing is A2).
TABLE_V: tuple[id3.Example, ...] = tuple(
    id3.Example({PRODUCTION: p, COMMUNICATION: c}, plan.value)
    for p, c, plan in (
        (_A1, _A4, RobotPlan.RP1),
        (_A1, _A3, RobotPlan.RP2),
        (_A2, _A3, RobotPlan.RP2),
        (_A2, _A4, RobotPlan.RP1),
        (_A5, _A3, RobotPlan.RP3),
        (_A5, _A4, RobotPlan.RP1),
    )
)


@dataclass(frozen=True)
class Planner:
    """A trained tree, the examples it came from, and its version (1 = table V)."""

    version: int
    examples: tuple[id3.Example, ...]
    tree: id3.Node

    @classmethod
    def trained(cls, version: int, examples: Iterable[id3.Example]) -> Planner:
        examples = tuple(examples)
        return cls(version, examples, id3.train(examples, FEATURES))

    def decide(self, features: Mapping[str, str]) -> tuple[RobotPlan | None, list[id3.Step]]:
        """The plan and the path to it; None when the path met a value (or a missing
        feature) that no example at that node had: the tree's default there would be a
        guess, and a guess is not a plan (the robot holds; DESIGN.md section 8)."""
        decision, path = id3.decide(self.tree, features)
        if not all(step.matched for step in path):
            return None, path
        return RobotPlan(decision), path

    def plan(self, production: Action, communication: Action) -> RobotPlan | None:
        return self.decide({PRODUCTION: production.value, COMMUNICATION: communication.value})[0]

    def examples_wire(self) -> list[dict[str, Any]]:
        return [{"features": dict(e.features), "decision": e.decision} for e in self.examples]

    @staticmethod
    def examples_from_wire(items: Sequence[Mapping[str, Any]]) -> list[id3.Example]:
        return [id3.Example(dict(i["features"]), str(i["decision"])) for i in items]
