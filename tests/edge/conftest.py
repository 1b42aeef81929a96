"""The openvino gate of the runtime tests (the exported networks: tests/conftest.py)."""

from __future__ import annotations

import os

import pytest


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
