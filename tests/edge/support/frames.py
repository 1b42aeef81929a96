"""Test frames on the real wire format: a JPEG image, one tracked body with its pixels."""

from __future__ import annotations

import numpy as np

from edge.images import encode_rgb
from shared.calibration import Calibration, ImageSize, Intrinsics
from shared.wire import Body, Frame

WIDTH, HEIGHT = 320, 240
_IMAGE = encode_rgb(np.full((HEIGHT, WIDTH, 3), 90, np.uint8))


def calibration(offset=(1.0, 2.0, 3.0), cid: str = "cal-1") -> Calibration:
    """Pinhole, OpenCV axes, world = camera + ``offset`` (no rotation)."""
    world = (
        (1.0, 0.0, 0.0, offset[0]),
        (0.0, 1.0, 0.0, offset[1]),
        (0.0, 0.0, 1.0, offset[2]),
        (0.0, 0.0, 0.0, 1.0),
    )
    return Calibration(
        id=cid,
        model="pinhole",
        color_size=ImageSize(width=WIDTH, height=HEIGHT),
        color=Intrinsics(fx=300.0, fy=300.0, cx=WIDTH / 2, cy=HEIGHT / 2),
        world_from_camera=world,
    )


def body(seq: int, body_id: str = "b1") -> Body:
    rng = np.random.default_rng(seq)
    joints = rng.normal(0.0, 0.2, (25, 3)).astype(np.float32)
    joints[:, 2] += 2.5
    pixels = np.stack(
        [joints[:, 0] / joints[:, 2] * 300 + WIDTH / 2, joints[:, 1] / joints[:, 2] * 300 + 120],
        axis=1,
    ).astype(np.float32)
    return Body(id=body_id, joints=joints, tracked=np.full(25, 2, np.uint8), pixels=pixels)


def frame(seq: int, t: float, *, bodies: bool = True, calibration_id: str | None = None) -> Frame:
    return Frame(
        seq=seq,
        t=t,
        rgb=_IMAGE,
        bodies=(body(seq),) if bodies else (),
        calibration_id=calibration_id,
    )
