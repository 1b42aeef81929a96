"""A ChArUco board in the twin: renders of a printed board at a known pose, for
``hrc calibrate extrinsics`` (its tests and the step-by-step walk-through in docs/separation.md).

The board is a textured plane (the board's printed image, e.g. ``CharucoBoard.image`` of
``edge.preprocess.extrinsics``) in a plain
lit room; the cameras are the twin's ``CameraSpec`` s, so the truth to compare a solved pose
with is ``CameraSpec.calibration().world_from_camera``.

Frames: OpenCV's board frame (``edge.preprocess.extrinsics``: origin at the printed top-left
corner, x along the rows, y down the image, z into the board). The plane's visible face is its
+z side, with the image's first row toward its +y edge: so ``board_from_plane`` is
``diag(1, -1, -1)`` about the board's centre.
"""

from __future__ import annotations

import cv2
import mujoco
import numpy as np

from edge.twin.cameras import CameraSpec
from edge.twin.render import CameraRenderer

__all__ = ["board_pose", "render_board"]

_PLANE_FROM_BOARD_R = np.diag([1.0, -1.0, -1.0])


def board_pose(position, normal, up=(0.0, 0.0, 1.0)) -> np.ndarray:
    """``base_from_board`` of a board whose printed face looks along ``normal`` (toward the
    camera), its top edge toward ``up``, and its top-left corner at ``position``."""
    out = -np.asarray(normal, dtype=np.float64)  # board z: into the board
    out /= np.linalg.norm(out)
    down = -np.asarray(up, dtype=np.float64)
    down = down - out * (down @ out)
    down /= np.linalg.norm(down)
    right = np.cross(down, out)  # x = y x z for a right-handed frame
    m = np.eye(4)
    m[:3, :3] = np.stack([right, down, out], axis=1)
    m[:3, 3] = position
    return m


def _xml(
    size_m: tuple[float, float], world_from_board: np.ndarray, cameras: list[CameraSpec]
) -> str:
    w, h = size_m
    centre = world_from_board @ np.array([w / 2, h / 2, 0.0, 1.0])
    r_plane = world_from_board[:3, :3] @ _PLANE_FROM_BOARD_R
    quat = np.empty(4)
    mujoco.mju_mat2Quat(quat, r_plane.ravel())
    width = max(c.width for c in cameras)
    height = max(c.height for c in cameras)

    def v(a) -> str:
        return " ".join(f"{float(x):.9g}" for x in a)

    return f"""<mujoco model="charuco">
<asset>
  <texture name="charuco" type="2d" file="charuco.png"/>
  <material name="charuco" texture="charuco" texrepeat="1 1" specular="0" shininess="0"/>
</asset>
<visual><global offwidth="{width}" offheight="{height}"/><quality shadowsize="0"/>
  <headlight ambient="0.5 0.5 0.5" diffuse="0.5 0.5 0.5" specular="0 0 0"/>
  <map znear="0.02" zfar="50"/></visual>
<worldbody>
  <geom type="plane" size="6 6 0.1" rgba="0.45 0.45 0.47 1" contype="0" conaffinity="0"/>
  <geom name="board" type="plane" size="{w / 2:.9g} {h / 2:.9g} 0.01" material="charuco"
        pos="{v(centre[:3])}" quat="{v(quat)}" contype="0" conaffinity="0"/>
  {"".join(c.mjcf() for c in cameras)}
</worldbody>
</mujoco>"""


def render_board(
    image: np.ndarray,
    size_m: tuple[float, float],
    world_from_board: np.ndarray,
    cameras: list[CameraSpec],
) -> list[np.ndarray]:
    """RGB renders (H, W, 3) uint8 of a printed board (``image``, grey uint8, the whole board
    edge to edge, ``size_m`` wide and high) seen by each of ``cameras``."""
    ok, png = cv2.imencode(".png", image)
    if not ok:
        raise RuntimeError("could not encode the board image")
    model = mujoco.MjModel.from_xml_string(
        _xml(size_m, world_from_board, cameras), {"charuco.png": png.tobytes()}
    )
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    images = []
    for spec in cameras:
        renderer = CameraRenderer(model, spec.width, spec.height)
        try:
            rgb, _ = renderer.render(data, model.camera(spec.id).id, depth=False)
        finally:
            renderer.close()
        images.append(rgb)
    return images


def world_from_robot_base() -> np.ndarray:
    """The twin's robot base in its world (``edge.twin.scene``: ``ROBOT_BASE``, ``ROBOT_YAW``)."""
    from edge.twin.scene import ROBOT_BASE, ROBOT_YAW

    c, s = np.cos(ROBOT_YAW), np.sin(ROBOT_YAW)
    m = np.eye(4)
    m[:3, :3] = ((c, -s, 0.0), (s, c, 0.0), (0.0, 0.0, 1.0))
    m[:3, 3] = ROBOT_BASE
    return m


def board_views(
    rng: np.random.Generator, camera: CameraSpec, size_m: tuple[float, float], count: int
) -> list[np.ndarray]:
    """``count`` board poses in the robot base frame, as a robot holding the board at its
    flange would show them: 0.9-1.6 m in front of ``camera``, facing it within 25 degrees,
    spread over the image's centre region."""
    base_world = np.linalg.inv(world_from_robot_base())
    forward = camera.R[2]
    poses = []
    for _ in range(count):
        distance = rng.uniform(0.9, 1.6)
        lateral = camera.R[0] * rng.uniform(-0.25, 0.25) + camera.R[1] * rng.uniform(-0.12, 0.12)
        centre = camera.position + forward * distance + lateral * distance
        normal = -forward + rng.normal(0.0, 0.25, 3)
        up = np.array([0.0, 0.0, 1.0]) + rng.normal(0.0, 0.15, 3)
        # board_pose places the top-left corner; shift so that the board's centre is ``centre``
        pose = board_pose(centre, normal, up)
        corner = centre - pose[:3, :3] @ np.array([size_m[0] / 2, size_m[1] / 2, 0.0])
        pose[:3, 3] = corner
        poses.append(base_world @ pose)
    return poses
