"""uint8 RGB frames -> the channels-first clip a model takes: uint8 ``[3, T, H, W]``.

The frames stay uint8 all the way into the model: the graph itself scales and normalises
them (``edge.model_contract``: pixel / 255, then the ImageNet mean/std), so the edge never
holds a float copy of an image and every feeder normalises identically.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from edge.errors import PreprocessError

__all__ = ["stack_frames"]


def stack_frames(frames: Sequence[np.ndarray] | np.ndarray) -> np.ndarray:
    """``T`` frames (H, W, 3) uint8 of one size -> uint8 ``[3, T, H, W]`` (contiguous)."""
    if len(frames) == 0:
        raise PreprocessError("stack frames: expected T > 0 frames, got none")
    try:
        stack = np.stack(list(frames)) if not isinstance(frames, np.ndarray) else frames
    except ValueError as exc:
        raise PreprocessError(f"stack frames: frames differ in shape: {exc}") from exc
    if stack.ndim != 4 or stack.shape[-1] != 3 or stack.dtype != np.uint8:
        raise PreprocessError(
            f"stack frames: expected T > 0 frames (H, W, 3) uint8, got {stack.dtype} "
            f"{list(stack.shape)}"
        )
    return np.ascontiguousarray(stack.transpose(3, 0, 1, 2))
