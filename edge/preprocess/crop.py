"""P1's person crop (III.B.2; DESIGN.md section 6).

From the person's 2D joints in the colour image: the bounding box ``(w_b, h_b)`` of the
usable joints, ``w_m = max(w_b, h_b / 2) + d_h`` with ``d_h`` the pixel distance
SpineBase -> SpineMid, and a window ``w_m`` wide and ``alpha * w_m`` high (``alpha = 2``)
centred on the box. Where the window leaves the image it is padded with zeros. The window
is resized to the model's input (112 x 224 for the fusion network: the same 1:2 shape).

Choices where P1 is silent (``docs/preprocessing.md``): joints count when their tracking
state is at least ``min_state`` (default 1: tracked or inferred) and their pixels are finite;
``d_h = 0`` when SpineBase or SpineMid is not usable; ``w_m`` is at least ``MIN_WINDOW``
pixels; the window is whole pixels, ``ceil(w_m) + 1`` wide and ``alpha`` times that high.

Only the part of the window inside the image is read and resized (``INTER_AREA`` when
shrinking), straight into a zeroed output: the cost does not depend on how far the window
leaves the image, and no padded copy of the frame is made.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from edge.errors import PreprocessError
from edge.model_contract import CROP_ALPHA
from shared.skeleton import NUM_JOINTS, Joint

__all__ = [
    "MIN_WINDOW",
    "CropTransform",
    "CropWindow",
    "crop_person",
    "crop_window",
    "fallback_window",
]

#: Narrowest window, pixels: one usable joint alone has a zero-size box.
MIN_WINDOW = 8


@dataclass(frozen=True)
class CropWindow:
    """A window in source-image pixels, ``[x0, x0 + width) x [y0, y0 + height)``.

    It may extend past the image on any side (that part is padded with zeros).
    """

    x0: int
    y0: int
    width: int
    height: int

    def contains(self, pixels: np.ndarray) -> np.ndarray:
        """Per pixel (..., 2): whether it lies inside the window (NaN: False)."""
        p = np.asarray(pixels, dtype=np.float64)
        with np.errstate(invalid="ignore"):
            return (
                (p[..., 0] >= self.x0)
                & (p[..., 0] <= self.x0 + self.width)
                & (p[..., 1] >= self.y0)
                & (p[..., 1] <= self.y0 + self.height)
            )


@dataclass(frozen=True)
class CropTransform:
    """How source-image pixels map into the resized crop (``out_width`` x ``out_height``)."""

    window: CropWindow
    out_width: int
    out_height: int

    @property
    def scale_x(self) -> float:
        return self.out_width / self.window.width

    @property
    def scale_y(self) -> float:
        return self.out_height / self.window.height

    def apply(self, pixels: np.ndarray) -> np.ndarray:
        """Source pixels (..., 2) -> crop pixels, with OpenCV's pixel-centre convention."""
        p = np.asarray(pixels, dtype=np.float64)
        x = (p[..., 0] - self.window.x0 + 0.5) * self.scale_x - 0.5
        y = (p[..., 1] - self.window.y0 + 0.5) * self.scale_y - 0.5
        return np.stack([x, y], axis=-1)


