"""An independent forward kinematics of the Panda (Franka's published modified-DH
parameters), so the label tests do not check the twin against its own model."""

from __future__ import annotations

import itertools
import math

import numpy as np

# (a, d, alpha) per joint, Craig's convention; the flange 0.107 m and the TCP 0.1034 m beyond.
_DH = (
    (0.0, 0.333, 0.0), (0.0, 0.0, -math.pi / 2), (0.0, 0.316, math.pi / 2),
    (0.0825, 0.0, math.pi / 2), (-0.0825, 0.384, -math.pi / 2), (0.0, 0.0, math.pi / 2),
    (0.088, 0.0, math.pi / 2),
)  # fmt: skip
BASE = np.array([0.0, 0.0, 0.80])
YAW = -math.pi / 2


def _tf(a: float, d: float, alpha: float, theta: float) -> np.ndarray:
    ca, sa, ct, st = math.cos(alpha), math.sin(alpha), math.cos(theta), math.sin(theta)
    return np.array([
        [ct, -st, 0, a], [st * ca, ct * ca, -sa, -d * sa], [st * sa, ct * sa, ca, d * ca],
        [0, 0, 0, 1],
    ])  # fmt: skip


def chain(q: np.ndarray) -> np.ndarray:
    """World positions of the joint origins 1..7, the flange and the TCP: (9, 3)."""
    c, s = math.cos(YAW), math.sin(YAW)
    T = np.array([[c, -s, 0, BASE[0]], [s, c, 0, BASE[1]], [0, 0, 1, BASE[2]], [0, 0, 0, 1]])
    points = []
    for (a, d, alpha), theta in zip(_DH, q, strict=True):
        T = T @ _tf(a, d, alpha, float(theta))
        points.append(T[:3, 3].copy())
    for offset in (0.107, 0.107 + 0.1034):
        points.append((T @ np.array([0, 0, offset, 1.0]))[:3])
    return np.array(points)


def distance_to_chain(point: np.ndarray, points: np.ndarray) -> float:
    """Distance from ``point`` to the polyline through ``points``."""
    best = math.inf
    for a, b in itertools.pairwise(points):
        ab = b - a
        s = 0.0 if ab @ ab == 0 else float(np.clip((point - a) @ ab / (ab @ ab), 0, 1))
        best = min(best, float(np.linalg.norm(point - (a + s * ab))))
    return best
