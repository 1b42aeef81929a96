"""Every parameter count the docs state is the count of the network as built.

A count is stated as ``model/variant (N unit)`` (the benchmark tables) or
```` `model/variant`: N unit parameters ```` (prose), N with as many digits as the doc
gives: ``152,485`` exactly, ``20.54 M`` to 0.01 M, ``12.6 k`` to 0.1 k.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from edge.nets.registry import MODELS, net_spec

DOCS = sorted((Path(__file__).resolve().parents[2] / "docs").glob("*.md"))
_NAME = "(" + "|".join(sorted(MODELS)) + r")/(\w+)"
_NUMBER = r"([\d][\d,]*(?:\.\d+)?) ?([Mk])?"
_TABLE = re.compile(_NAME + r" \(" + _NUMBER + r"\)")
_PROSE = re.compile("`" + _NAME + "`: " + _NUMBER + r" parameters")
_SCALE = {None: 1, "k": 1e3, "M": 1e6}


def stated_counts(text: str) -> list[tuple[str, str, str, str | None]]:
    """(model, variant, number as written, unit) for every count the text states."""
    return [m.groups() for m in _TABLE.finditer(text)] + [m.groups() for m in _PROSE.finditer(text)]


def agrees(number: str, unit: str | None, actual: int) -> bool:
    if "," in number or (unit is None and "." not in number):
        return int(number.replace(",", "")) == actual
    decimals = len(number.split(".")[1]) if "." in number else 0
    return round(actual / _SCALE[unit], decimals) == float(number)


def _parameters(model: str, variant: str, cache: dict) -> int:
    if (model, variant) not in cache:
        network = net_spec(model, variant).build()
        cache[(model, variant)] = sum(p.numel() for p in network.parameters())
    return cache[(model, variant)]


_COUNTS: dict = {}


@pytest.mark.parametrize("doc", DOCS, ids=lambda p: p.name)
def test_every_stated_parameter_count_is_the_built_networks(doc: Path) -> None:
    wrong = []
    for model, variant, number, unit in stated_counts(doc.read_text()):
        actual = _parameters(model, variant, _COUNTS)
        if not agrees(number, unit, actual):
            wrong.append(f"{model}/{variant}: the doc says {number} {unit or ''}, it has {actual}")
    assert wrong == []


def test_the_docs_state_a_count_for_every_network() -> None:
    stated = {(m, v) for doc in DOCS for m, v, *_ in stated_counts(doc.read_text())}
    assert {("fusion", "full"), ("safety", "full"), ("contact", "full")} <= stated


def test_a_stale_count_is_found() -> None:
    assert stated_counts("`contact/full`: 148 k parameters; | safety/full (20.5 M) |") == [
        ("safety", "full", "20.5", "M"),
        ("contact", "full", "148", "k"),
    ]
    assert not agrees("148", "k", 152_485)
    assert agrees("152", "k", 152_485) and agrees("152,485", None, 152_485)
    assert agrees("20.54", "M", 20_544_965) and not agrees("20.55", "M", 20_544_965)
