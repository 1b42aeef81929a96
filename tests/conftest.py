"""Fixtures shared by more than one test package."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from tests.recordings import make

_EXPORT = """
import sys
from pathlib import Path
from edge.train.export import export_all
from shared.model_specs import MODEL_NAMES
variant, int8 = sys.argv[2], sys.argv[3] == "int8"
export_all(Path(sys.argv[1]), dict.fromkeys(MODEL_NAMES, variant), int8=int8)
"""


_PRECISIONS = {"tiny": "int8", "edge": "fp32"}


class ExportedModels:
    """Model repositories by variant (``models["tiny"]``: ``NAME/tiny/model.onnx`` ... and
    ``repository.json`` naming ``tiny`` the default of each), each written by ``export_all``
    (random weights; int8 beside fp32 only for ``tiny``, where it is cheap) the first time a
    test asks for it. The export runs in a child process so the runtime's tests keep torch
    out of the test process."""

    def __init__(self, root: Path) -> None:
        self._root = root
        self._dirs: dict[str, Path] = {}

    def __getitem__(self, variant: str) -> Path:
        if variant not in self._dirs:
            out = self._root / variant
            result = subprocess.run(
                [sys.executable, "-c", _EXPORT, str(out), variant, _PRECISIONS[variant]],
                capture_output=True,
                text=True,
                timeout=600,
            )
            assert result.returncode == 0, result.stderr[-3000:]
            self._dirs[variant] = out
        return self._dirs[variant]


@pytest.fixture(scope="session")
def exported_models(tmp_path_factory: pytest.TempPathFactory) -> ExportedModels:
    return ExportedModels(tmp_path_factory.mktemp("exported"))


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


# The twin's recordings (tests/recordings.py), made once per session when a test asks.


@pytest.fixture(scope="session")
def mixed_recording(tmp_path_factory):
    """6 s of the mixed scenario, two cameras at 160x90 with depth."""
    return make(
        tmp_path_factory,
        "mixed",
        seed=3,
        duration=6.0,
        cameras=2,
        scenario="mixed",
        width=160,
        height=90,
    )


@pytest.fixture(scope="session")
def safety_recording(tmp_path_factory):
    """P2's safety behaviours in turn, one small camera at 10 fps, no depth."""
    script = (
        "dangerous_observation",
        "observation",
        "passing",
        "interaction",
        "camera_fault",
        "occlusion",
        "leave",
    )
    return make(
        tmp_path_factory,
        "safety",
        seed=2,
        duration=44.0,
        cameras=1,
        fps=10.0,
        scenario="safety",
        width=96,
        height=54,
        depth=False,
        script=script,
    )


@pytest.fixture(scope="session")
def contact_recording(tmp_path_factory):
    """Contacts of all four classes (seed 5's first round), telemetry only."""
    return make(tmp_path_factory, "contact", seed=5, duration=32.0, cameras=0, scenario="contact")
