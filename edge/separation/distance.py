"""Closest points between segments, all pairs at once, and capsule surface distances.

For segments ``P(s) = p + s (q - p)`` and ``Q(t) = u + t (w - u)``, ``s, t`` in [0, 1], the
squared distance is a convex quadratic in ``(s, t)``. Its unconstrained minimum clamped to
the square is not always the constrained one, so: solve for ``s`` on the infinite lines
(``s = 0`` when they are parallel, where every ``s`` is as good), clamp it, take the best
``t`` for that ``s`` and clamp it; when ``t`` had to be clamped, the best ``s`` for that
``t`` is taken again and clamped. For a convex quadratic on a square this reaches the
minimum (the clamped coordinate's edge holds it). Degenerate segments (points) are handled
by the same formulas with guarded divisions.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["CapsuleDistance", "capsule_distances", "closest_capsules", "segment_closest_points"]

_EPS = 1e-12


def segment_closest_points(
    a: np.ndarray, b: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, tuple[np.ndarray, np.ndarray]]:
    """Closest points between segments ``a (..., 2, 3)`` and ``b (..., 2, 3)`` (broadcast).

    Returns ``(distance (...), s (...), t (...), (point_a (..., 3), point_b (..., 3)))``: the
    points are ``a0 + s (a1 - a0)`` and ``b0 + t (b1 - b0)``.
    """
    p, d1 = a[..., 0, :], a[..., 1, :] - a[..., 0, :]
    u, d2 = b[..., 0, :], b[..., 1, :] - b[..., 0, :]
    r = p - u
    aa = np.einsum("...i,...i->...", d1, d1)
    ee = np.einsum("...i,...i->...", d2, d2)
    bb = np.einsum("...i,...i->...", d1, d2)
    cc = np.einsum("...i,...i->...", d1, r)
    ff = np.einsum("...i,...i->...", d2, r)
    a_ok, e_ok = aa > _EPS, ee > _EPS
    safe_a = np.where(a_ok, aa, 1.0)
    safe_e = np.where(e_ok, ee, 1.0)
    denom = aa * ee - bb * bb
    # Parallel (or degenerate) within rounding: any s is a minimiser along the lines; take 0.
    general = denom > _EPS * np.maximum(aa * ee, _EPS)
    s = np.where(general, (bb * ff - cc * ee) / np.where(general, denom, 1.0), 0.0)
    # b a point: s is a's parameter nearest to it.
    s = np.where(e_ok, s, -cc / safe_a)
    s = np.where(a_ok, np.clip(s, 0.0, 1.0), 0.0)
    t = np.where(e_ok, (bb * s + ff) / safe_e, 0.0)
    low, high = t < 0.0, t > 1.0
    t = np.clip(t, 0.0, 1.0)
    # t clamped: redo s for the edge it landed on.
    s_low = np.clip(-cc / safe_a, 0.0, 1.0)
    s_high = np.clip((bb - cc) / safe_a, 0.0, 1.0)
    s = np.where(a_ok & low, s_low, np.where(a_ok & high, s_high, s))
    pa = p + s[..., None] * d1
    pb = u + t[..., None] * d2
    dist = np.linalg.norm(pa - pb, axis=-1)
    return dist, s, t, (pa, pb)


def capsule_distances(
    a: np.ndarray, ra: np.ndarray, b: np.ndarray, rb: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """All pairs of capsules ``a (M, 2, 3)``, radii ``ra (M,)`` against ``b (N, 2, 3)``,
    ``rb (N,)``: ``(surface (M, N), axis (M, N), s (M, N), t (M, N), pa, pb)``.

    ``surface`` is the axis distance minus both radii, floored at 0; ``pa``/``pb`` ``(M, N,
    3)`` are the closest points on the capsules' surfaces (on the axes when they overlap).
    """
    a = np.asarray(a, dtype=np.float64).reshape(-1, 2, 3)
    b = np.asarray(b, dtype=np.float64).reshape(-1, 2, 3)
    ra = np.asarray(ra, dtype=np.float64).reshape(-1)
    rb = np.asarray(rb, dtype=np.float64).reshape(-1)
    axis, s, t, (ca, cb) = segment_closest_points(a[:, None], b[None, :])
    surface = np.maximum(axis - ra[:, None] - rb[None, :], 0.0)
    direction = cb - ca
    apart = axis > _EPS
    unit = np.where(apart[..., None], direction / np.where(apart, axis, 1.0)[..., None], 0.0)
    overlap = (axis <= ra[:, None] + rb[None, :])[..., None]
    pa = np.where(overlap, ca, ca + ra[:, None, None] * unit)
    pb = np.where(overlap, cb, cb - rb[None, :, None] * unit)
    return surface, axis, s, t, pa, pb


@dataclass(frozen=True)
class CapsuleDistance:
    """The closest pair of two capsule sets."""

    distance: float  # surface distance (m), >= 0
    i: int  # index into the first set
    j: int  # index into the second set
    point_a: np.ndarray  # (3,) on capsule i's surface
    point_b: np.ndarray  # (3,) on capsule j's surface


def closest_capsules(a, ra, b, rb) -> CapsuleDistance | None:
    """The minimum surface distance between two capsule sets (None if either is empty)."""
    a = np.asarray(a, dtype=np.float64).reshape(-1, 2, 3)
    b = np.asarray(b, dtype=np.float64).reshape(-1, 2, 3)
    if len(a) == 0 or len(b) == 0:
        return None
    surface, axis, _, _, pa, pb = capsule_distances(a, ra, b, rb)
    # Among touching pairs the deepest (smallest axis distance minus radii) is the closest.
    signed = axis - np.asarray(ra).reshape(-1)[:, None] - np.asarray(rb).reshape(-1)[None, :]
    i, j = np.unravel_index(int(np.argmin(signed)), signed.shape)
    return CapsuleDistance(float(surface[i, j]), int(i), int(j), pa[i, j].copy(), pb[i, j].copy())
