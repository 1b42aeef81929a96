"""A small synthetic recording in the twin's format and a model directory to shape its samples."""

from __future__ import annotations

from pathlib import Path

import pytest

from edge.datasets.synthetic import write_synthetic_dataset, write_synthetic_recording
from edge.inference.models import ModelSet
from tests.edge.support.onnx_models import write_model_dir

#: Long enough for several actions, contacts and ticks of both cameras.
SECONDS = 12.0


@pytest.fixture(scope="session")
def recording(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("recording") / "cell.mcap"
    return write_synthetic_recording(out, seed=3, duration_s=SECONDS, cameras=2)


@pytest.fixture(scope="session")
def models(tmp_path_factory: pytest.TempPathFactory) -> ModelSet:
    directory = write_model_dir(
        tmp_path_factory.mktemp("models") / "m",
        frames=4,
        skeleton_frames=12,
        contact_mean=[0.1 * (i % 5) for i in range(28)],
    )
    return ModelSet.load(directory)


@pytest.fixture(scope="session")
def dataset(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_synthetic_dataset(
        tmp_path_factory.mktemp("dataset"), [0, 1, 2, 3, 4, 5, 6], duration_s=6.0, cameras=1
    )
