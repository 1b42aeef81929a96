"""The skeleton drawn onto the RGB frame, P2's safety-model input (P2 2.6.1; DESIGN.md 6).

P2 feeds its 3D-CNN three RGB frames "supplemented with the skeleton representation",
320 x 180. Where P2 is silent (``docs/preprocessing.md``): the frame is first resized to
320 x 180 (``INTER_AREA``), then the bones (``shared.skeleton.NTU_EDGES``) are drawn as
1 px anti-aliased green lines and the joints as red dots of radius 2, at sub-pixel positions.
Drawing after the resize keeps the lines visible at the model's resolution and costs a
thirtieth of drawing on 1920 x 1080. A joint is drawn when its tracking state is at least
``min_state`` (1: tracked or inferred) and its pixel finite; a bone when both ends are.
"""

from __future__ import annotations

from collections.abc import Sequence

import cv2
import numpy as np

from edge.errors import PreprocessError
from edge.model_contract import SAFETY_HEIGHT, SAFETY_WIDTH
from edge.preprocess.frames import stack_frames
from shared.skeleton import NTU_EDGES, NUM_JOINTS

__all__ = [
    "BONE_RGB",
    "JOINT_RGB",
    "Skeleton2D",
    "draw_skeletons",
    "safety_input",
]

BONE_RGB = (0, 255, 0)
JOINT_RGB = (255, 0, 0)

#: One body in the colour image: pixels (25, 2) and tracking states (25,).
Skeleton2D = tuple[np.ndarray, np.ndarray]

_SHIFT = 4  # cv2 drawing with 4 fractional bits: 1/16 px positions
_LIMIT = 1 << 20  # pixel coordinates are clipped to this before fixed point (int32 safe)
_EDGES = np.asarray(NTU_EDGES, dtype=np.intp)


def _fixed(points: np.ndarray) -> np.ndarray:
    return np.round(np.clip(points, -_LIMIT, _LIMIT) * (1 << _SHIFT)).astype(np.int32)


def draw_skeletons(
    image: np.ndarray,
    skeletons: Sequence[Skeleton2D],
    *,
    width: int = SAFETY_WIDTH,
    height: int = SAFETY_HEIGHT,
    min_state: int = 1,
    thickness: int = 1,
    radius: int = 2,
) -> np.ndarray:
    """Resize ``image`` (H, W, 3) uint8 RGB to ``width`` x ``height`` and draw the skeletons.

    Skeleton pixels are in ``image``'s coordinates. Returns a new (height, width, 3) uint8.
    ``thickness`` (bones) and ``radius`` (joints) are in output pixels; the defaults are the
    safety model's (the live view draws larger images with thicker lines).
    """
    img = np.asarray(image)
    if img.ndim != 3 or img.shape[2] != 3 or img.dtype != np.uint8 or 0 in img.shape:
        raise PreprocessError(
            f"draw: expected an (H, W, 3) uint8 image, got {img.dtype} {img.shape}"
        )
    h0, w0 = img.shape[:2]
    small = cv2.resize(img, (width, height), interpolation=cv2.INTER_AREA)
    sx, sy = width / w0, height / h0
    for pixels, tracked in skeletons:
        px = np.asarray(pixels, dtype=np.float64)
        state = np.asarray(tracked)
        if px.shape != (NUM_JOINTS, 2) or state.shape != (NUM_JOINTS,):
            raise PreprocessError(
                f"draw: expected pixels (25, 2) and states (25,), got {px.shape}, {state.shape}"
            )
        usable = (state >= min_state) & np.isfinite(px).all(axis=1)
        at = np.where(usable[:, None], px, 0.0)
        at = np.stack([(at[:, 0] + 0.5) * sx - 0.5, (at[:, 1] + 0.5) * sy - 0.5], axis=1)
        fixed = _fixed(at)
        for a, b in _EDGES[usable[_EDGES].all(axis=1)]:
            cv2.line(
                small, tuple(fixed[a]), tuple(fixed[b]), BONE_RGB, thickness, cv2.LINE_AA, _SHIFT
            )
        for j in np.flatnonzero(usable):
            cv2.circle(small, tuple(fixed[j]), radius << _SHIFT, JOINT_RGB, -1, cv2.LINE_AA, _SHIFT)
    return small


def safety_input(
    images: Sequence[np.ndarray],
    skeletons: Sequence[Sequence[Skeleton2D]],
    *,
    width: int = SAFETY_WIDTH,
    height: int = SAFETY_HEIGHT,
) -> np.ndarray:
    """P2's safety input from consecutive frames: uint8 ``[3, T, height, width]``.

    ``images[i]`` is resized and drawn with ``skeletons[i]`` (all bodies of that frame);
    the model normalises the pixels itself. ``T`` is ``len(images)`` (P2's model takes
    ``edge.model_contract.SAFETY_FRAMES`` = 3).
    """
    if len(images) != len(skeletons) or not images:
        raise PreprocessError(
            f"safety input: expected as many skeleton lists as images (> 0), got "
            f"{len(images)} images and {len(skeletons)} skeleton lists"
        )
    drawn = [
        draw_skeletons(img, sk, width=width, height=height)
        for img, sk in zip(images, skeletons, strict=True)
    ]
    return stack_frames(drawn)
