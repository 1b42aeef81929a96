"""Azure Kinect adapter: a live device as one camera (optional dependency ``pyk4a``).

The mapping is the tested part: Azure Kinect Body Tracking's 32 joints (millimetres, depth
camera frame, OpenCV axes) become the wire's 25 NTU joints (metres) through
``shared.skeleton.AZURE_TO_NTU``; the SDK's joint confidence (NONE 0, LOW 1, MEDIUM 2,
HIGH 3) becomes the Kinect v2 tracking state (0 not tracked, 1 inferred, 2 tracked).

The device part needs hardware and is not exercised here. ``pyk4a`` is imported when a
device is opened, with a clear error if it is missing (``pip install -e '.[kinect]'``).
Released pyk4a has no body tracking; its body-tracking build exposes
``Capture.body_skeleton``, read here as ``(bodies, 32, >= 8)`` rows of position (mm, 3),
orientation (4), confidence level. Any other tracker can be passed as ``tracker``.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np

from edge.errors import SourceError
from edge.images import encode_rgb
from edge.sources.publish import Scheduled
from shared.calibration import Calibration
from shared.extras import require_extra
from shared.keys import camera_calibration_key, camera_frame_key
from shared.skeleton import AZURE_KINECT_JOINTS, AZURE_TO_NTU, NUM_JOINTS, Joint
from shared.wire import Body, Frame

__all__ = ["AZURE_INDEX_OF_NTU", "AzureBody", "AzureKinectSource", "azure_to_wire", "open_pyk4a"]

#: For NTU joint i (0-based), the index of its Azure Kinect joint.
AZURE_INDEX_OF_NTU: np.ndarray = np.array(
    [AZURE_KINECT_JOINTS.index(AZURE_TO_NTU[Joint(i)]) for i in range(NUM_JOINTS)], dtype=np.intp
)
#: k4abt_joint_confidence_level_t -> Kinect v2 tracking state.
_CONFIDENCE_TO_TRACKING = np.array([0, 1, 2, 2], dtype=np.uint8)
_AZURE_JOINTS = len(AZURE_KINECT_JOINTS)


@dataclass(frozen=True, eq=False)
class AzureBody:
    """One body as Azure Kinect Body Tracking gives it."""

    id: int
    positions_mm: np.ndarray  # (32, 3) depth camera frame, millimetres
    confidence: np.ndarray  # (32,) k4abt confidence level 0..3


def azure_to_wire(body: AzureBody, pixels32: np.ndarray | None = None) -> Body:
    """The wire body (25 NTU joints, metres) of an Azure Kinect body (32 joints, mm).

    ``pixels32`` (32, 2), the joints' colour-image pixels if the caller projected them,
    is mapped the same way. Raises ``SourceError`` for wrong shapes or unknown confidences.
    """
    positions = np.asarray(body.positions_mm, dtype=np.float64)
    confidence = np.asarray(body.confidence)
    if positions.shape != (_AZURE_JOINTS, 3) or confidence.shape != (_AZURE_JOINTS,):
        raise SourceError(
            f"azure body {body.id}: expected positions (32, 3) and confidence (32,), got "
            f"{positions.shape} and {confidence.shape}"
        )
    if not np.isin(confidence, (0, 1, 2, 3)).all():
        raise SourceError(f"azure body {body.id}: expected confidence levels 0..3")
    pixels = None
    if pixels32 is not None:
        pixels32 = np.asarray(pixels32, dtype=np.float32)
        if pixels32.shape != (_AZURE_JOINTS, 2):
            raise SourceError(
                f"azure body {body.id}: expected pixels (32, 2), got {pixels32.shape}"
            )
        pixels = pixels32[AZURE_INDEX_OF_NTU]
    return Body(
        id=str(body.id),
        joints=positions[AZURE_INDEX_OF_NTU] / 1000.0,
        tracked=_CONFIDENCE_TO_TRACKING[confidence[AZURE_INDEX_OF_NTU].astype(np.intp)],
        pixels=pixels,
    )


def _pyk4a_bodies(capture: Any) -> list[AzureBody]:
    skeleton = getattr(capture, "body_skeleton", None)
    if skeleton is None:
        raise SourceError(
            "this pyk4a build has no body tracking (Capture.body_skeleton); install pyk4a "
            "with body tracking or pass a tracker"
        )
    rows = np.asarray(skeleton)
    if rows.ndim != 3 or rows.shape[1:2] != (_AZURE_JOINTS,) or rows.shape[2] < 8:
        raise SourceError(f"Capture.body_skeleton: expected (bodies, 32, >= 8), got {rows.shape}")
    return [AzureBody(i, rows[i, :, 0:3], rows[i, :, 7].astype(np.int64)) for i in range(len(rows))]


def open_pyk4a(device_id: int = 0) -> Any:
    """Start an Azure Kinect with pyk4a (1080p colour, NFOV depth, 30 fps)."""
    pyk4a = require_extra(
        "pyk4a", "kinect", "the Azure Kinect source", hint="pyk4a needs the Azure Kinect SDK too"
    )
    config = pyk4a.Config(
        color_resolution=pyk4a.ColorResolution.RES_1080P,
        depth_mode=pyk4a.DepthMode.NFOV_UNBINNED,
        camera_fps=pyk4a.FPS.FPS_30,
        synchronized_images_only=True,
    )
    device = pyk4a.PyK4A(config=config, device_id=device_id)
    device_errors = (getattr(pyk4a, "K4AException", RuntimeError), OSError, RuntimeError)
    try:
        device.start()
    except device_errors as exc:
        raise SourceError(f"cannot start Azure Kinect {device_id}: {exc}") from exc
    return device


class AzureKinectSource:
    """A ``Source`` of live frames: colour JPEG plus mapped bodies, until stopped."""

    def __init__(
        self,
        device: Any,
        *,
        cell: str,
        camera: str,
        tracker: Callable[[Any], list[AzureBody]] = _pyk4a_bodies,
        calibration: Calibration | None = None,
        quality: int = 85,
    ) -> None:
        self.device = device
        self.tracker = tracker
        self.calibration = calibration
        self.quality = quality
        self.frame_key = camera_frame_key(cell, camera)
        self.calibration_key = camera_calibration_key(cell, camera)
        self.period = float("inf")  # live: one endless pass

    def keys(self) -> list[str]:
        keys = [self.frame_key]
        return [self.calibration_key, *keys] if self.calibration is not None else keys

    def schedule(self) -> Iterator[Scheduled]:
        """Frames as the device delivers them, ``at`` on the device clock (so pacing never waits
        longer than the device did, and latched calibrations are re-published)."""
        calibration_id = self.calibration.id if self.calibration is not None else None
        if self.calibration is not None:
            yield Scheduled(0.0, self.calibration_key, self.calibration)
        start = None
        while True:
            capture = self.device.get_capture()
            bgra = capture.color
            if bgra is None:
                continue
            # pyk4a timestamps are microseconds of the device clock.
            stamp = capture.color_timestamp_usec / 1e6
            start = stamp if start is None else start
            rgb = np.ascontiguousarray(bgra[:, :, 2::-1])
            bodies = tuple(azure_to_wire(b) for b in self.tracker(capture))
            frame = Frame(
                seq=0,
                t=stamp - start,
                rgb=encode_rgb(rgb, "jpeg", quality=self.quality),
                bodies=bodies,
                calibration_id=calibration_id,
            )
            yield Scheduled(frame.t, self.frame_key, frame)
