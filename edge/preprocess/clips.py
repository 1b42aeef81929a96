"""Model inputs at a tick, from a camera's frame history and the sampler's indices.

``fusion_input``: P1's fusion network, ``rgb`` uint8 ``[3, N, H, W]`` (each sampled frame
cropped around the person and resized; the model normalises the pixels itself) and
``skeleton`` float32 ``[3, N_s, 25, M]`` (NTU normalisation). ``safety_clip``: P2's safety
model, uint8 ``[3, 3, 180, 320]``.

The histories are sequences indexed by the sampler (``edge.sampler.select_indices``); only
the indexed items are read, so a history may decode its images lazily in ``__getitem__``.
The RGB and skeleton histories are separate because the skeleton stream reaches further
back (``history_needed(50) = 300`` frames against ``history_needed(15) = 60``).

Choices (``docs/preprocessing.md``): the crop follows the skeleton's slot-0 body (the
person the body choice ranks first) and, in a frame where that body is absent, the body
with most usable joints; a frame with no usable body takes the window of the nearest
sampled frame that has one (the earlier on a tie), and a clip with none the centred
full-height ``fallback_window``. Colour pixels come from the body (``Body.pixels``, the
sensor's own mapping) or else from projecting its joints through the calibration; when the
image is not at the calibration's colour size the pixels are scaled to it.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from edge.errors import PreprocessError
from edge.model_contract import CROP_ALPHA, SAFETY_HEIGHT, SAFETY_WIDTH
from edge.preprocess.crop import CropWindow, crop_person, crop_window, fallback_window
from edge.preprocess.draw import Skeleton2D, safety_input
from edge.preprocess.frames import stack_frames
from edge.preprocess.projection import project_to_color
from edge.preprocess.skeleton import MAX_BODIES, choose_bodies, skeleton_tensor
from shared.calibration import Calibration
from shared.wire import Body

__all__ = ["FusionInput", "body_pixels", "fusion_input", "safety_clip", "skeletons_2d"]


@dataclass(frozen=True)
class FusionInput:
    """The fusion network's two inputs and how they were made (for logs and the basis)."""

    rgb: np.ndarray  # [3, N, H, W] uint8
    skeleton: np.ndarray  # [3, N_s, 25, M] float32
    body_ids: tuple[str, ...]  # skeleton slot order; slot 0 is the person the crop follows
    windows: tuple[CropWindow, ...]  # the crop window of each sampled RGB frame
    rgb_indices: tuple[int, ...] = ()  # the history frames each crop comes from
    skeleton_indices: tuple[int, ...] = ()  # the skeleton history entries of the clip


def body_pixels(
    body: Body, calibration: Calibration | None, image_size: tuple[int, int] | None = None
) -> np.ndarray | None:
    """A body's (25, 2) colour pixels for an image of ``image_size`` (width, height).

    ``body.pixels`` if the frame carried them, else the joints projected through
    ``calibration``; ``None`` when neither is available. Pixels are scaled from the
    calibration's colour size to ``image_size`` when both are known and differ.
    """
    if body.pixels is not None:
        px = np.asarray(body.pixels, dtype=np.float64)
    elif calibration is not None:
        px = project_to_color(body.joints, calibration)
    else:
        return None
    if calibration is not None and image_size is not None:
        cw, ch = calibration.color_size.width, calibration.color_size.height
        if (cw, ch) != tuple(image_size):
            px = (px + 0.5) * (image_size[0] / cw, image_size[1] / ch) - 0.5
    return px


def skeletons_2d(
    bodies: Sequence[Body], calibration: Calibration | None, image_size: tuple[int, int]
) -> list[Skeleton2D]:
    """Every body of a frame with known pixels, as (pixels, tracked) for drawing."""
    out = []
    for body in bodies:
        px = body_pixels(body, calibration, image_size)
        if px is not None:
            out.append((px, np.asarray(body.tracked)))
    return out


def _check_indices(name: str, indices: Sequence[int], length: int) -> None:
    if len(indices) == 0:
        raise PreprocessError(f"{name}: expected at least one index, got none")
    bad = [i for i in indices if not 0 <= i < length]
    if bad:
        raise PreprocessError(f"{name}: indices {bad[:5]} outside a history of {length} frames")


def _image(images: Sequence[np.ndarray], i: int) -> np.ndarray:
    img = np.asarray(images[i])
    if img.ndim != 3 or img.shape[2] != 3 or img.dtype != np.uint8:
        raise PreprocessError(
            f"history frame {i}: expected an (H, W, 3) uint8 RGB image, got {img.dtype} "
            f"{list(img.shape)}"
        )
    return img


