"""Fixtures shared by more than one test package."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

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
