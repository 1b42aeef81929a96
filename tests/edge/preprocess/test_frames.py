"""Frames to the uint8 channels-first clip a model takes."""

from __future__ import annotations

import numpy as np
import pytest

from edge.errors import PreprocessError
from edge.preprocess.frames import stack_frames


def test_frames_become_channels_then_time_with_their_pixels_unchanged() -> None:
    frames = [np.full((2, 4, 3), v, dtype=np.uint8) for v in (0, 255)]
    frames[1][0, 0] = (255, 0, 51)
    x = stack_frames(frames)
    assert x.shape == (3, 2, 2, 4) and x.dtype == np.uint8 and x.flags.c_contiguous
    assert x[:, 0, 0, 0].tolist() == [0, 0, 0]
    assert x[:, 1, 0, 0].tolist() == [255, 0, 51]
    assert x[:, 1, 1, 1].tolist() == [255, 255, 255]


@pytest.mark.parametrize(
    ("frames", "message"),
    [
        ([np.zeros((2, 2, 3), np.float32)], "uint8"),
        ([np.zeros((2, 2, 3), np.uint8), np.zeros((3, 2, 3), np.uint8)], "differ"),
        ([np.zeros((2, 2), np.uint8)], r"\(H, W, 3\)"),
        ([], "T > 0"),
    ],
)
def test_bad_frames_are_refused_saying_what_was_expected(
    frames: list[np.ndarray], message: str
) -> None:
    with pytest.raises(PreprocessError, match=message):
        stack_frames(frames)
