"""ID3 over categorical features (P1 IV.B.1): multi-way splits chosen by information gain.

P1 gives the entropy ``Ent(D) = -sum_k p_k log2 p_k`` over the decision classes; the gain of
an attribute a is ``Ent(D) - sum_v |D_v|/|D| Ent(D_v)`` over its values v. Nothing here
knows about robots: features and decisions are plain strings.

Choices the paper leaves open (docs/cloud.md):

- Every split node carries ``default``, the majority decision of the examples that reached
  it; a value the node has no branch for (or a missing feature) takes that default.
- Majority ties go to the decision that sorts first (``str`` order).
- Gain ties (equal to 12 decimals) go to the attribute that comes first in ``attributes``
  (by default the feature names sorted).
- A node splits while its examples disagree and some unused attribute still has two or more
  values among them, even when the best gain is 0 (so XOR-like examples are still
  separated); otherwise it is a leaf with the majority decision. A tree trained on
  consistent examples therefore reproduces every one of them.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from cloud.errors import TrainingError

__all__ = [
    "Example",
    "Leaf",
    "Node",
    "Split",
    "Step",
    "decide",
    "entropy",
    "from_wire",
    "information_gain",
    "to_wire",
    "train",
]


@dataclass(frozen=True)
class Example:
    features: Mapping[str, str]
    decision: str


@dataclass(frozen=True)
class Leaf:
    decision: str


@dataclass(frozen=True)
class Split:
    attribute: str
    branches: Mapping[str, Node]
    default: str


Node = Leaf | Split


@dataclass(frozen=True)
class Step:
    """One node on the way to a decision: the attribute asked, the value given, and whether
    a branch matched it (False: the node's default decided)."""

    attribute: str
    value: str | None
    matched: bool = field(default=True)


def entropy(decisions: Sequence[str]) -> float:
    """P1's Ent(D) in bits; 0 for an empty or pure set."""
    n = len(decisions)
    if n == 0:
        return 0.0
    return -sum((k / n) * math.log2(k / n) for k in Counter(decisions).values())


def information_gain(examples: Sequence[Example], attribute: str) -> float:
    groups: dict[str, list[str]] = {}
    for e in examples:
        groups.setdefault(e.features[attribute], []).append(e.decision)
    n = len(examples)
    rest = sum(len(g) / n * entropy(g) for g in groups.values())
    return entropy([e.decision for e in examples]) - rest


def _majority(decisions: Sequence[str]) -> str:
    counts = Counter(decisions)
    return min(counts, key=lambda d: (-counts[d], d))


def train(examples: Sequence[Example], attributes: Sequence[str] | None = None) -> Node:
    """Grow the tree. ``attributes`` fixes the tie-break order (default: sorted names).

    Raises ``TrainingError`` when there are no examples or an example lacks an attribute.
    """
    if not examples:
        raise TrainingError("ID3 needs at least one example, got none")
    if attributes is None:
        attributes = sorted({name for e in examples for name in e.features})
    for i, e in enumerate(examples):
        missing = [a for a in attributes if a not in e.features]
        if missing:
            raise TrainingError(
                f"example {i} lacks feature(s) {missing}; every example needs "
                f"all of {list(attributes)}"
            )
    return _grow(list(examples), list(attributes))


def _grow(examples: list[Example], attributes: list[str]) -> Node:
    decisions = [e.decision for e in examples]
    majority = _majority(decisions)
    if len(set(decisions)) == 1:
        return Leaf(majority)
    usable = [a for a in attributes if len({e.features[a] for e in examples}) > 1]
    if not usable:
        return Leaf(majority)  # identical features, different decisions: the majority
    best = max(usable, key=lambda a: (round(information_gain(examples, a), 12), -usable.index(a)))
    groups: dict[str, list[Example]] = {}
    for e in examples:
        groups.setdefault(e.features[best], []).append(e)
    remaining = [a for a in attributes if a != best]
    branches = {v: _grow(groups[v], remaining) for v in sorted(groups)}
    return Split(best, branches, majority)


def decide(node: Node, features: Mapping[str, str]) -> tuple[str, list[Step]]:
    """The decision for ``features`` and the path taken to it."""
    path: list[Step] = []
    while isinstance(node, Split):
        value = features.get(node.attribute)
        child = node.branches.get(value) if value is not None else None
        if child is None:
            path.append(Step(node.attribute, value, matched=False))
            return node.default, path
        path.append(Step(node.attribute, value))
        node = child
    return node.decision, path


def to_wire(node: Node) -> dict[str, Any]:
    """``{"decision": d}`` or ``{"attribute", "branches": {value: node}, "default"}``."""
    if isinstance(node, Leaf):
        return {"decision": node.decision}
    return {
        "attribute": node.attribute,
        "branches": {v: to_wire(c) for v, c in node.branches.items()},
        "default": node.default,
    }


def from_wire(data: Mapping[str, Any]) -> Node:
    if "decision" in data:
        return Leaf(str(data["decision"]))
    return Split(
        str(data["attribute"]),
        {str(v): from_wire(c) for v, c in data["branches"].items()},
        str(data["default"]),
    )
