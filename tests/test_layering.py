"""The pre-processing is edge runtime code: importing it must not load torch."""

from __future__ import annotations

import subprocess
import sys

MODULES = [
    "edge.sampler",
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
        f"for m in {MODULES!r}: importlib.import_module(m)\n"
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
