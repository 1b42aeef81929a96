"""uint8 RGB frames -> the float32 channels-first clip a model takes: ``[3, T, H, W]``.

``x = (pixel * scale - mean) / std`` per channel (RGB order), as the model manifests state
(``scale`` 1/255, ``mean`` / ``std`` given by the caller from the manifest).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from edge.preprocess.errors import PreprocessError

__all__ = ["normalise_frames"]


def normalise_frames(
    frames: Sequence[np.ndarray] | np.ndarray,
    *,
    mean: Sequence[float],
    std: Sequence[float],
    scale: float = 1.0 / 255.0,
) -> np.ndarray:
    """``T`` frames (H, W, 3) uint8 of one size -> float32 ``[3, T, H, W]``."""
    m = np.asarray(mean, dtype=np.float32)
    s = np.asarray(std, dtype=np.float32)
    if m.shape != (3,) or s.shape != (3,) or not (np.isfinite(m).all() and (s > 0).all()):
        raise PreprocessError(
            f"normalise: expected 3 finite means and 3 positive stds, got {mean} and {std}"
        )
    if len(frames) == 0:
        raise PreprocessError("normalise: expected T > 0 frames, got none")
    try:
        stack = np.stack(list(frames)) if not isinstance(frames, np.ndarray) else frames
    except ValueError as exc:
        raise PreprocessError(f"normalise: frames differ in shape: {exc}") from exc
    if stack.ndim != 4 or stack.shape[-1] != 3 or stack.dtype != np.uint8 or len(stack) == 0:
        raise PreprocessError(
            f"normalise: expected T > 0 frames (H, W, 3) uint8, got {stack.dtype} "
            f"{list(stack.shape)}"
        )
    # One multiply-add per value: x * (scale / std) - mean / std, then channels first.
    out = stack.astype(np.float32) * (np.float32(scale) / s) - m / s
    return np.ascontiguousarray(out.transpose(3, 0, 1, 2))
