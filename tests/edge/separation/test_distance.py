"""Segment and capsule distances against brute force and against MuJoCo's own computation."""

from __future__ import annotations

import numpy as np
import pytest

from edge.separation.distance import (
    capsule_distances,
    closest_capsules,
    segment_closest_points,
)


def _random_segments(rng: np.random.Generator, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Random segment pairs, with parallel, collinear, crossing and point cases mixed in."""
    a = rng.uniform(-1.0, 1.0, (n, 2, 3))
    b = rng.uniform(-1.0, 1.0, (n, 2, 3))
    k = n // 8
    b[:k] = a[:k] + rng.uniform(-0.5, 0.5, (k, 1, 3))  # parallel
    b[k : 2 * k] = a[k : 2 * k] + (a[k : 2 * k, 1] - a[k : 2 * k, 0])[:, None] * 0.5  # collinear
    a[2 * k : 3 * k, 1] = a[2 * k : 3 * k, 0]  # a point
    b[3 * k : 4 * k, 1] = b[3 * k : 4 * k, 0]  # b point
    b[4 * k : 5 * k, 0] = b[4 * k : 5 * k, 1] = a[4 * k : 5 * k, 0]  # both the same point
    mid = a[5 * k : 6 * k].mean(axis=1)  # crossing through a's midpoint
    b[5 * k : 6 * k] = mid[:, None] + rng.normal(size=(k, 1, 3)) * [[-1.0], [1.0]]
    return a, b


def _brute(a: np.ndarray, b: np.ndarray, steps: int = 201) -> float:
    """Grid search, then a local refinement of the best cell (the function is convex)."""
    g = np.linspace(0.0, 1.0, steps)
    pa = a[0] + g[:, None] * (a[1] - a[0])
    pb = b[0] + g[:, None] * (b[1] - b[0])
    d = np.linalg.norm(pa[:, None] - pb[None], axis=-1)
    i, j = np.unravel_index(np.argmin(d), d.shape)
    h = 1.0 / (steps - 1)
    fine = np.linspace(-h, h, 201)
    s = np.clip(g[i] + fine, 0, 1)
    t = np.clip(g[j] + fine, 0, 1)
    pa = a[0] + s[:, None] * (a[1] - a[0])
    pb = b[0] + t[:, None] * (b[1] - b[0])
    return float(np.linalg.norm(pa[:, None] - pb[None], axis=-1).min())


def test_segment_distances_match_brute_force() -> None:
    rng = np.random.default_rng(11)
    a, b = _random_segments(rng, 400)
    dist, s, t, (pa, pb) = segment_closest_points(a, b)
    assert ((s >= 0) & (s <= 1) & (t >= 0) & (t <= 1)).all()
    np.testing.assert_allclose(pa, a[:, 0] + s[:, None] * (a[:, 1] - a[:, 0]), atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(pa - pb, axis=1), dist, atol=1e-12)
    brute = np.array([_brute(x, y) for x, y in zip(a, b, strict=True)])
    assert (dist <= brute + 1e-12).all()  # it is a distance between points of the segments
    assert np.abs(dist - brute).max() < 1e-4  # and the grid finds no closer pair


def test_all_pairs_broadcast_like_one_at_a_time() -> None:
    rng = np.random.default_rng(12)
    a, b = rng.normal(size=(5, 2, 3)), rng.normal(size=(7, 2, 3))
    ra, rb = rng.uniform(0.01, 0.2, 5), rng.uniform(0.01, 0.2, 7)
    surface, axis, _, _, pa, pb = capsule_distances(a, ra, b, rb)
    assert surface.shape == (5, 7) and pa.shape == (5, 7, 3)
    for i in range(5):
        for j in range(7):
            d, *_ = segment_closest_points(a[i], b[j])
            assert axis[i, j] == pytest.approx(float(d), abs=1e-12)
            assert surface[i, j] == pytest.approx(max(float(d) - ra[i] - rb[j], 0.0), abs=1e-12)
            if surface[i, j] > 0:  # the points are on the surfaces, surface apart
                assert np.linalg.norm(pa[i, j] - pb[i, j]) == pytest.approx(surface[i, j])
    best = closest_capsules(a, ra, b, rb)
    assert best is not None
    signed = axis - ra[:, None] - rb[None, :]
    assert (best.i, best.j) == np.unravel_index(np.argmin(signed), signed.shape)
    assert best.distance == pytest.approx(surface.min())
    assert closest_capsules(np.zeros((0, 2, 3)), [], b, rb) is None


def test_capsule_distances_match_mujoco() -> None:
    mujoco = pytest.importorskip("mujoco")
    xml = (
        "<mujoco><worldbody>"
        '<body mocap="true"><geom type="capsule" size="0.05 0.2"/></body>'
        '<body mocap="true"><geom type="capsule" size="0.05 0.2"/></body>'
        "</worldbody></mujoco>"
    )
    model = mujoco.MjModel.from_xml_string(xml)
    data = mujoco.MjData(model)

    def place(i: int, seg: np.ndarray, radius: float) -> None:
        axis = seg[1] - seg[0]
        length = float(np.linalg.norm(axis))
        quat = np.zeros(4)
        mujoco.mju_quatZ2Vec(quat, axis / length)
        data.mocap_pos[i], data.mocap_quat[i] = seg.mean(axis=0), quat
        model.geom_size[i] = (radius, length / 2, 0.0)
        model.geom_rbound[i] = radius + length / 2

    rng = np.random.default_rng(13)
    a, b = rng.uniform(-0.6, 0.6, (500, 2, 3)), rng.uniform(-0.6, 0.6, (500, 2, 3))
    k = 60  # near-parallel pairs, the hard case
    b[:k] = a[:k] + rng.uniform(-0.3, 0.3, (k, 1, 3)) + rng.normal(0, 1e-3, (k, 2, 3))
    ra, rb = rng.uniform(0.01, 0.1, 500), rng.uniform(0.01, 0.1, 500)
    ours, theirs = [], []
    for x, y, r1, r2 in zip(a, b, ra, rb, strict=True):
        place(0, x, r1)
        place(1, y, r2)
        mujoco.mj_kinematics(model, data)
        theirs.append(max(mujoco.mj_geomDistance(model, data, 0, 1, 10.0, None), 0.0))
        ours.append(capsule_distances(x, [r1], y, [r2])[0][0, 0])
    ours, theirs = np.array(ours), np.array(theirs)
    assert (theirs > 0).sum() > 300  # most pairs apart, so the comparison means something
    assert np.abs(ours - theirs).max() < 1e-6