def _window_for(
    bodies: Sequence[Body],
    primary: str | None,
    calibration: Calibration | None,
    image_size: tuple[int, int],
    alpha: float,
) -> CropWindow | None:
    candidates: list[tuple[int, int, CropWindow]] = []
    for order, body in enumerate(bodies):
        px = body_pixels(body, calibration, image_size)
        if px is None:
            continue
        try:
            window = crop_window(px, body.tracked, alpha=alpha)
        except PreprocessError:
            continue  # no usable joint in this body
        if body.id == primary:
            return window
        usable = int(((np.asarray(body.tracked) >= 1) & np.isfinite(px).all(axis=1)).sum())
        candidates.append((-usable, order, window))
    return min(candidates, key=lambda c: c[:2])[2] if candidates else None


def _fill_missing(windows: list[CropWindow | None]) -> list[CropWindow] | None:
    known = [k for k, w in enumerate(windows) if w is not None]
    if not known:
        return None
    out: list[CropWindow] = []
    for k, w in enumerate(windows):
        if w is None:
            w = windows[min(known, key=lambda j: (abs(j - k), j))]
        out.append(w)  # type: ignore[arg-type]  # windows[j] of a known j: never None
    return out


def fusion_input(
    images: Sequence[np.ndarray],
    image_bodies: Sequence[Sequence[Body]],
    skeleton_bodies: Sequence[Sequence[Body]],
    *,
    rgb_indices: Sequence[int],
    skeleton_indices: Sequence[int],
    width: int = 112,
    height: int = 224,
    calibration: Calibration | None = None,
    persons: int = MAX_BODIES,
    alpha: float = CROP_ALPHA,
) -> FusionInput:
    """Build the fusion network's inputs for one tick.

    ``images[i]`` (H, W, 3) uint8 RGB and ``image_bodies[i]`` are frame ``i`` of the RGB
    history; ``skeleton_bodies`` is the (longer) skeleton history; the index lists come from
    the sampler. ``width``/``height`` and ``persons`` are the model manifest's. ``rgb`` is
    uint8 (the model normalises it), ``skeleton`` float32. Raises ``PreprocessError`` for
    indices outside the histories or images of the wrong kind.
    """
    if len(images) != len(image_bodies):
        raise PreprocessError(
            f"RGB history: {len(images)} images but {len(image_bodies)} body lists"
        )
    _check_indices("rgb_indices", rgb_indices, len(images))
    _check_indices("skeleton_indices", skeleton_indices, len(skeleton_bodies))

    sk_frames = [skeleton_bodies[i] for i in skeleton_indices]
    ids = choose_bodies(sk_frames, persons)
    axes = calibration.camera_axes if calibration is not None else "kinect_v2"
    skeleton = skeleton_tensor(sk_frames, max_bodies=persons, bodies=ids, camera_axes=axes)
    primary = ids[0] if ids else None

    unique = list(dict.fromkeys(rgb_indices))  # warm-up repeats frames: crop each once
    frames = {i: _image(images, i) for i in unique}
    sizes = {i: (img.shape[1], img.shape[0]) for i, img in frames.items()}
    found = [_window_for(image_bodies[i], primary, calibration, sizes[i], alpha) for i in unique]
    windows = _fill_missing(found)
    if windows is None:
        windows = [fallback_window(*sizes[i], alpha=alpha) for i in unique]
    crops = {
        i: crop_person(frames[i], w, width=width, height=height)[0]
        for i, w in zip(unique, windows, strict=True)
    }
    by_index = dict(zip(unique, windows, strict=True))
    rgb = stack_frames([crops[i] for i in rgb_indices])
    return FusionInput(
        rgb=rgb,
        skeleton=skeleton,
        body_ids=tuple(ids),
        windows=tuple(by_index[i] for i in rgb_indices),
        rgb_indices=tuple(int(i) for i in rgb_indices),
        skeleton_indices=tuple(int(i) for i in skeleton_indices),
    )


def safety_clip(
    images: Sequence[np.ndarray],
    bodies: Sequence[Sequence[Body]],
    *,
    calibration: Calibration | None = None,
    width: int = SAFETY_WIDTH,
    height: int = SAFETY_HEIGHT,
) -> np.ndarray:
    """P2's safety input, uint8 ``[3, T, height, width]``, from ``T`` consecutive frames and
    bodies."""
    if len(images) != len(bodies):
        raise PreprocessError(f"safety clip: {len(images)} images but {len(bodies)} body lists")
    imgs = [_image(images, i) for i in range(len(images))]
    skeletons = [
        skeletons_2d(b, calibration, (img.shape[1], img.shape[0]))
        for img, b in zip(imgs, bodies, strict=True)
    ]
    return safety_input(imgs, skeletons, width=width, height=height)
