"""The OPC UA tests' processes live in a ``World`` (hrc.faults.harness), stopped after."""

from __future__ import annotations

import pytest

from hrc.faults.harness import World


@pytest.fixture
def world(tmp_path):
    w = World(tmp_path, models=tmp_path)  # no edge is started: models are never read
    try:
        yield w
    finally:
        w.close()
