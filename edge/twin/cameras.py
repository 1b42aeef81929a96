"""The cell's RGB-D cameras: poses and intrinsics drawn per view, calibration, rendering and
the bodies exactly as the wire carries them.

A camera stands on the cell's edge looking at the work area; ``draw_rig`` draws K of them
from a view's generator (the NTU cross-view idea: a view id fixes the rig). Each renders
with MuJoCo's pinhole (square pixels, principal point at the centre, no distortion) and
publishes the ``pinhole`` calibration that model is: ``fy = (H / 2) / tan(fovy / 2)``,
``cx = (W - 1) / 2`` in OpenCV's pixel convention (pixel centres at integers, which is where
MuJoCo's pixel ``i`` has its centre at ``i + 0.5`` of its own edge coordinates), the depth
camera is the colour camera (registered depth, ``depth_to_color`` identity), OpenCV axes,
and ``world_from_camera`` from the pose.

Bodies: the 25 joints in camera metres, their pixels by the same projection, tracking
states 2 where a joint is in the image and nothing nearer lies on the camera's ray to it
(``World.visible``), 1 otherwise (Kinect's "inferred"). Optional Kinect-like noise (temporally
correlated, ``noise_m``) and dropouts (a body lost for a few frames) come from the
recording's generator.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import StrEnum

import numpy as np

from shared.calibration import Calibration
from shared.skeleton import NUM_JOINTS, Joint
from shared.wire import Body

__all__ = ["CameraFault", "CameraSpec", "KinectTracker", "draw_rig", "look_at"]

#: Depth outside this range (m) is 0 ("no reading"), as a time-of-flight sensor reports it.
DEPTH_RANGE = (0.25, 8.0)
#: A joint with something this much nearer on the camera's ray to it is hidden (m).
OCCLUSION_MARGIN = 0.15


class CameraFault(StrEnum):
    """Camera faults the safety scenario injects (P2's ``fail``: no usable image)."""

    BLACK = "black"
    FROZEN = "frozen"
    SATURATED = "saturated"


@dataclass(frozen=True)
class CameraSpec:
    """One camera: pose (``R`` camera-from-world rows right/down/forward, ``position``),
    image size and vertical field of view."""

    id: str
    position: np.ndarray
    R: np.ndarray
    width: int
    height: int
    fovy_deg: float

    @property
    def fy(self) -> float:
        return (self.height / 2) / math.tan(math.radians(self.fovy_deg) / 2)

    @property
    def K(self) -> np.ndarray:
        f = self.fy
        return np.array([[f, 0, (self.width - 1) / 2], [0, f, (self.height - 1) / 2], [0, 0, 1]])

    def calibration(self) -> Calibration:
        world = np.eye(4)
        world[:3, :3] = self.R.T
        world[:3, 3] = self.position
        f = self.fy
        size = {"width": self.width, "height": self.height}
        intr = {"fx": f, "fy": f, "cx": (self.width - 1) / 2, "cy": (self.height - 1) / 2}
        return Calibration(
            id=f"{self.id}-twin",
            model="pinhole",
            camera_axes="opencv",
            color_size=size,
            color=intr,
            depth_size=size,
            depth=intr,
            world_from_camera=tuple(tuple(float(v) for v in row) for row in world),
        )

    def mjcf(self) -> str:
        """The MuJoCo camera (x right, y up, looking along -z)."""
        right, down = self.R[0], self.R[1]
        axes = " ".join(f"{v:.9g}" for v in (*right, *(-down)))
        pos = " ".join(f"{v:.9g}" for v in self.position)
        return f'<camera name="{self.id}" pos="{pos}" xyaxes="{axes}" fovy="{self.fovy_deg:.9g}"/>'

    def to_camera(self, world: np.ndarray) -> np.ndarray:
        return (np.asarray(world, dtype=np.float64) - self.position) @ self.R.T

    def project(self, camera_points: np.ndarray) -> np.ndarray:
        uvw = camera_points @ self.K.T
        return uvw[:, :2] / uvw[:, 2:3]


def look_at(position, target) -> np.ndarray:
    """Camera-from-world rotation (rows right, down, forward) looking from ``position``."""
    forward = np.asarray(target, dtype=np.float64) - np.asarray(position, dtype=np.float64)
    forward /= np.linalg.norm(forward)
    right = np.cross(forward, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    return np.stack([right, np.cross(forward, right), forward])


def draw_rig(
    rng: np.random.Generator,
    count: int,
    *,
    centre: tuple[float, float],
    size: tuple[int, int],
    prefix: str = "cam",
) -> list[CameraSpec]:
    """``count`` cameras around ``centre`` (the work area), on the cell's edge.

    Azimuths spread over the operator's side of the cell (a robot-side camera sees mostly
    the robot), 2.8-4.2 m away, 1.5-2.6 m high, aimed at a point near the work area, with a
    horizontal field of view of 60-85 degrees (Kinect v2 colour: 84, Azure NFOV: 75).
    """
    width, height = size
    base = rng.uniform(-0.5, 0.5)
    cams = []
    for i in range(count):
        spread = (i - (count - 1) / 2) * (1.9 / max(count, 1))
        azimuth = -math.pi / 2 + base + spread + rng.normal(0.0, 0.12)
        distance = rng.uniform(2.8, 4.2)
        position = np.array(
            [
                centre[0] + distance * math.cos(azimuth),
                centre[1] + distance * math.sin(azimuth),
                rng.uniform(1.5, 2.6),
            ]
        )
        target = np.array([centre[0], centre[1], 0.9]) + rng.normal(0.0, [0.3, 0.3, 0.15])
        hfov = math.radians(rng.uniform(60.0, 85.0))
        fovy = math.degrees(2 * math.atan(math.tan(hfov / 2) * height / width))
        cams.append(
            CameraSpec(f"{prefix}{i}", position, look_at(position, target), width, height, fovy)
        )
    return cams


class KinectTracker:
    """Turns the ground-truth joints into the body a Kinect-like tracker would report."""

    def __init__(
        self,
        camera: CameraSpec,
        rng: np.random.Generator,
        *,
        noise_m: float = 0.0,
        dropout: float = 0.0,
        body_id: str = "1",
    ) -> None:
        self.camera = camera
        self.rng = rng
        self.noise_m = noise_m
        self.dropout = dropout
        self.body_id = body_id
        self._noise = np.zeros((NUM_JOINTS, 3))
        self._lost_frames = 0

    def observe(self, joints_world: np.ndarray, visible: np.ndarray):
        """``(body or None, visible fraction)`` for one frame. ``visible`` says which joints
        nothing hides from this camera (``World.visible``); the fraction counts joints that
        are visible and inside the image (1.0 = all 25): the ground truth of occlusion."""
        cam = self.camera
        joints = cam.to_camera(joints_world)
        if self.noise_m > 0:
            # AR(1) noise: Kinect joint jitter is correlated over a few frames.
            a = 0.8
            self._noise = a * self._noise + math.sqrt(1 - a * a) * self.rng.normal(
                0.0, self.noise_m, self._noise.shape
            )
            joints = joints + self._noise
        in_front = joints[:, 2] > 0.3
        pixels = np.full((NUM_JOINTS, 2), -1.0)
        pixels[in_front] = cam.project(joints[in_front])
        inside = in_front & (pixels[:, 0] >= 0) & (pixels[:, 0] <= cam.width - 1)
        inside &= (pixels[:, 1] >= 0) & (pixels[:, 1] <= cam.height - 1)
        seen = inside & visible
        fraction = float(seen.mean())
        if self.dropout > 0:
            if self._lost_frames > 0:
                self._lost_frames -= 1
                return None, fraction
            if self.rng.random() < self.dropout:
                self._lost_frames = int(self.rng.integers(3, 15))
                return None, fraction
        if not inside[Joint.SPINE_BASE] or not in_front.all() or fraction < 0.4:
            return None, fraction
        tracked = np.where(seen, 2, 1).astype(np.uint8)
        return Body(id=self.body_id, joints=joints, tracked=tracked, pixels=pixels), fraction

    def in_view(self, joints_world: np.ndarray) -> bool:
        """Whether the pelvis (Kinect SpineBase) is in the image, from the exact joints."""
        p = self.camera.to_camera(joints_world[[Joint.SPINE_BASE]])
        if p[0, 2] <= 0.3:
            return False
        (u, v), cam = self.camera.project(p)[0], self.camera
        return 0 <= u <= cam.width - 1 and 0 <= v <= cam.height - 1


def depth_mm(depth_m: np.ndarray) -> np.ndarray:
    """Rendered depth (m) as the wire's uint16 millimetres, 0 outside ``DEPTH_RANGE``."""
    low, high = DEPTH_RANGE
    valid = (depth_m >= low) & (depth_m <= high)
    return np.where(valid, np.round(depth_m * 1000.0), 0).astype(np.uint16)
