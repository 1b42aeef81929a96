"""Synthetic cells for the separation tests: a standing person's skeleton, a camera, the Panda
placed as in the twin's cell."""

from __future__ import annotations

import math

import numpy as np

from edge.separation import ArmModel, RobotPose
from shared.calibration import Calibration, ImageSize, Intrinsics
from shared.skeleton import Joint
from shared.wire import Body

J = Joint
#: The twin's robot base: (0, 0, 0.8), base x toward world -y.
BASE_POS = (0.0, 0.0, 0.80)
BASE_YAW = -math.pi / 2
HOME = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])

# A 1.75 m person in their own frame (x forward, y left, z up), standing, arms down.
_STANDING = {
    J.SPINE_BASE: (0, 0, 0.95), J.SPINE_MID: (0, 0, 1.20), J.SPINE_SHOULDER: (0, 0, 1.42),
    J.NECK: (0, 0, 1.50), J.HEAD: (0, 0, 1.62),
    J.SHOULDER_LEFT: (0, 0.19, 1.40), J.ELBOW_LEFT: (0, 0.21, 1.10),
    J.WRIST_LEFT: (0, 0.22, 0.85), J.HAND_LEFT: (0, 0.22, 0.77),
    J.HAND_TIP_LEFT: (0, 0.22, 0.70), J.THUMB_LEFT: (0.03, 0.22, 0.76),
    J.HIP_LEFT: (0, 0.09, 0.92), J.KNEE_LEFT: (0, 0.10, 0.50), J.ANKLE_LEFT: (0, 0.10, 0.08),
    J.FOOT_LEFT: (0.12, 0.10, 0.03),
}  # fmt: skip
for _j, _p in list(_STANDING.items()):
    if "LEFT" in _j.name:
        _STANDING[J[_j.name.replace("LEFT", "RIGHT")]] = (_p[0], -_p[1], _p[2])


def standing(x: float, y: float, yaw: float, lean: float = 0.0) -> np.ndarray:
    """World joints (25, 3) of the person at ``(x, y)`` facing ``yaw``; ``lean`` (rad) bends
    the upper body forward about the spine base."""
    local = np.array([_STANDING[j] for j in Joint], dtype=np.float64)
    upper = [j for j in Joint if j not in _LOWER]
    pivot = local[J.SPINE_BASE].copy()
    c, s = math.cos(lean), math.sin(lean)
    pitch = np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])  # +x forward tilts z toward +x
    local[upper] = (local[upper] - pivot) @ pitch.T + pivot
    cy, sy = math.cos(yaw), math.sin(yaw)
    rot = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    return local @ rot.T + np.array([x, y, 0.0])


_LOWER = {J.SPINE_BASE, J.HIP_LEFT, J.HIP_RIGHT, J.KNEE_LEFT, J.KNEE_RIGHT, J.ANKLE_LEFT,
          J.ANKLE_RIGHT, J.FOOT_LEFT, J.FOOT_RIGHT}  # fmt: skip


def yaw_transform(pos, yaw: float) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    t = np.eye(4)
    t[:3, :3] = [[c, -s, 0], [s, c, 0], [0, 0, 1]]
    t[:3, 3] = pos
    return t


def camera_pose() -> np.ndarray:
    """A camera 3 m in front of the robot looking at it (z forward, x right, y down)."""
    forward = np.array([0.0, 1.0, -0.2])
    forward /= np.linalg.norm(forward)
    right = np.cross(forward, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    down = np.cross(forward, right)
    t = np.eye(4)
    t[:3, :3] = np.stack([right, down, forward], axis=1)
    t[:3, 3] = (0.3, -3.5, 1.8)
    return t


def calibration(world_from_camera: np.ndarray | None = None, cid: str = "cam0") -> Calibration:
    m = camera_pose() if world_from_camera is None else world_from_camera
    return Calibration(
        id=cid,
        model="pinhole",
        color_size=ImageSize(width=640, height=360),
        color=Intrinsics(fx=500.0, fy=500.0, cx=320.0, cy=180.0),
        world_from_camera=tuple(tuple(float(v) for v in row) for row in m),
    )


def body(world_joints: np.ndarray, cal: Calibration, bid: str = "b0", tracked=None) -> Body:
    """A wire body: ``world_joints`` in ``cal``'s camera space."""
    m = cal.world_from_camera_array()
    cam = (world_joints - m[:3, 3]) @ m[:3, :3]  # R^T (p - t)
    states = np.full(25, 2, dtype=np.uint8) if tracked is None else np.asarray(tracked)
    return Body(id=bid, joints=cam.astype(np.float32), tracked=states)


def panda_pose(robot: str = "panda") -> RobotPose:
    return RobotPose(robot, yaw_transform(BASE_POS, BASE_YAW), ArmModel.panda())
