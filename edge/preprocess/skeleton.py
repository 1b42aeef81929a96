"""Skeleton normalisation for the fusion network's skeleton stream (DESIGN.md section 6).

NTU RGB+D practice (ST-GCN's data preparation): at most ``M = 2`` bodies, zero-padded;
coordinates centred on SpineMid of the first frame; the layout ``[3, T, 25, M]`` float32
(xyz, frames, joints, persons).

Choices where P1 and DESIGN.md are silent (``docs/preprocessing.md``):

- Which bodies when more than ``M`` are seen: by motion energy, as ST-GCN's NTU loader
  ranks bodies (there: the spread of the non-zero joints). Ours is
  ``presence * mean_j sum_xyz var_t(joint)`` over the frames a body is present in, so a
  briefly seen or static ghost body ranks below the person who works; ties by presence,
  then id. Slot 0 is the highest-ranked body.
- The origin is SpineMid of slot 0 in the first frame where it is present, subtracted from
  every present body of every frame; absent slots stay exactly zero (the padding the model
  was trained with).
- Untracked joints (Kinect state 0) keep the position the sensor gave (``untracked="keep"``),
  as the NTU training data does; ``"zero"`` zeroes them after centring instead.
- Axes: NTU is Kinect v2 camera space (x to the sensor's left, y up, z forward, metres).
  Joints from an OpenCV-axes camera (Azure Kinect: x right, y down) are turned into it by the
  180 degree rotation about z, so a model trained on NTU sees people upright.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Literal, Protocol

import numpy as np

from edge.errors import PreprocessError
from shared.skeleton import NUM_JOINTS, Joint

__all__ = [
    "MAX_BODIES",
    "BodyLike",
    "choose_bodies",
    "skeleton_tensor",
    "to_kinect_axes",
]

#: M, bodies per clip (P1 / ST-GCN on NTU).
MAX_BODIES = 2

_OPENCV_TO_KINECT = np.diag([-1.0, -1.0, 1.0]).astype(np.float32)


class BodyLike(Protocol):
    """What a body needs here; ``shared.wire.Body`` is one."""

    @property
    def id(self) -> str: ...

    @property
    def joints(self) -> np.ndarray: ...  # (25, 3) camera metres

    @property
    def tracked(self) -> np.ndarray: ...  # (25,) 0 / 1 / 2


def to_kinect_axes(
    joints: np.ndarray, camera_axes: Literal["opencv", "kinect_v2"] = "kinect_v2"
) -> np.ndarray:
    """Joints (..., 3) from ``camera_axes`` to Kinect v2 camera space (float32)."""
    j = np.asarray(joints, dtype=np.float32)
    if camera_axes == "kinect_v2":
        return j
    if camera_axes == "opencv":
        return j @ _OPENCV_TO_KINECT
    raise PreprocessError(f"camera_axes: expected 'opencv' or 'kinect_v2', got {camera_axes!r}")


def _check_body(body: BodyLike) -> None:
    if np.shape(body.joints) != (NUM_JOINTS, 3) or np.shape(body.tracked) != (NUM_JOINTS,):
        raise PreprocessError(
            f"body {body.id!r}: expected joints (25, 3) and tracked (25,), got "
            f"{np.shape(body.joints)} and {np.shape(body.tracked)}"
        )


def choose_bodies(frames: Sequence[Sequence[BodyLike]], max_bodies: int = MAX_BODIES) -> list[str]:
    """Ids of the (at most) ``max_bodies`` bodies to feed, best first (see module doc)."""
    if max_bodies < 1:
        raise PreprocessError(f"max_bodies: expected >= 1, got {max_bodies}")
    seen: dict[str, list[np.ndarray]] = {}
    for bodies in frames:
        for body in bodies:
            _check_body(body)
            seen.setdefault(body.id, []).append(np.asarray(body.joints, dtype=np.float64))
    if not seen:
        return []
    total = max(len(frames), 1)

    def rank(item: tuple[str, list[np.ndarray]]) -> tuple[float, float, str]:
        body_id, poses = item
        presence = len(poses) / total
        motion = float(np.var(np.stack(poses), axis=0).sum(axis=1).mean()) if len(poses) > 1 else 0
        return (-presence * motion, -presence, body_id)

    return [body_id for body_id, _ in sorted(seen.items(), key=rank)[:max_bodies]]


def skeleton_tensor(
    frames: Sequence[Sequence[BodyLike]],
    *,
    max_bodies: int = MAX_BODIES,
    bodies: Sequence[str] | None = None,
    camera_axes: Literal["opencv", "kinect_v2"] = "kinect_v2",
    untracked: Literal["keep", "zero"] = "keep",
) -> np.ndarray:
    """The skeleton input ``[3, len(frames), 25, max_bodies]`` float32 of a sampled clip.

    ``frames`` are the sampled frames in time order, each the bodies seen in it (a frame may
    repeat: the sampler repeats frames in warm-up). ``bodies`` fixes the slot order (ids);
    by default ``choose_bodies``. A clip with no body is all zeros.
    """
    if untracked not in ("keep", "zero"):
        raise PreprocessError(f"untracked: expected 'keep' or 'zero', got {untracked!r}")
    if max_bodies < 1:
        raise PreprocessError(f"max_bodies: expected >= 1, got {max_bodies}")
    ids = list(bodies) if bodies is not None else choose_bodies(frames, max_bodies)
    if len(ids) > max_bodies:
        raise PreprocessError(f"bodies: expected at most {max_bodies} ids, got {ids}")
    slot = {body_id: i for i, body_id in enumerate(ids)}
    t = len(frames)
    xyz = np.zeros((max_bodies, t, NUM_JOINTS, 3), dtype=np.float32)
    state = np.zeros((max_bodies, t, NUM_JOINTS), dtype=np.uint8)
    present = np.zeros((max_bodies, t), dtype=bool)
    for f, frame_bodies in enumerate(frames):
        for body in frame_bodies:
            _check_body(body)
            m = slot.get(body.id)
            if m is None or present[m, f]:
                continue  # not chosen, or a duplicate id in one frame (first one wins)
            xyz[m, f] = to_kinect_axes(body.joints, camera_axes)
            state[m, f] = body.tracked
            present[m, f] = True
    if present.any():
        first = np.flatnonzero(present[0])
        if first.size:
            origin = xyz[0, first[0], Joint.SPINE_MID].copy()
        else:  # slot 0 given explicitly but absent: centre on the first body present at all
            m, f = np.argwhere(present)[0]
            origin = xyz[m, f, Joint.SPINE_MID].copy()
        xyz[present] -= origin
        if untracked == "zero":
            xyz[state == 0] = 0.0
    return np.ascontiguousarray(xyz.transpose(3, 1, 2, 0))
