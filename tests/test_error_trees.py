"""One error tree per side: every error class of ``edge/``, ``cloud/`` and ``shared/`` is
defined in that side's ``errors.py`` (read from the source, so a module that is never
imported is checked too)."""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TREES = {"edge": "edge/errors.py", "cloud": "cloud/errors.py", "shared": "shared/errors.py"}
#: Defined elsewhere on purpose: the wire's error lives with its ``WireReason`` vocabulary
#: (``shared/errors.py`` stays standard-library only for the guard's robot programs); the
#: uplink's retry signal never leaves its module.
ELSEWHERE = {"shared/wire.py": {"WireError"}, "edge/delivery/uplink.py": {"_Retry"}}


def _error_classes(tree: ast.Module, known: set[str]) -> list[str]:
    """Classes of ``tree`` deriving from an exception: a builtin one or one of ``known``."""
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.ClassDef):
            bases = {
                b.id if isinstance(b, ast.Name) else getattr(b, "attr", "") for b in node.bases
            }
            if bases & known or any(b.endswith(("Error", "Exception")) for b in bases):
                out.append(node.name)
    return out


def _defined_in(path: Path) -> set[str]:
    return {n.name for n in ast.parse(path.read_text()).body if isinstance(n, ast.ClassDef)}


def test_every_error_class_is_defined_in_its_sides_errors_module() -> None:
    known = set().union(*(_defined_in(ROOT / p) for p in TREES.values())) | {"Exception"}
    stray = []
    for package, errors in TREES.items():
        for path in sorted((ROOT / package).rglob("*.py")):
            rel = path.relative_to(ROOT).as_posix()
            if rel == errors:
                continue
            found = set(_error_classes(ast.parse(path.read_text()), known))
            stray += [f"{rel}: {name}" for name in sorted(found - ELSEWHERE.get(rel, set()))]
    assert stray == []


def test_every_error_of_the_tree_is_named_in_its_modules_docstring() -> None:
    for errors in TREES.values():
        module = ast.parse((ROOT / errors).read_text())
        doc = ast.get_docstring(module) or ""
        missing = [name for name in _defined_in(ROOT / errors) if name not in doc]
        assert missing == [], f"{errors}: {missing} not in the docstring's tree"


def test_the_edge_tree_roots_at_edge_error_and_the_cloud_tree_at_cloud_error() -> None:
    import cloud.errors
    import edge.errors
    import shared.errors

    for module, root in (
        (edge.errors, edge.errors.EdgeError),
        (cloud.errors, cloud.errors.CloudError),
    ):
        for name in module.__all__:
            assert issubclass(getattr(module, name), root), name
    for name in shared.errors.__all__:
        assert issubclass(getattr(shared.errors, name), shared.errors.HrcError), name


def test_the_check_finds_an_error_class_outside_the_tree(tmp_path: Path) -> None:
    tree = ast.parse("class Oops(EdgeError):\n    pass\nclass Fine:\n    pass\n")
    assert _error_classes(tree, {"EdgeError"}) == ["Oops"]
