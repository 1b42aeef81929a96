"""Projections between a camera's 3D space, its depth image and its colour image.

- P1 eq. (9), ``P_uv = K_c T_c T_d^-1 P_d``: 3D points in the depth camera's frame (the
  skeleton joints) to colour pixels, with OpenCV's distortion model (``project_to_color``).
- P2 eq. (7)-(8), the Kinect v2 pixels-per-degree model: depth pixels to colour pixels
  (``ppd_depth_to_color``); with a ``kinect_v2_ppd`` calibration ``project_to_color`` first
  takes 3D joints to depth pixels through the depth intrinsics.
- camera -> world (``camera_to_world``, ``operator_position``): P1's ``O_b = T_b O_w`` frame.

All functions are vectorised over leading axes (``(..., 3)`` points, ``(..., 2)`` pixels)
and return float64. A point that cannot be projected (behind the camera, ``z <= 0``, or
non-finite) gives NaN pixels rather than a wrong number, so callers drop it explicitly.

P2 eq. (7) as printed, ``x_rgb = x_d PD_xrgb / PD_xd + (C_xrgb PD_xd - C_xd PD_xrgb) /
(PD_xrgb PD_xd)``, adds an offset in degrees (``C_xrgb / PD_xrgb - C_xd / PD_xd``) to a
position in pixels and does not map the depth centre to the colour centre. We implement the
reading it abbreviates, the angle from the depth centre re-scaled to the colour image:
``x_rgb = (x_d - C_xd) PD_xrgb / PD_xd + C_xrgb`` (same slope; the offset term times
``PD_xrgb``). ``ppd_affine(..., reading="as_written")`` gives the printed one, for the
comparison in ``docs/preprocessing.md``.
"""

from __future__ import annotations

from typing import Literal

import cv2
import numpy as np

from edge.errors import PreprocessError
from shared.calibration import Calibration, Intrinsics, PixelsPerDegree
from shared.skeleton import Joint

__all__ = [
    "KINECT_V2_AXES",
    "axes_matrix",
    "camera_to_world",
    "depth_pixels_to_points",
    "operator_position",
    "ppd_affine",
    "ppd_depth_to_color",
    "project_pinhole",
    "project_to_color",
    "project_to_depth",
]

#: Kinect v2 SDK camera space seen from its (mirrored) images: ``(x, y, z) -> (x, -y, z)``.
KINECT_V2_AXES = np.diag([1.0, -1.0, 1.0])

_UNDISTORT_CRITERIA = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-12)

#: Torso joints that stand in for the operator's position when SpineBase is not tracked.
_TORSO = (Joint.SPINE_BASE, Joint.SPINE_MID, Joint.SPINE_SHOULDER, Joint.HIP_LEFT, Joint.HIP_RIGHT)


def _points(points: np.ndarray, what: str = "points") -> np.ndarray:
    p = np.asarray(points, dtype=np.float64)
    if p.ndim < 1 or p.shape[-1] != 3:
        raise PreprocessError(f"{what}: expected an array of shape (..., 3), got {p.shape}")
    return p


def _pixels(pixels: np.ndarray, what: str = "pixels") -> np.ndarray:
    p = np.asarray(pixels, dtype=np.float64)
    if p.ndim < 1 or p.shape[-1] != 2:
        raise PreprocessError(f"{what}: expected an array of shape (..., 2), got {p.shape}")
    return p


def axes_matrix(camera_axes: Literal["opencv", "kinect_v2"]) -> np.ndarray:
    """The 3x3 change from the joints' camera space to OpenCV's (x right, y down in the image)."""
    if camera_axes == "opencv":
        return np.eye(3)
    if camera_axes == "kinect_v2":
        return KINECT_V2_AXES
    raise PreprocessError(f"camera_axes: expected 'opencv' or 'kinect_v2', got {camera_axes!r}")


def project_pinhole(points: np.ndarray, intrinsics: Intrinsics) -> np.ndarray:
    """Points already in the camera's OpenCV frame -> pixels (K and distortion; NaN if z <= 0)."""
    p = _points(points)
    flat = p.reshape(-1, 3)
    out = np.full((flat.shape[0], 2), np.nan)
    ok = np.isfinite(flat).all(axis=1) & (flat[:, 2] > 0)
    if ok.any():
        zero = np.zeros(3)
        px, _ = cv2.projectPoints(
            flat[ok], zero, zero, intrinsics.matrix(), intrinsics.distortion_array()
        )
        out[ok] = px.reshape(-1, 2)
    return out.reshape(*p.shape[:-1], 2)


def project_to_depth(points: np.ndarray, calibration: Calibration) -> np.ndarray:
    """3D joints (the depth camera's frame) -> depth-image pixels, through ``calibration.depth``."""
    if calibration.depth is None:
        raise PreprocessError(f"calibration {calibration.id!r} has no depth intrinsics")
    p = _points(points) @ axes_matrix(calibration.camera_axes).T
    return project_pinhole(p, calibration.depth)


