"""The real NTU clip, read once per session for the pre-processing tests."""

from __future__ import annotations

import numpy as np
import pytest

from edge.images import read_video_rgb
from edge.sources.ntu import NtuBody, read_ntu_skeleton
from edge.sources.recordings import recordings_dir
from shared.wire import Body

DATA = recordings_dir()
SKELETON = DATA / "ntu" / "S001C001P001R001A001.skeleton"
VIDEO = DATA / "ntu" / "S001C001P001R001A001_rgb.avi"


@pytest.fixture(scope="session")
def ntu_frames() -> list[list[NtuBody]]:
    return read_ntu_skeleton(SKELETON)


@pytest.fixture(scope="session")
def ntu_video() -> list[np.ndarray]:
    """All 103 frames of the clip as (1080, 1920, 3) uint8 RGB."""
    frames = list(read_video_rgb(VIDEO))
    if not frames:
        pytest.fail(f"could not read any frame of {VIDEO}")
    return frames


def as_wire_body(body: NtuBody) -> Body:
    """An NTU body as the edge receives it on the wire."""
    return Body(id=body.body_id, joints=body.joints, tracked=body.tracking, pixels=body.color_px)


@pytest.fixture(scope="session")
def ntu_wire_frames(ntu_frames: list[list[NtuBody]]) -> list[list[Body]]:
    return [[as_wire_body(b) for b in bodies] for bodies in ntu_frames]
