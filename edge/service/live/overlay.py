"""The separation monitor drawn on a camera's frame: the robot's capsules and the closest pair.

Built on the viewer's thread, from what the guard keeps anyway (``GuardLoop.latest``: a
reference to the monitor's last result; ``GuardLoop.robot_capsules``: forward kinematics of
the newest telemetry, computed here, not on the guard's path). World points go into the
camera with the inverse of its ``world_from_camera``, then to colour pixels with
``edge.preprocess.projection.project_to_color`` (the calibration's own model, distortion
included), then to the display pixels the live view's frame is shown at.

A capsule's width on screen is its radius projected at its nearer end (a point ``radius``
along the camera's x axis beside it). A point behind the camera cannot be drawn: null.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from edge.preprocess.projection import project_to_color
from shared.calibration import Calibration

__all__ = ["camera_overlay", "guard_json", "project_world"]


def project_world(
    points: np.ndarray, calibration: Calibration, display: tuple[int, int]
) -> np.ndarray:
    """World points ``(..., 3)`` -> display pixels ``(..., 2)`` of an image of ``display``
    (width, height); NaN where a point cannot be projected (behind the camera)."""
    p = np.asarray(points, dtype=np.float64)
    camera_from_world = np.linalg.inv(calibration.world_from_camera_array())
    p_cam = p @ camera_from_world[:3, :3].T + camera_from_world[:3, 3]
    return _display(project_to_color(p_cam, calibration), calibration, display)


def _display(px: np.ndarray, calibration: Calibration, display: tuple[int, int]) -> np.ndarray:
    cw, ch = calibration.color_size.width, calibration.color_size.height
    return (px + 0.5) * (display[0] / cw, display[1] / ch) - 0.5


def _xy(p: np.ndarray) -> list[float] | None:
    if not np.isfinite(p).all():
        return None
    return [round(float(p[0]), 1), round(float(p[1]), 1)]


def camera_overlay(
    calibration: Calibration,
    display: tuple[int, int],
    capsules: list[tuple[str, np.ndarray, np.ndarray, tuple[str, ...]]],
    result: Any | None,
) -> dict[str, Any]:
    """The overlay of one camera: ``capsules`` (robot, link, ends ``a``/``b`` and ``radius``
    in display pixels) and the ``closest`` pair's two points, with the result's ``level``."""
    camera_from_world = np.linalg.inv(calibration.world_from_camera_array())
    drawn = []
    for robot, ends, radii, links in capsules:
        ends = np.asarray(ends, dtype=np.float64)  # (K, 2, 3)
        cam = ends @ camera_from_world[:3, :3].T + camera_from_world[:3, 3]
        nearer = np.where((cam[:, 0, 2] <= cam[:, 1, 2])[:, None], cam[:, 0], cam[:, 1])
        side = nearer + np.asarray(radii, dtype=np.float64)[:, None] * np.array([1.0, 0.0, 0.0])
        pts = np.concatenate([cam.reshape(-1, 3), nearer, side])
        px = _display(project_to_color(pts, calibration), calibration, display)
        k = len(ends)
        a, b = px[0 : 2 * k : 2], px[1 : 2 * k : 2]
        near_px, side_px = px[2 * k : 3 * k], px[3 * k :]
        widths = np.linalg.norm(side_px - near_px, axis=1)
        for i in range(k):
            visible = np.isfinite(a[i]).all() and np.isfinite(b[i]).all()
            drawn.append(
                {
                    "robot": robot,
                    "link": links[i],
                    "a": _xy(a[i]) if visible else None,
                    "b": _xy(b[i]) if visible else None,
                    "radius": round(float(widths[i]), 1)
                    if visible and np.isfinite(widths[i])
                    else None,
                }
            )
    closest = None
    c = getattr(result, "closest", None)
    if c is not None and getattr(c, "human_point", None) is not None:
        both = project_world(np.array([c.human_point, c.robot_point]), calibration, display)
        closest = {
            "human_part": str(c.human_part),
            "robot_link": str(c.robot_link),
            "human": _xy(both[0]),
            "robot": _xy(both[1]),
        }
    level = None if result is None else str(getattr(result.level, "value", result.level))
    return {"level": level, "capsules": drawn, "closest": closest}


def _metres(v: Any) -> float | None:
    if v is None or not np.isfinite(v):
        return None
    return round(float(v), 3)


def guard_json(cell: str, at: float, result: Any, now: float) -> dict[str, Any]:
    """The guard's last result of ``cell`` for the page (``at``, ``now``: monotonic)."""
    c = result.closest
    return {
        "cell": cell,
        "age_s": round(now - at, 3),
        "level": str(getattr(result.level, "value", result.level)),
        "speed_scale": round(float(result.speed_scale), 4),
        "separation_m": _metres(result.separation_m),
        "protective_m": _metres(result.protective_m),
        "reason": str(result.reason),
        "closest": None
        if c is None
        else {
            "human_part": str(c.human_part),
            "robot_link": str(c.robot_link),
            "human_point": [round(float(v), 4) for v in c.human_point],
            "robot_point": [round(float(v), 4) for v in c.robot_point],
        },
    }