def ppd_affine(
    ppd: PixelsPerDegree, reading: Literal["centred", "as_written"] = "centred"
) -> tuple[np.ndarray, np.ndarray]:
    """P2 eq. (7)-(8) as ``colour = slope * depth + offset`` per axis (x, y); see module doc."""
    pd_d = np.asarray(ppd.depth, dtype=np.float64)
    pd_c = np.asarray(ppd.color, dtype=np.float64)
    c_d = np.asarray(ppd.depth_centre, dtype=np.float64)
    c_c = np.asarray(ppd.color_centre, dtype=np.float64)
    slope = pd_c / pd_d
    if reading == "centred":
        return slope, c_c - c_d * slope
    if reading == "as_written":
        return slope, (c_c * pd_d - c_d * pd_c) / (pd_c * pd_d)
    raise PreprocessError(f"reading: expected 'centred' or 'as_written', got {reading!r}")


def ppd_depth_to_color(depth_px: np.ndarray, ppd: PixelsPerDegree) -> np.ndarray:
    """P2 eq. (7)-(8) (centred reading): depth-image pixels -> colour-image pixels."""
    slope, offset = ppd_affine(ppd)
    return _pixels(depth_px, "depth pixels") * slope + offset


def project_to_color(points: np.ndarray, calibration: Calibration) -> np.ndarray:
    """3D joints in the joints' camera space -> colour-image pixels, by the calibration's model.

    ``pinhole``: P1 eq. (9), ``K_c (T_c T_d^-1) P_d`` with distortion. ``kinect_v2_ppd``:
    joints -> depth pixels (``calibration.depth``) -> P2 eq. (7)-(8).
    """
    p = _points(points)
    if calibration.model == "kinect_v2_ppd":
        if calibration.ppd is None:  # the Calibration validator already refuses this
            raise PreprocessError(f"calibration {calibration.id!r} has no ppd parameters")
        return ppd_depth_to_color(project_to_depth(p, calibration), calibration.ppd)
    if calibration.color is None:
        raise PreprocessError(f"calibration {calibration.id!r} has no colour intrinsics")
    t = calibration.depth_to_color_array()
    p_d = p @ axes_matrix(calibration.camera_axes).T
    p_c = p_d @ t[:3, :3].T + t[:3, 3]
    return project_pinhole(p_c, calibration.color)


def depth_pixels_to_points(
    depth_px: np.ndarray, depth_m: np.ndarray, calibration: Calibration
) -> np.ndarray:
    """Depth pixels and their depths (metres) -> 3D points in the joints' camera space.

    The inverse of ``project_to_depth`` (undistorting through ``calibration.depth``): what
    turns a depth image into ``P_d`` for eq. (9).
    """
    if calibration.depth is None:
        raise PreprocessError(f"calibration {calibration.id!r} has no depth intrinsics")
    px = _pixels(depth_px, "depth pixels")
    z = np.asarray(depth_m, dtype=np.float64)
    if z.shape != px.shape[:-1]:
        raise PreprocessError(f"depth_m: expected shape {px.shape[:-1]}, got {z.shape}")
    d = calibration.depth
    # OpenCV's default 5 iterations leave ~1e-4 m at the image corners; iterate to 1e-12.
    norm = cv2.undistortPoints(
        px.reshape(-1, 1, 2),
        d.matrix(),
        d.distortion_array(),
        None,
        None,
        None,
        _UNDISTORT_CRITERIA,
    ).reshape(*px.shape)
    p = np.concatenate([norm * z[..., None], z[..., None]], axis=-1)
    # axes_matrix is its own inverse (identity or a diagonal of +-1).
    return p @ axes_matrix(calibration.camera_axes)


def camera_to_world(points: np.ndarray, calibration: Calibration) -> np.ndarray:
    """Points in the joints' camera space -> world frame, ``p_w = R p + t``."""
    t = calibration.world_from_camera_array()
    return _points(points) @ t[:3, :3].T + t[:3, 3]


def operator_position(
    joints: np.ndarray, tracked: np.ndarray, calibration: Calibration
) -> np.ndarray | None:
    """One body's position in the world frame: SpineBase if tracked (state 2), else the mean
    of its tracked or inferred torso joints; ``None`` when it has none."""
    j = _points(joints, "joints")
    state = np.asarray(tracked)
    if j.shape != (25, 3) or state.shape != (25,):
        raise PreprocessError(
            f"joints/tracked: expected (25, 3) and (25,), got {j.shape} and {state.shape}"
        )
    if state[Joint.SPINE_BASE] == 2 and np.isfinite(j[Joint.SPINE_BASE]).all():
        centre = j[Joint.SPINE_BASE]
    else:
        torso = [i for i in _TORSO if state[i] >= 1 and np.isfinite(j[i]).all()]
        if not torso:
            return None
        centre = j[torso].mean(axis=0)
    return camera_to_world(centre, calibration)
