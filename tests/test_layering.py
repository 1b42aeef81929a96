"""The layering of the packages (DESIGN.md section 2, docs/architecture.md): no module imports a
room above its own, and the edge's runtime and pre-processing load without torch.

Every ``import`` statement is read from the source (also those inside functions, which run
later but are imports all the same), so a lazy upward import is caught too.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("shared", "cloud", "edge", "hrc")

#: The ground floor of the edge: everything in edge/ may import these.
GROUND = {
    "edge.errors",
    "edge.settings",
    "edge.metrics",
    "edge.zenoh_config",
    "edge.images",
    "edge.processes",
    "edge.model_contract",
}
#: The cloud's ground floor (every cloud room may import it) and its top: the app factory and
#: the process start, which nothing in cloud/ imports.
CLOUD_GROUND = {
    "cloud.settings",
    "cloud.errors",
    "cloud.metrics",
    "cloud.clock",
    "cloud.cells",
    "cloud.auth",
    "cloud.tokens_file",
}
CLOUD_TOP = {"cloud.app", "cloud.serve"}
#: hrc's top: the CLI every command hangs on (``hrc.demo_twin`` is the demo's own room).
HRC_TOP = {"hrc.cli", "hrc.__main__"}
#: first-level modules that share a room, module -> room; any other first-level module or
#: package of edge/, cloud/ and hrc/ is a room of its own.
ROOM_OF = {
    **dict.fromkeys(GROUND, "edge.ground"),
    **dict.fromkeys(CLOUD_GROUND, "cloud.ground"),
    **dict.fromkeys(CLOUD_TOP, "cloud.top"),
    **dict.fromkeys(HRC_TOP, "hrc.top"),
    "hrc.demo_twin": "hrc.demo",
}
_BELOW_RUNTIME = {"shared", "edge", "edge.ground", "edge.sampler"}
_CLOUD_GROUND = {"shared", "cloud", "cloud.ground"}
_BELOW_API = _CLOUD_GROUND | {"cloud.decide", "cloud.store", "cloud.engine", "cloud.replicas"}
#: the composition layer runs both sides: every room of shared/, cloud/ and edge/
_BOTH_SIDES = {"shared", "cloud.*", "edge.*"}
#: room -> the rooms of ours it may import (its own room is always allowed).
ALLOWED: dict[str, set[str]] = {
    "shared": set(),
    "cloud": {"shared"},  # cloud/__init__.py
    # Settings, errors, metrics, clocks, cells, tokens: what every step of a prediction uses.
    "cloud.ground": {"shared", "cloud"},
    # The pure rules (CDM, ID3, planner, decision): no I/O, so never the store or the engine.
    "cloud.decide": _CLOUD_GROUND,
    # Persistence knows tables and rows, not the rules that fill them.
    "cloud.store": _CLOUD_GROUND,
    # The one decision thread per cell runs the rules and writes through the store.
    "cloud.engine": _CLOUD_GROUND | {"cloud.decide", "cloud.store"},
    # Forward and relay talk to the other replicas through the store's tables; the app wires
    # them to the engine and the hub by callbacks, so they never import either.
    "cloud.replicas": _CLOUD_GROUND | {"cloud.store"},
    # Routes, auth, admission, schemas and the hub stand on everything that decides.
    "cloud.api": _BELOW_API,
    # The dashboard reads what the API serves (its schemas, routes and hub) and the store.
    "cloud.dashboard": _BELOW_API | {"cloud.api"},
    # The app factory composes every room; serve starts it (nothing in cloud/ imports them).
    "cloud.top": _BELOW_API | {"cloud.api", "cloud.dashboard"},
    "edge": {"shared"},  # edge/__init__.py
    "edge.ground": {"shared", "edge"},
    "edge.sampler": {"shared", "edge", "edge.ground"},
    "edge.preprocess": _BELOW_RUNTIME,
    "edge.inference": _BELOW_RUNTIME,
    "edge.delivery": _BELOW_RUNTIME,
    # Separation monitoring: numpy geometry over skeletons and telemetry (no models).
    "edge.separation": _BELOW_RUNTIME,
    "edge.pipeline": _BELOW_RUNTIME | {"edge.preprocess", "edge.inference", "edge.separation"},
    "edge.service": _BELOW_RUNTIME
    | {
        "edge.preprocess",
        "edge.inference",
        "edge.pipeline",
        "edge.delivery",
        "edge.separation",
        "edge.incidents",
    },
    # Replay reads the twin's recording format (edge.twin.recording and .errors need only mcap).
    "edge.sources": _BELOW_RUNTIME | {"edge.preprocess", "edge.twin"},
    # The incident recorder writes the twin's recording format (edge.twin.recording: mcap).
    "edge.incidents": _BELOW_RUNTIME | {"edge.twin"},
    "edge.nets": _BELOW_RUNTIME,
    # The twin writes recordings of wire messages: the codecs and shared/ are all it needs;
    # it may compute the separation monitor's geometry as ground truth.
    "edge.twin": _BELOW_RUNTIME | {"edge.separation"},
    # Datasets build samples through the runtime's own functions (one path, no copies) and
    # read the twin's recording format (edge.twin.recording: mcap only, never mujoco).
    "edge.datasets": _BELOW_RUNTIME
    | {
        "edge.preprocess",
        "edge.inference",
        "edge.pipeline",
        "edge.sources",
        "edge.twin",
        "edge.separation",
    },
    # Evaluation (torch-free) runs exported models on datasets.
    "edge.evaluation": _BELOW_RUNTIME
    | {
        "edge.preprocess",
        "edge.inference",
        "edge.pipeline",
        "edge.sources",
        "edge.datasets",
        "edge.twin",
        "edge.separation",
    },
    # Training builds its inputs through the runtime's own functions (one path, no copies).
    "edge.train": _BELOW_RUNTIME
    | {
        "edge.preprocess",
        "edge.inference",
        "edge.pipeline",
        "edge.sources",
        "edge.nets",
        "edge.twin",
        "edge.datasets",
        "edge.evaluation",
        "edge.separation",
    },
    "hrc": {"shared"},  # hrc/__init__.py
    # Benchmarks start real processes and drive them with both sides' own pieces.
    "hrc.benchmarks": _BOTH_SIDES,
    # The fault suite starts real processes too, one fault each.
    "hrc.faults": _BOTH_SIDES,
    # The demo starts cloud, edge and sources; its twin ground truth uses the cloud's planner.
    "hrc.demo": _BOTH_SIDES,
    # The OPC UA server: the robot's two clients (shared/) and the edge's zenoh settings.
    "hrc.opcua": {"shared", "hrc", "edge", "edge.ground"},
    # Each command is thin: it calls the library, a benchmark, the fault suite or the demo.
    "hrc.commands": _BOTH_SIDES | {"hrc", "hrc.benchmarks", "hrc.faults", "hrc.demo", "hrc.opcua"},
    # The CLI registers every command (``python -m hrc`` is the CLI).
    "hrc.top": _BOTH_SIDES
    | {"hrc", "hrc.benchmarks", "hrc.faults", "hrc.demo", "hrc.commands", "hrc.opcua"},
}


def room(module: str) -> str | None:
    """The room of a module of ours (``None`` for a third-party module)."""
    parts = module.split(".")
    if parts[0] not in PACKAGES:
        return None
    if parts[0] == "shared" or len(parts) == 1:
        return parts[0]
    first = ".".join(parts[:2])
    return ROOM_OF.get(first, first)


def _allows(allowed: set[str], target: str) -> bool:
    """``target`` is in ``allowed``, or ``allowed`` names all of its package (``"edge.*"``)."""
    return target in allowed or f"{target.split('.')[0]}.*" in allowed


def imported_modules(path: Path, module: str) -> set[str]:
    """Every module ``path`` (the module ``module``) imports, relative imports resolved."""
    tree = ast.parse(path.read_text(), str(path))
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    out: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join([*anchor, base] if base else anchor)
            out.add(base)
            # ``from edge import images`` imports the module edge.images.
            out.update(f"{base}.{alias.name}" for alias in node.names)
    return out


def violations(root: Path) -> list[str]:
    """``module imports name (room -> room)``, once per module and room above it."""
    found = []
    for package in PACKAGES:
        for path in sorted((root / package).rglob("*.py")):
            rel = path.relative_to(root).with_suffix("")
            parts = rel.parts[:-1] if rel.name == "__init__" else rel.parts
            module = ".".join(parts)
            own = room(module)
            assert own is not None
            if own not in ALLOWED:
                found.append(f"{module}: room {own} is not in ALLOWED (say what it may import)")
                continue
            allowed = ALLOWED[own]
            seen: set[str] = set()
            for name in sorted(imported_modules(path, module)):
                target = room(name)
                if target is None or target == own or _allows(allowed, target) or target in seen:
                    continue
                seen.add(target)
                found.append(f"{module} imports {name} ({own} -> {target})")
    return found


def test_no_module_imports_a_room_above_its_own() -> None:
    assert violations(ROOT) == []


def test_the_check_finds_an_upward_import_even_inside_a_function(tmp_path: Path) -> None:
    for package in PACKAGES:
        (tmp_path / package).mkdir()
        (tmp_path / package / "__init__.py").write_text("")
    (tmp_path / "edge" / "preprocess").mkdir()
    (tmp_path / "edge" / "preprocess" / "__init__.py").write_text("")
    (tmp_path / "edge" / "preprocess" / "bad.py").write_text(
        "def f():\n    from edge.pipeline.predictor import Predictor\n"
    )
    (tmp_path / "edge" / "images.py").write_text("from .sources import errors\n")
    (tmp_path / "shared" / "leak.py").write_text("import edge.settings\n")
    (tmp_path / "cloud" / "decide").mkdir()
    (tmp_path / "cloud" / "decide" / "__init__.py").write_text("")
    (tmp_path / "cloud" / "decide" / "bad.py").write_text(
        "def f():\n    from cloud.engine.loop import Engine\n"
    )
    (tmp_path / "cloud" / "store.py").write_text("from cloud.api import hub\n")
    (tmp_path / "hrc" / "benchmarks").mkdir()
    (tmp_path / "hrc" / "benchmarks" / "__init__.py").write_text("")
    (tmp_path / "hrc" / "benchmarks" / "bad.py").write_text("from hrc.commands import bench\n")
    assert violations(tmp_path) == [
        "shared.leak imports edge.settings (shared -> edge.ground)",
        "cloud.decide.bad imports cloud.engine.loop (cloud.decide -> cloud.engine)",
        "cloud.store imports cloud.api (cloud.store -> cloud.api)",
        "edge.images imports edge.sources (edge.ground -> edge.sources)",
        "edge.preprocess.bad imports edge.pipeline.predictor (edge.preprocess -> edge.pipeline)",
        "hrc.benchmarks.bad imports hrc.commands (hrc.benchmarks -> hrc.commands)",
    ]


def test_a_new_first_level_module_of_the_cloud_needs_a_room(tmp_path: Path) -> None:
    for package in PACKAGES:
        (tmp_path / package).mkdir()
        (tmp_path / package / "__init__.py").write_text("")
    (tmp_path / "cloud" / "helpers.py").write_text("")
    assert violations(tmp_path) == [
        "cloud.helpers: room cloud.helpers is not in ALLOWED (say what it may import)"
    ]


def test_the_cloud_top_level_holds_only_the_ground_floor_the_store_and_the_app() -> None:
    """``find cloud -maxdepth 1 -name '*.py'``: every other module lives in its room's folder."""
    flat = {f"cloud.{path.stem}" for path in (ROOT / "cloud").glob("*.py")}
    assert flat == CLOUD_GROUND | CLOUD_TOP | {"cloud.__init__", "cloud.store"}


