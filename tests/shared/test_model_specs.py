"""One table per concept: ``shared.model_specs`` is the only place that lists the three models
with data per model; no other module spells a ``{"fusion": ..., "safety": ...,
"contact": ...}`` table."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

from shared.messages import Prediction
from shared.model_specs import MODEL_NAMES, MODEL_SPECS, model_spec
from shared.vocab import ModelName, labels_of

ROOT = Path(__file__).resolve().parents[2]
PACKAGES = ("shared", "cloud", "edge", "hrc")
_NAMES = frozenset(name.value for name in ModelName)
#: Tables keyed by the three models that belong to one room, with the reason.
ALLOWED = {
    ("edge/train/trainer.py", "_BATCH"): "a training hyper-parameter (hrc train --batch)",
}


def test_the_table_covers_every_model_once_in_order() -> None:
    assert list(MODEL_SPECS) == list(ModelName)
    assert MODEL_NAMES == ("fusion", "safety", "contact")
    for name, spec in MODEL_SPECS.items():
        assert spec.name is name and model_spec(name.value) is spec
        assert spec.labels == labels_of(spec.vocabulary)
        assert spec.inputs and spec.architecture_version >= 1
        assert spec.field in Prediction.model_fields  # the field its label fills
    with pytest.raises(KeyError, match="unknown model 'daily'"):
        model_spec("daily")


def test_the_edge_reads_the_table() -> None:
    from edge.model_contract import ARCHITECTURE_VERSIONS
    from edge.nets.registry import MODELS

    for name, spec in MODEL_SPECS.items():
        assert ARCHITECTURE_VERSIONS[name.value] == spec.architecture_version
        assert MODELS[name.value].vocabulary is spec.vocabulary


def test_the_table_imports_no_numpy() -> None:
    code = "import sys, shared.model_specs; sys.exit('numpy' in sys.modules)"
    assert subprocess.run([sys.executable, "-c", code], check=False).returncode == 0


def _key(node: ast.expr | None) -> str | None:
    """A model name a dict key spells: ``"fusion"`` or ``ModelName.FUSION``."""
    if isinstance(node, ast.Constant) and isinstance(node.value, str):
        return node.value
    if (
        isinstance(node, ast.Attribute)
        and isinstance(node.value, ast.Name)
        and node.value.id == "ModelName"
    ):
        return node.attr.lower()
    return None


def _is_literal(node: ast.expr) -> bool:
    try:
        ast.literal_eval(node)
    except ValueError:
        return False
    return True


def model_tables(source: str) -> list[tuple[int, str]]:
    """(line, name) of each dict literal keyed by all three model names that is a table of
    data: at module or class level (whatever its values, except a dispatch to the module's
    own functions), or inside a function with literal values only (values computed from a
    function's inputs are per-call code, not a table)."""
    tree = ast.parse(source)
    functions = {n.name for n in tree.body if isinstance(n, ast.FunctionDef)}
    found: list[tuple[int, str]] = []

    def visit(node: ast.AST, in_function: bool, target: str) -> None:
        if isinstance(node, ast.Dict) and {_key(k) for k in node.keys} >= _NAMES:
            values = node.values
            dispatch = all(isinstance(v, ast.Name) and v.id in functions for v in values)
            if (not in_function and not dispatch) or all(map(_is_literal, values)):
                found.append((node.lineno, target))
        scopes = ast.FunctionDef | ast.AsyncFunctionDef | ast.Lambda
        inside = in_function or isinstance(node, scopes)
        if isinstance(node, ast.Assign | ast.AnnAssign):
            targets = node.targets if isinstance(node, ast.Assign) else [node.target]
            names = [t.id for t in targets if isinstance(t, ast.Name)]
            target = names[0] if names else target
        for child in ast.iter_child_nodes(node):
            visit(child, inside, target)

    visit(tree, False, "?")
    return found


def test_no_module_but_the_table_lists_data_per_model() -> None:
    found = []
    for package in PACKAGES:
        for path in sorted((ROOT / package).rglob("*.py")):
            rel = path.relative_to(ROOT).as_posix()
            if rel == "shared/model_specs.py":
                continue
            for line, target in model_tables(path.read_text()):
                if (rel, target) not in ALLOWED:
                    found.append(f"{rel}:{line} {target}")
    assert found == [], "use shared.model_specs.MODEL_SPECS (or say why in ALLOWED)"


def test_the_check_finds_tables_and_leaves_code_alone() -> None:
    flagged = """
BATCH = {"fusion": 8, "safety": 8, "contact": 64}
SHAPES = {ModelName.FUSION: Shape(1), ModelName.SAFETY: Shape(2), ModelName.CONTACT: Shape(3)}
def f():
    names = {"fusion": ("rgb",), "safety": ("frames",), "contact": ("window",), "daily": ()}
"""
    left = """
def _fusion(): ...
def _safety(): ...
def _contact(): ...
BUILDERS = {"fusion": _fusion, "safety": _safety, "contact": _contact}
TWO = {"fusion": 1, "safety": 2}
STREAMS = {"fusion": 0, "rgb": 0, "skeleton": 0}
def g(got):
    return {"fusion": got.a, "safety": got.b, "contact": got.c}
"""
    assert [t for _, t in model_tables(flagged)] == ["BATCH", "SHAPES", "names"]
    assert model_tables(left) == []
