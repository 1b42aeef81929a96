"""The edge runtime never imports torch (DESIGN.md section 2): checked in a fresh interpreter."""

from __future__ import annotations

import subprocess
import sys

MODULES = [
    "edge.service.runtime",
    "edge.pipeline.predictor",
    "edge.pipeline.ingest",
    "edge.inference.models",
    "edge.pipeline.contact",
    "edge.delivery.uplink",
    "edge.delivery.spool",
    "edge.service.health",
    "hrc.demo",
    "hrc.benchmarks.edge",
    "hrc.benchmarks.live",
    "hrc.benchmarks.preprocess",
    "hrc.benchmarks.twin",
    "hrc.benchmarks.models",
    "hrc.benchmarks.profile",
    "hrc.commands.edge",
    "hrc.commands.demo",
]


def test_the_runtime_modules_load_without_torch():
    code = (
        "import importlib, sys\n"
        f"for name in {MODULES!r}: importlib.import_module(name)\n"
        "bad = sorted(m for m in sys.modules if m == 'torch' or m.startswith('torch.'))\n"
        "print(bad[:3]); sys.exit(1 if bad else 0)\n"
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert result.returncode == 0, result.stdout + result.stderr