def test_no_module_of_the_cloud_is_a_benchmark() -> None:
    """The load generators are ``hrc bench`` targets in hrc/benchmarks/, outside the cloud image."""
    benchmarks = [
        str(path.relative_to(ROOT))
        for path in (ROOT / "cloud").rglob("*.py")
        if "bench" in str(path.relative_to(ROOT / "cloud"))
    ]
    assert benchmarks == []


RUNTIME_MODULES = [
    "edge.separation",
    "edge.sampler",
    "edge.images",
    "edge.preprocess.projection",
    "edge.preprocess.fitting",
    "edge.preprocess.crop",
    "edge.preprocess.skeleton",
    "edge.preprocess.draw",
    "edge.preprocess.clips",
    "shared.calibration",
]


def test_importing_the_preprocessing_does_not_import_torch() -> None:
    code = (
        "import importlib, sys\n"
        f"for m in {RUNTIME_MODULES!r}: importlib.import_module(m)\n"
        "bad = sorted(m for m in sys.modules if m.split('.')[0] in ('torch', 'onnx'))\n"
        "print(bad)\n"
        "sys.exit(1 if bad else 0)\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stdout + done.stderr


def test_shared_calibration_imports_nothing_of_edge_or_cv2() -> None:
    code = (
        "import sys, shared.calibration\n"
        "bad = sorted(m for m in sys.modules if m.split('.')[0] in ('edge', 'cv2', 'cloud'))\n"
        "print(bad)\n"
        "sys.exit(1 if bad else 0)\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stdout + done.stderr
