"""ID3 over categorical features (P1 IV.B.1): entropy, gain, splits, defaults, tie breaks."""

from __future__ import annotations

import math
import random

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cloud.decide import id3
from cloud.decide.id3 import Example, Leaf, Split
from cloud.errors import TrainingError


def test_entropy_is_p1s_formula_in_bits():
    assert id3.entropy([]) == 0.0
    assert id3.entropy(["a", "a", "a"]) == 0.0
    assert id3.entropy(["a", "b"]) == pytest.approx(1.0)
    assert id3.entropy(["a", "b", "c"]) == pytest.approx(math.log2(3))
    # 3/6, 2/6, 1/6: table V's decisions
    expected = -(0.5 * math.log2(0.5) + (1 / 3) * math.log2(1 / 3) + (1 / 6) * math.log2(1 / 6))
    assert id3.entropy(["x"] * 3 + ["y"] * 2 + ["z"]) == pytest.approx(expected)


def test_information_gain_of_a_perfect_and_a_useless_attribute():
    examples = [
        Example({"good": "1", "noise": "p"}, "yes"),
        Example({"good": "1", "noise": "q"}, "yes"),
        Example({"good": "0", "noise": "p"}, "no"),
        Example({"good": "0", "noise": "q"}, "no"),
    ]
    assert id3.information_gain(examples, "good") == pytest.approx(1.0)
    assert id3.information_gain(examples, "noise") == pytest.approx(0.0)
    tree = id3.train(examples)
    assert isinstance(tree, Split) and tree.attribute == "good"
    assert tree.branches == {"0": Leaf("no"), "1": Leaf("yes")}


def test_split_is_multi_way_over_every_value_seen():
    examples = [Example({"colour": c}, d) for c, d in [("r", "a"), ("g", "b"), ("b", "c")]]
    tree = id3.train(examples)
    assert isinstance(tree, Split)
    assert set(tree.branches) == {"r", "g", "b"}


def test_unseen_value_takes_the_majority_of_the_examples_at_that_node():
    examples = [
        Example({"f": "a"}, "x"),
        Example({"f": "b"}, "x"),
        Example({"f": "c"}, "y"),
    ]
    tree = id3.train(examples)
    decision, path = id3.decide(tree, {"f": "never-seen"})
    assert decision == "x"
    assert path == [id3.Step("f", "never-seen", matched=False)]
    decision, path = id3.decide(tree, {})  # a missing feature is unseen too
    assert decision == "x" and path[0].value is None


def test_majority_ties_go_to_the_decision_that_sorts_first():
    # identical features, contradictory decisions: a leaf with the tie broken by name
    tree = id3.train([Example({"f": "a"}, "zeta"), Example({"f": "a"}, "alpha")])
    assert tree == Leaf("alpha")


def test_gain_ties_go_to_the_first_attribute_in_order():
    examples = [Example({"p": "0", "q": "0"}, "n"), Example({"p": "1", "q": "1"}, "y")]
    assert id3.train(examples, ["p", "q"]).attribute == "p"
    assert id3.train(examples, ["q", "p"]).attribute == "q"
    assert id3.train(examples).attribute == "p"  # default order: sorted names


def test_xor_is_still_separated_although_no_single_attribute_has_gain():
    examples = [Example({"a": a, "b": b}, str(int(a != b))) for a in "01" for b in "01"]
    tree = id3.train(examples)
    for e in examples:
        assert id3.decide(tree, e.features)[0] == e.decision


def test_training_refuses_no_examples_and_missing_features():
    with pytest.raises(TrainingError, match="at least one"):
        id3.train([])
    with pytest.raises(TrainingError, match="lacks feature"):
        id3.train([Example({"a": "1"}, "x"), Example({"b": "1"}, "y")])


def test_tree_survives_the_wire_form():
    examples = [Example({"a": a, "b": b}, a + b) for a in "xyz" for b in "uv"]
    tree = id3.train(examples)
    assert id3.from_wire(id3.to_wire(tree)) == tree


FEATURE_VALUES = st.sampled_from(["v0", "v1", "v2", "v3"])
ROWS = st.dictionaries(
    keys=st.tuples(FEATURE_VALUES, FEATURE_VALUES, FEATURE_VALUES),
    values=st.sampled_from(["RP1", "RP2", "RP3", "D4"]),
    min_size=1,
    max_size=30,
)


@settings(max_examples=150, deadline=None)
@given(ROWS)
def test_a_tree_trained_on_consistent_examples_reproduces_every_one(rows):
    examples = [Example({"a": a, "b": b, "c": c}, d) for (a, b, c), d in rows.items()]
    tree = id3.train(examples)
    for e in examples:
        decision, path = id3.decide(tree, e.features)
        assert decision == e.decision
        assert all(step.matched for step in path)


@settings(max_examples=100, deadline=None)
@given(ROWS, st.randoms(use_true_random=False))
def test_training_does_not_depend_on_example_order(rows, rnd: random.Random):
    examples = [Example({"a": a, "b": b, "c": c}, d) for (a, b, c), d in rows.items()]
    shuffled = list(examples)
    rnd.shuffle(shuffled)
    assert id3.train(shuffled) == id3.train(examples)


@settings(max_examples=100, deadline=None)
@given(ROWS)
def test_every_split_default_is_a_majority_of_the_examples_below_it(rows):
    examples = [Example({"a": a, "b": b, "c": c}, d) for (a, b, c), d in rows.items()]

    def check(node, subset):
        if isinstance(node, Leaf):
            return
        counts = {d: sum(e.decision == d for e in subset) for d in {e.decision for e in subset}}
        assert counts[node.default] == max(counts.values())
        for value, child in node.branches.items():
            check(child, [e for e in subset if e.features[node.attribute] == value])

    check(id3.train(examples), examples)
