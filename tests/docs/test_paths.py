"""Every path and module the docs name exists (docs/*.md and README.md).

Checked: repository paths (``edge/pipeline/predictor.py``, ``tests/edge/...``, ``deploy/``),
markdown links relative to the document, and dotted module names of ours
(``edge.pipeline.predictor.tick_fusion_input``: each package and module must exist, and a
name after the module must be defined in it). Paths under ``../shared/`` (the design and the
recordings beside the repository) are checked where that folder exists.
"""

from __future__ import annotations

import ast
import re
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
DOCS = [*sorted((ROOT / "docs").glob("*.md")), ROOT / "README.md"]
TOP = ("shared", "cloud", "edge", "hrc", "docker", "deploy", "tests", "docs", ".ci")

_PATH = re.compile(
    r"(?<![\w./-])(?:\.\./shared|" + "|".join(re.escape(t) for t in TOP) + r")/[\w./-]*"
)
_LINK = re.compile(r"\]\(([^)\s#]+)(?:#[^)]*)?\)")
_SUFFIXES = {
    "md",
    "py",
    "json",
    "onnx",
    "yml",
    "yaml",
    "toml",
    "txt",
    "log",
    "db",
    "npz",
    "skeleton",
    "token",
    "com",
}
_MODULE = re.compile(r"(?<![\w./-])(?:shared|cloud|edge|hrc)(?:\.[A-Za-z_]\w*)+")


def _path_problems(doc: Path, text: str) -> list[str]:
    problems = []
    for match in _PATH.findall(text):
        path = match.rstrip(".,:;")
        if any(c in path for c in "*{<") or _is_key(path):
            continue
        base = ROOT.parent if path.startswith("../") else ROOT
        if path.startswith("../") and not (ROOT.parent / "shared").is_dir():
            continue
        target = base / path.removeprefix("../")
        if not target.exists() and not _generated(path):
            problems.append(f"{doc.name}: path {path} does not exist")
    for link in _LINK.findall(text):
        if re.match(r"^[a-z]+:", link):
            continue
        if link.startswith("../") and not (ROOT.parent / "shared").is_dir():
            continue
        if not (doc.parent / link).exists():
            problems.append(f"{doc.name}: link {link} does not exist")
    return problems


def _generated(path: str) -> bool:
    """Paths the repository ignores on purpose are made at deploy time (``deploy/secrets/``,
    ``deploy/.env``): the docs may name them before they exist."""
    if path.startswith("../"):
        return False
    done = subprocess.run(
        ["git", "-C", str(ROOT), "check-ignore", "-q", "--no-index", path], check=False
    )
    return done.returncode == 0


def _is_key(path: str) -> bool:
    """``hrc/cell-1/robot/panda/joints`` is a zenoh key, ``edge/edge/full`` a list of variants:
    only ``hrc/`` paths to Python files or the commands are the package's."""
    if path.startswith("hrc/"):
        return not (path.endswith(".py") or path.startswith("hrc/commands"))
    return path.startswith("edge/edge/")


def _defines(source: str, name: str) -> bool:
    """Whether a module's top level defines or imports ``name`` (code, not its docstring)."""
    names: set[str] = set()
    for node in ast.parse(source).body:
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef):
            names.add(node.name)
        elif isinstance(node, ast.Assign | ast.AnnAssign):
            targets = node.targets if isinstance(node, ast.Assign) else [node.target]
            for target in targets:
                for leaf in ast.walk(target):
                    if isinstance(leaf, ast.Name):
                        names.add(leaf.id)
        elif isinstance(node, ast.Import | ast.ImportFrom):
            names.update((a.asname or a.name).split(".")[0] for a in node.names)
    return name in names


#: Dotted names that are not modules: the MCAP schema and metadata names of the twin's
#: recording format (docs/twin.md) and of the edge's incident files (docs/incidents.md).
_NOT_MODULES = {
    "hrc.twin",
    "hrc.twin.Label",
    "hrc.twin.contacts",
    "hrc.Guard",
    "hrc.Prediction",
    "hrc.Instruction",
    "hrc.incident",
}


def _module_problems(doc: Path, text: str) -> list[str]:
    problems = []
    for dotted in sorted(set(_MODULE.findall(text))):
        parts = dotted.rstrip(".").split(".")
        if parts[-1] in _SUFFIXES or dotted in _NOT_MODULES:  # a file name: cloud.md
            continue
        if parts[-1].endswith("_"):  # a family: shared.wire.encode_*
            continue
        here = ROOT / parts[0]
        for i, part in enumerate(parts[1:], start=1):
            if (here / part).is_dir():
                here = here / part
                continue
            if (here / f"{part}.py").is_file():
                here = here / f"{part}.py"
                rest = parts[i + 1 :]
                if rest and not _defines(here.read_text(), rest[0]):
                    problems.append(f"{doc.name}: module {dotted}: {rest[0]} is not in {here.name}")
                break
            init = here / "__init__.py"
            if not (init.is_file() and _defines(init.read_text(), part)):
                problems.append(f"{doc.name}: module {dotted} does not exist ({part})")
            break
    return problems


@pytest.mark.parametrize("doc", DOCS, ids=lambda p: p.name)
def test_every_path_and_module_a_doc_names_exists(doc: Path) -> None:
    text = doc.read_text()
    assert _path_problems(doc, text) + _module_problems(doc, text) == []


def test_a_stale_path_a_stale_module_and_a_missing_name_are_found() -> None:
    doc = ROOT / "docs" / "architecture.md"
    text = (
        "the old `edge/predictor.py`, [a link](nowhere.md), `edge.predictor.tick_fusion_input`, "
        "`edge.pipeline.predictor.no_such_function`; fine: `edge/pipeline/predictor.py`, "
        "`edge.pipeline.predictor.tick_fusion_input`, hrc/cell-1/robot/panda/joints, cloud.md"
    )
    assert _path_problems(doc, text) == [
        "architecture.md: path edge/predictor.py does not exist",
        "architecture.md: link nowhere.md does not exist",
    ]
    assert _module_problems(doc, text) == [
        "architecture.md: module edge.pipeline.predictor.no_such_function: no_such_function is "
        "not in predictor.py",
        "architecture.md: module edge.predictor.tick_fusion_input does not exist (predictor)",
    ]
