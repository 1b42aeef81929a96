"""One model directory of tiny exports (fp32 + int8) shared by the export tests."""

from __future__ import annotations

from pathlib import Path

import pytest

from edge.train.export import ExportResult, export_all

TINY = {"fusion": "tiny", "safety": "tiny", "contact": "tiny"}


@pytest.fixture(scope="session")
def tiny_exports(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict[str, ExportResult]]:
    out = tmp_path_factory.mktemp("models")
    return out, export_all(out, TINY, int8=True)
