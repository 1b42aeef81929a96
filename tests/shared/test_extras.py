"""The one guard for optional extras: ``require_extra`` and ``needs_extra`` import or name
the extra and its install command, and no other module writes that message itself."""

from __future__ import annotations

import ast
import sys
from pathlib import Path

import pytest

from shared.errors import HrcError, MissingExtraError
from shared.extras import install_command, needs_extra, require_extra

ROOT = Path(__file__).resolve().parents[2]


def test_an_installed_module_is_returned() -> None:
    assert require_extra("json", "train", "hrc train") is sys.modules["json"]


def test_a_missing_module_names_what_needs_it_the_extra_and_the_command(monkeypatch) -> None:
    monkeypatch.setitem(sys.modules, "torch", None)  # `import torch` now fails
    with pytest.raises(MissingExtraError) as info:
        require_extra("torch", "train", "hrc export")
    message = str(info.value)
    assert message.startswith("hrc export needs the train extra: pip install -e '.[train]' (")
    assert "torch" in message
    assert info.value.extra == "train"
    assert isinstance(info.value.__cause__, ImportError)
    assert isinstance(info.value, HrcError)  # the CLI prints it as one line


def test_a_hint_follows_the_command(monkeypatch) -> None:
    monkeypatch.setitem(sys.modules, "pyk4a", None)
    with pytest.raises(MissingExtraError, match=r"\); pyk4a needs the SDK$"):
        require_extra("pyk4a", "kinect", "the Azure Kinect source", hint="pyk4a needs the SDK")


def test_imports_of_our_modules_that_need_the_extra_are_guarded_by_the_context(
    monkeypatch,
) -> None:
    monkeypatch.setitem(sys.modules, "torch", None)
    expected = pytest.raises(MissingExtraError, match=r"hrc study needs the train extra: pip")
    with expected as info, needs_extra("train", "hrc study"):
        import torch  # noqa: F401  (as edge.train's modules do)
    assert isinstance(info.value.__cause__, ImportError)
    with needs_extra("train", "hrc study"):
        import json  # noqa: F401  (an import that works passes through)


def test_other_errors_inside_the_context_are_not_turned_into_missing_extras() -> None:
    with pytest.raises(ValueError, match="not an import"), needs_extra("train", "x"):
        raise ValueError("not an import")


def test_the_install_command_is_for_a_checkout() -> None:
    assert install_command("twin") == "pip install -e '.[twin]'"


def _strings(path: Path) -> list[str]:
    """Every string constant of ``path`` but the docstrings (f-string parts included)."""
    tree = ast.parse(path.read_text())
    docstrings = set()
    for node in ast.walk(tree):
        if isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)):
            body = node.body
            if body and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant):
                docstrings.add(id(body[0].value))
    return [
        node.value
        for node in ast.walk(tree)
        if isinstance(node, ast.Constant)
        and isinstance(node.value, str)
        and id(node) not in docstrings
    ]


def test_no_other_module_writes_an_install_message_itself() -> None:
    found = []
    for package in ("shared", "cloud", "edge", "hrc"):
        for path in sorted((ROOT / package).rglob("*.py")):
            if path == ROOT / "shared" / "extras.py":
                continue
            found += [
                f"{path.relative_to(ROOT)}: {text[:60]!r}"
                for text in _strings(path)
                if "pip install" in text or "needs the train extra" in text
            ]
    assert found == []