def _joint_arrays(pixels: np.ndarray, tracked: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    px = np.asarray(pixels, dtype=np.float64)
    state = np.asarray(tracked)
    if px.shape != (NUM_JOINTS, 2) or state.shape != (NUM_JOINTS,):
        raise PreprocessError(
            f"crop: expected pixels (25, 2) and tracking states (25,), got {px.shape} and "
            f"{state.shape}"
        )
    return px, state


def crop_window(
    pixels: np.ndarray,
    tracked: np.ndarray,
    *,
    alpha: float = CROP_ALPHA,
    min_state: int = 1,
) -> CropWindow:
    """P1's crop window for one body: ``pixels`` (25, 2) colour-image joints, ``tracked`` (25,).

    Raises ``PreprocessError`` when no joint is usable (state >= ``min_state``, finite).
    """
    if not (math.isfinite(alpha) and alpha > 0):
        raise PreprocessError(f"crop alpha: expected a positive number, got {alpha}")
    px, state = _joint_arrays(pixels, tracked)
    usable = (state >= min_state) & np.isfinite(px).all(axis=1)
    if not usable.any():
        raise PreprocessError(
            f"crop: no joint with tracking state >= {min_state} and finite pixels"
        )
    lo, hi = px[usable].min(axis=0), px[usable].max(axis=0)
    w_b, h_b = hi - lo
    base, mid = Joint.SPINE_BASE, Joint.SPINE_MID
    d_h = float(np.linalg.norm(px[base] - px[mid])) if usable[base] and usable[mid] else 0.0
    w_m = max(float(max(w_b, h_b / 2) + d_h), MIN_WINDOW)
    cx, cy = (lo + hi) / 2
    # Whole pixels: one more than ceil(w_m) so a window placed at a whole pixel still holds
    # the exact [c - w_m / 2, c + w_m / 2]; the height keeps alpha (exactly 2W for alpha = 2).
    w = math.ceil(w_m) + 1
    h = max(math.ceil(alpha * w_m) + 1, round(alpha * w))
    x0 = math.floor(cx - w / 2 + 0.5)
    y0 = math.floor(cy - h / 2 + 0.5)
    return CropWindow(x0=x0, y0=y0, width=w, height=h)


def fallback_window(width: int, height: int, *, alpha: float = CROP_ALPHA) -> CropWindow:
    """The window used when no body is seen: full image height, centred, ``height / alpha`` wide."""
    w = max(round(height / alpha), 1)
    return CropWindow(x0=(width - w) // 2, y0=0, width=w, height=height)


def crop_person(
    image: np.ndarray, window: CropWindow, *, width: int = 112, height: int = 224
) -> tuple[np.ndarray, CropTransform]:
    """Cut ``window`` out of ``image`` (H, W, C uint8), zero-padded, resized to width x height.

    Returns the crop (height, width, C) and the transform from image to crop pixels.
    """
    img = np.asarray(image)
    if img.ndim != 3 or img.dtype != np.uint8 or img.shape[0] < 1 or img.shape[1] < 1:
        raise PreprocessError(
            f"crop: expected an (H, W, C) uint8 image, got {img.dtype} {list(img.shape)}"
        )
    if width < 1 or height < 1:
        raise PreprocessError(f"crop: expected a positive output size, got {width}x{height}")
    if window.width < 1 or window.height < 1:
        raise PreprocessError(f"crop: expected a non-empty window, got {window}")
    transform = CropTransform(window, width, height)
    out = np.zeros((height, width, img.shape[2]), dtype=np.uint8)
    ix0, iy0 = max(window.x0, 0), max(window.y0, 0)
    ix1 = min(window.x0 + window.width, img.shape[1])
    iy1 = min(window.y0 + window.height, img.shape[0])
    if ix1 <= ix0 or iy1 <= iy0:
        return out, transform  # the window is wholly outside the image
    # Where the in-image part lands in the output, rounded to whole output pixels.
    dx0 = round((ix0 - window.x0) * transform.scale_x)
    dx1 = round((ix1 - window.x0) * transform.scale_x)
    dy0 = round((iy0 - window.y0) * transform.scale_y)
    dy1 = round((iy1 - window.y0) * transform.scale_y)
    if dx1 <= dx0 or dy1 <= dy0:
        return out, transform  # a sliver thinner than one output pixel
    src = img[iy0:iy1, ix0:ix1]
    shrink = (dx1 - dx0) < src.shape[1] or (dy1 - dy0) < src.shape[0]
    resized = cv2.resize(
        src,
        (dx1 - dx0, dy1 - dy0),
        interpolation=cv2.INTER_AREA if shrink else cv2.INTER_LINEAR,
    )
    out[dy0:dy1, dx0:dx1] = resized.reshape(dy1 - dy0, dx1 - dx0, img.shape[2])
    return out, transform
