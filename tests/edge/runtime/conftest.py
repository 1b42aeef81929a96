"""Shared fixtures of the runtime tests: real exported networks and the openvino gate.

The networks are exported once per session in a child process (the runtime tests stay
torch-free in-process): the ``tiny`` variants in fp32 and int8, the ``edge`` variants in fp32.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

_EXPORT = """
import sys
from pathlib import Path
from edge.train.export import export_all
root = Path(sys.argv[1])
export_all(root / "tiny", {"fusion": "tiny", "safety": "tiny", "contact": "tiny"}, int8=True)
export_all(root / "edge", {"fusion": "edge", "safety": "edge", "contact": "edge"})
"""


@pytest.fixture(scope="session")
def exported_models(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """``{"tiny": dir, "edge": dir}``: model directories written by ``export_all``."""
    root = tmp_path_factory.mktemp("exported")
    result = subprocess.run(
        [sys.executable, "-c", _EXPORT, str(root)], capture_output=True, text=True, timeout=600
    )
    assert result.returncode == 0, result.stderr[-3000:]
    return {"tiny": root / "tiny", "edge": root / "edge"}


@pytest.fixture(scope="session")
def openvino_installed() -> None:
    """Skip when openvino cannot be imported, unless ``HRC_REQUIRE_OPENVINO`` is set (CI sets
    it, so there a missing openvino fails instead of skipping silently)."""
    try:
        import openvino  # noqa: F401
    except ImportError as exc:
        if os.environ.get("HRC_REQUIRE_OPENVINO"):
            pytest.fail(f"HRC_REQUIRE_OPENVINO is set, but openvino cannot be imported: {exc}")
        pytest.skip(f"openvino is not installed ({exc}); pip install -e '.[openvino]'")
