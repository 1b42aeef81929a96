"""The robot client for any robot Python (3.10-3.13, ROS 2 Humble to Rolling): what a robot
program imports keeps to Python 3.10 by vermin's and ruff's minimum-version rules (only one
interpreter is installed for CI), and the ``hrc-robot-client`` distribution (clients/python)
builds a wheel that asks for 3.10 and holds exactly those modules."""

from __future__ import annotations

import email.parser
import os
import re
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
BIN = Path(sys.executable).parent
#: What a robot program imports: the client, the guard and its key helpers, and the telemetry
#: encoder a controller or ROS 2 bridge publishes with (docs/telemetry.md).
ENTRY = "shared.robot_client, shared.guard, shared.keys, shared.wire"


def _tool(name: str) -> str:
    path = shutil.which(name, path=str(BIN)) or shutil.which(name)
    if path is None:
        pytest.fail(f"{name} is not installed (pip install -e '.[dev]')")
    return path


def _imported_modules() -> list[Path]:
    """Every ``shared`` module a fresh interpreter loads for ``import`` of ENTRY: the set the
    3.10 rules and the wheel cover, found by importing, not listed by hand."""
    code = (
        f"import sys, {ENTRY}\n"
        "print('\\n'.join(sorted(m.__file__ for n, m in sys.modules.items()"
        " if n.split('.')[0] == 'shared')))\n"
    )
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    done = subprocess.run(
        [sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=60
    )
    assert done.returncode == 0, done.stderr
    files = [Path(f) for f in done.stdout.split()]
    names = {f.name for f in files}
    assert {"robot_client.py", "guard.py", "keys.py", "wire.py"} <= names, names
    return files


def _vermin(*files: Path | str) -> subprocess.CompletedProcess[str]:
    # --eval-annotations: pydantic evaluates the models' annotations at run time.
    command = [_tool("vermin"), "-t=3.10-", "--no-tips", "--violations", "--eval-annotations"]
    return subprocess.run([*command, *map(str, files)], capture_output=True, text=True, timeout=120)


def test_the_robot_programs_modules_keep_to_python_3_10_by_vermin():
    done = _vermin(*_imported_modules())
    assert done.returncode == 0, done.stdout + done.stderr
    assert "Target versions not met" not in done.stdout


@pytest.mark.parametrize(
    ("source", "named"),
    [
        ("from datetime import UTC\n", "datetime.UTC"),
        ("from enum import StrEnum\n", "enum.StrEnum"),
        ("import typing\n\n\nclass A:\n    me: typing.Self\n", "typing.Self"),
        ("try:\n    pass\nexcept* ValueError:\n    pass\n", "except*"),
        ("import tomllib\n", "tomllib"),
        ("raise ExceptionGroup('x', [ValueError()])\n", "ExceptionGroup"),
    ],
)
def test_vermin_flags_what_python_3_10_lacks(tmp_path, source, named):
    # Proof the check above can fail: each construct is 3.11's.
    path = tmp_path / "new_in_311.py"
    path.write_text(source)
    done = _vermin(path)
    assert done.returncode == 1, done.stdout
    assert named in done.stdout and "3.11" in done.stdout


def test_the_robot_programs_modules_pass_ruff_for_python_3_10():
    files = [str(f) for f in _imported_modules()]
    done = subprocess.run(
        [_tool("ruff"), "check", "--target-version", "py310", "--no-cache", *files],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=REPO,
    )
    assert done.returncode == 0, done.stdout + done.stderr


def test_ruff_for_python_3_10_flags_a_3_11_parse(tmp_path):
    # ruff's parser knows the target's grammar: except* is a syntax error for 3.10.
    path = tmp_path / "star.py"
    path.write_text("try:\n    pass\nexcept* ValueError:\n    pass\n")
    done = subprocess.run(
        [_tool("ruff"), "check", "--target-version", "py310", "--no-cache", str(path)],
        capture_output=True,
        text=True,
        timeout=60,
        cwd=tmp_path,
    )
    assert done.returncode == 1 and "3.11" in done.stdout, done.stdout + done.stderr


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    """The hrc-robot-client wheel, built from a copy of the tree (the build writes its
    egg-info beside the sources: never into the checkout)."""
    root = tmp_path_factory.mktemp("tree")
    (root / "clients" / "python").mkdir(parents=True)
    shutil.copy(REPO / "clients" / "python" / "pyproject.toml", root / "clients" / "python")
    shutil.copytree(REPO / "shared", root / "shared", ignore=shutil.ignore_patterns("__pycache__"))
    out = root / "dist"
    command = [sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation"]
    done = subprocess.run(
        [*command, "--no-index", "-w", str(out), str(root / "clients" / "python")],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 0, done.stdout + done.stderr
    (built,) = out.glob("hrc_robot_client-*.whl")
    return built


def test_the_robot_client_wheel_asks_for_python_3_10_and_only_the_client_deps(wheel):
    with zipfile.ZipFile(wheel) as zf:
        (name,) = [n for n in zf.namelist() if n.endswith(".dist-info/METADATA")]
        metadata = email.parser.Parser().parsestr(zf.read(name).decode())
    assert metadata["Name"] == "hrc-robot-client"
    assert metadata["Requires-Python"] == ">=3.10"
    requires = metadata.get_all("Requires-Dist")
    plain = sorted(r.split("<")[0].split(">")[0].split(";")[0] for r in requires if ";" not in r)
    assert plain == ["httpx", "pydantic"]
    extras = {}
    for r in requires:
        if "; extra ==" in r:
            name, extra = r.split("; extra ==")
            extras.setdefault(extra.strip().strip('"'), set()).add(re.split("[<>=]", name)[0])
    assert extras == {
        "guard": {"eclipse-zenoh"},
        "telemetry": {"eclipse-zenoh", "numpy", "msgpack"},
    }


def test_the_robot_client_wheel_holds_exactly_the_modules_a_robot_program_imports(wheel):
    with zipfile.ZipFile(wheel) as zf:
        held = {n for n in zf.namelist() if n.startswith("shared/")}
    wanted = {f"shared/{f.name}" for f in _imported_modules()}
    assert held == wanted  # nothing missing, and no numpy-side module (wire, calibration)


@pytest.mark.skipif(
    not os.environ.get("HRC_TEST_PYTHON310"),
    reason="HRC_TEST_PYTHON310 names no Python 3.10 with pydantic and httpx",
)
def test_the_robot_client_and_guard_import_on_python_3_10():
    python = os.environ["HRC_TEST_PYTHON310"]
    code = f"import sys, {ENTRY}; print(sys.version_info[:2])"
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    done = subprocess.run([python, "-c", code], env=env, capture_output=True, text=True)
    assert done.returncode == 0 and done.stdout.strip() == "(3, 10)", done.stderr
