"""NTU RGB+D replay: a ``.skeleton`` file and its ``_rgb.avi`` as one camera's frames.

Each skeleton frame becomes one wire ``Frame`` at the clip's 30 fps: the colour video frame
(JPEG, resized to ``size``, default 960x540, a quarter of the 1920x1080 original's pixels)
and the bodies with their 3D joints (Kinect v2 camera metres, unchanged) and colour pixels
from the file, scaled to the published image size. Without a video the image is black, of
the same size. When the video has fewer frames than the skeleton file, the replay stops at
the shorter of the two (NTU clips occasionally differ by a frame); more video frames than
skeleton frames are ignored.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import numpy as np

from edge.errors import SourceError
from edge.images import encode_rgb, read_video_rgb
from edge.sources.ntu import NtuBody, read_ntu_skeleton
from edge.sources.publish import Scheduled
from shared.calibration import Calibration
from shared.keys import camera_calibration_key, camera_frame_key
from shared.wire import Body, Frame, Image

__all__ = ["NTU_COLOR_SIZE", "NTU_FPS", "NtuReplay", "video_for"]

NTU_FPS = 30.0
#: The Kinect v2 colour image the ``.skeleton`` colour pixels refer to.
NTU_COLOR_SIZE = (1920, 1080)
DEFAULT_SIZE = (960, 540)


def video_for(skeleton: str | Path) -> Path | None:
    """The ``<name>_rgb.avi`` beside ``<name>.skeleton``, if it exists."""
    path = Path(skeleton)
    video = path.with_name(path.stem + "_rgb.avi")
    return video if video.is_file() else None


def wire_body(body: NtuBody, scale: tuple[float, float]) -> Body:
    """The wire body of an NTU body, colour pixels scaled from 1920x1080 to the image sent."""
    pixels = body.color_px * np.asarray(scale, dtype=np.float32)
    return Body(id=body.body_id, joints=body.joints, tracked=body.tracking, pixels=pixels)


class NtuReplay:
    """A ``Source`` (``edge.sources.publish``) replaying one NTU clip on one camera key."""

    def __init__(
        self,
        skeleton: str | Path,
        *,
        cell: str,
        camera: str,
        video: str | Path | None = None,
        size: tuple[int, int] | None = DEFAULT_SIZE,
        encoding: str = "jpeg",
        quality: int = 85,
        calibration: Calibration | None = None,
    ) -> None:
        self.frames = read_ntu_skeleton(skeleton)
        self.video = Path(video) if video is not None else None
        if self.video is not None and not self.video.is_file():
            raise SourceError(f"{self.video}: video not found")
        self.size = size or NTU_COLOR_SIZE
        if not all(1 <= s <= 8192 for s in self.size):
            raise SourceError(f"image size: expected 1..8192 per side, got {self.size}")
        self.encoding = encoding
        self.quality = quality
        self.calibration = calibration
        self.frame_key = camera_frame_key(cell, camera)
        self.calibration_key = camera_calibration_key(cell, camera)
        self.period = len(self.frames) / NTU_FPS
        self._scale = (self.size[0] / NTU_COLOR_SIZE[0], self.size[1] / NTU_COLOR_SIZE[1])

    def keys(self) -> list[str]:
        keys = [self.frame_key]
        return [self.calibration_key, *keys] if self.calibration is not None else keys

    def _images(self) -> Iterator[Image]:
        width, height = self.size
        if self.video is None:
            black = encode_rgb(np.zeros((height, width, 3), np.uint8), self.encoding)
            while True:
                yield black
        for rgb in read_video_rgb(self.video, (width, height)):
            yield encode_rgb(rgb, self.encoding, quality=self.quality)

    def schedule(self) -> Iterator[Scheduled]:
        """One pass of the clip: the calibration (if any) first, then a frame every 1/30 s."""
        calibration_id = None
        if self.calibration is not None:
            calibration_id = self.calibration.id
            yield Scheduled(0.0, self.calibration_key, self.calibration)
        for index, (bodies, image) in enumerate(zip(self.frames, self._images(), strict=False)):
            at = index / NTU_FPS
            frame = Frame(
                seq=0,
                t=at,
                rgb=image,
                bodies=tuple(wire_body(b, self._scale) for b in bodies),
                calibration_id=calibration_id,
            )
            yield Scheduled(at, self.frame_key, frame)
