"""Kinect v2 CSV replay (skeleton only), e.g. LabanotationSuite's ``Ges01_wavehand.csv``.

Each row: a timestamp in 100 ns ticks (the Kinect SDK's ``RelativeTime``), then 25 joints in
NTU order as ``x, y, z`` (camera metres) and a tracking state (0/1/2): 101 values (a
trailing comma, as the recorder writes, is accepted). Rows are
published at their recorded times (about 30 Hz), relative to the first row.

The recording has no colour video, but ``rgb`` is required on the wire: every frame carries
the same black PNG of ``size`` (default 960x540, a few hundred bytes). The bodies have no
``pixels``; instead the source publishes a nominal ``kinect_v2_ppd`` calibration (P2 eq.
(7)-(8)) sized to that image, so the edge maps joints to image pixels the way P2 does:
depth intrinsics from the Kinect v2 depth camera's 512x424 pixels and 70.6 x 60 degree field
of view (P2 section 2.2), P2's 7 x 7 and 22 x 20 pixels per degree (the colour figure scaled
to the published image), image centres as centres. It is nominal, not this sensor's own
calibration: pass ``calibration=`` to publish a measured one instead.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from edge.errors import SourceError
from edge.images import encode_rgb
from edge.sources.publish import Scheduled
from shared.calibration import P2_COLOR_PPD, P2_DEPTH_PPD, Calibration
from shared.keys import camera_calibration_key, camera_frame_key
from shared.skeleton import NUM_JOINTS
from shared.wire import Body, Frame

__all__ = ["KinectCsvReplay", "nominal_kinect_v2_calibration", "read_kinect_csv"]

_TICKS_PER_SECOND = 10_000_000
_FIELDS = 1 + NUM_JOINTS * 4
DEFAULT_SIZE = (960, 540)
#: P2 section 2.2: the Kinect v2 depth image and its field of view.
_DEPTH_SIZE = (512, 424)
_DEPTH_FOV_DEG = (70.6, 60.0)


def read_kinect_csv(path: str | Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(t, joints, tracked)``: seconds from the first row [n], metres [n, 25, 3], states [n, 25].

    Raises ``SourceError`` naming the row for a wrong field count, a non-number, a non-finite
    coordinate, a state outside 0..2 or timestamps that do not increase.
    """
    path = Path(path)
    try:
        with path.open(newline="") as handle:
            rows = [(i + 1, row) for i, row in enumerate(csv.reader(handle)) if row]
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        raise SourceError(f"{path}: cannot read the Kinect CSV: {exc}") from exc
    if not rows:
        raise SourceError(f"{path}: no rows")
    ticks, joints, tracked = [], [], []
    for line, row in rows:
        if len(row) == _FIELDS + 1 and not row[-1].strip():
            row = row[:-1]  # the recorder ends every row with a comma
        if len(row) != _FIELDS:
            raise SourceError(
                f"{path}: row {line}: expected {_FIELDS} fields (timestamp, then x y z state "
                f"for 25 joints), got {len(row)}"
            )
        try:
            stamp = int(row[0])
            values = np.array([float(v) for v in row[1:]], dtype=np.float64).reshape(25, 4)
        except ValueError:
            raise SourceError(f"{path}: row {line}: expected numbers, got {row[:3]}...") from None
        if not np.isfinite(values).all():
            raise SourceError(f"{path}: row {line}: expected finite coordinates")
        states = values[:, 3]
        if not np.isin(states, (0, 1, 2)).all():
            raise SourceError(f"{path}: row {line}: expected tracking states 0, 1 or 2")
        if ticks and stamp <= ticks[-1]:
            raise SourceError(f"{path}: row {line}: timestamp {stamp} does not increase")
        ticks.append(stamp)
        joints.append(values[:, :3])
        tracked.append(states)
    t = (np.asarray(ticks, dtype=np.int64) - ticks[0]) / _TICKS_PER_SECOND
    return t, np.asarray(joints, np.float32), np.asarray(tracked, np.uint8)


def nominal_kinect_v2_calibration(
    calibration_id: str, size: tuple[int, int] = DEFAULT_SIZE
) -> Calibration:
    """P2's Kinect v2 pixels-per-degree model, sized to a ``size`` colour image."""
    width, height = size
    sx, sy = width / 1920, height / 1080
    depth_w, depth_h = _DEPTH_SIZE
    fx = (depth_w / 2) / math.tan(math.radians(_DEPTH_FOV_DEG[0] / 2))
    fy = (depth_h / 2) / math.tan(math.radians(_DEPTH_FOV_DEG[1] / 2))
    return Calibration(
        id=calibration_id,
        model="kinect_v2_ppd",
        camera_axes="kinect_v2",
        color_size={"width": width, "height": height},
        depth_size={"width": depth_w, "height": depth_h},
        depth={"fx": fx, "fy": fy, "cx": depth_w / 2, "cy": depth_h / 2},
        ppd={
            "depth": P2_DEPTH_PPD,
            # P2's 22 x 20 refers to the 1920x1080 image; pixels per degree scale with it.
            "color": (P2_COLOR_PPD[0] * sx, P2_COLOR_PPD[1] * sy),
            "depth_centre": (depth_w / 2, depth_h / 2),
            "color_centre": (width / 2, height / 2),
        },
    )


class KinectCsvReplay:
    """A ``Source`` (``edge.sources.publish``) replaying a Kinect CSV as one body per frame."""

    def __init__(
        self,
        path: str | Path,
        *,
        cell: str,
        camera: str,
        size: tuple[int, int] = DEFAULT_SIZE,
        calibration: Calibration | None = None,
        body_id: str = "0",
    ) -> None:
        self.t, self.joints, self.tracked = read_kinect_csv(path)
        self.size = size
        self.calibration = calibration or nominal_kinect_v2_calibration(
            f"{camera}-kinect-v2-nominal", size
        )
        self.body_id = body_id
        self.frame_key = camera_frame_key(cell, camera)
        self.calibration_key = camera_calibration_key(cell, camera)
        # One pass lasts until the row after the last would have come.
        step = float(np.median(np.diff(self.t))) if len(self.t) > 1 else 1 / 30
        self.period = float(self.t[-1]) + step
        self._black = encode_rgb(np.zeros((size[1], size[0], 3), np.uint8), "png")

    def keys(self) -> list[str]:
        return [self.calibration_key, self.frame_key]

    def schedule(self) -> Iterator[Scheduled]:
        yield Scheduled(0.0, self.calibration_key, self.calibration)
        for at, joints, tracked in zip(self.t, self.joints, self.tracked, strict=True):
            body = Body(id=self.body_id, joints=joints, tracked=tracked)
            frame = Frame(
                seq=0,
                t=float(at),
                rgb=self._black,
                bodies=(body,),
                calibration_id=self.calibration.id,
            )
            yield Scheduled(float(at), self.frame_key, frame)
