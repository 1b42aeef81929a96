"""Fitting P1 eq. (9) and P2 eq. (7)-(8) from joints and pixels: synthetic truth, real NTU clip."""

from __future__ import annotations

import numpy as np
import pytest

from edge.errors import PreprocessError
from edge.preprocess.fitting import fit_ntu, fit_pinhole, fit_ppd, ntu_projection_report
from edge.preprocess.projection import ppd_depth_to_color, project_to_color
from edge.sources.ntu import NtuBody
from shared.calibration import Calibration, ImageSize, PixelsPerDegree

from .conftest import SKELETON

HD = ImageSize(width=1920, height=1080)


def _truth() -> Calibration:
    a, t = np.radians(1.5), [0.052, -0.003, 0.004]
    rot = [[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]]
    m = np.eye(4)
    m[:3, :3], m[:3, 3] = rot, t
    return Calibration.model_validate(
        {
            "id": "truth",
            "model": "pinhole",
            "camera_axes": "kinect_v2",
            "color_size": HD.model_dump(),
            "color": {
                "fx": 1050.0,
                "fy": 1047.0,
                "cx": 955.0,
                "cy": 548.0,
                "distortion": [0.03, -0.05, 0.001, -0.002, 0.0],
            },
            "depth_to_color": m.tolist(),
        }
    )


def _body_like_cloud(rng: np.random.Generator, n: int) -> np.ndarray:
    """Points spread like people at 2-4.5 m over a wide field of view (non-planar)."""
    z = rng.uniform(2.0, 4.5, n)
    return np.column_stack([rng.uniform(-0.7, 0.7, n) * z, rng.uniform(-0.4, 0.4, n) * z, z])


def test_fit_pinhole_recovers_known_intrinsics_and_extrinsics() -> None:
    truth = _truth()
    pts = _body_like_cloud(np.random.default_rng(0), 600)
    fit = fit_pinhole(pts, project_to_color(pts, truth), HD, camera_axes="kinect_v2")
    assert truth.color is not None
    for name in ("fx", "fy", "cx", "cy"):
        assert getattr(fit.intrinsics, name) == pytest.approx(getattr(truth.color, name), abs=0.05)
    np.testing.assert_allclose(fit.intrinsics.distortion, truth.color.distortion, atol=1e-4)
    np.testing.assert_allclose(fit.transform, truth.depth_to_color, atol=1e-5)
    assert fit.rms_px < 1e-3


def test_fit_pinhole_with_noisy_pixels_keeps_held_out_error_near_the_noise() -> None:
    truth = _truth()
    rng = np.random.default_rng(1)
    pts = _body_like_cloud(rng, 800)
    px = project_to_color(pts, truth)
    fit = fit_pinhole(
        pts[:400], px[:400] + rng.normal(0, 0.5, (400, 2)), HD, camera_axes="kinect_v2"
    )
    cal = truth.model_copy(update={"color": fit.intrinsics, "depth_to_color": fit.transform})
    err = np.linalg.norm(project_to_color(pts[400:], cal) - px[400:], axis=1)
    assert np.median(err) < 0.25  # the fit averages 0.5 px noise over 400 points


def test_fit_pinhole_refuses_too_few_points() -> None:
    pts = _body_like_cloud(np.random.default_rng(2), 5)
    with pytest.raises(PreprocessError, match="at least 12 finite points"):
        fit_pinhole(pts, np.zeros((5, 2)), HD)


def test_fit_ppd_recovers_an_exact_affine_map() -> None:
    truth = PixelsPerDegree(
        depth=(7, 7), color=(20.5, 19.5), depth_centre=(256, 212), color_centre=(970, 560)
    )
    depth = np.random.default_rng(4).uniform([0, 0], [512, 424], (100, 2))
    fitted = fit_ppd(depth, ppd_depth_to_color(depth, truth), ImageSize(width=512, height=424))
    np.testing.assert_allclose(fitted.color, truth.color)
    np.testing.assert_allclose(fitted.color_centre, truth.color_centre)


def test_fitted_projections_land_on_the_ntu_colour_pixels_of_held_out_frames(
    ntu_frames: list[list[NtuBody]],
) -> None:
    result = fit_ntu(ntu_frames, fit_fraction=0.5)
    assert (result.fit_frames, result.test_frames) == (52, 51)
    pinhole = result.errors["pinhole eq. (9), fitted: 3D joints -> colour px"]
    # The SDK's colour pixels are its own pinhole-with-distortion mapping of the same points.
    assert pinhole.points == 51 * 25
    assert pinhole.median < 0.05 and pinhole.max < 0.5
    ppd = result.errors["eq. (7)-(8), fitted: 3D joints -> K_d -> colour px"]
    # A depth-independent affine map cannot model the 5 cm baseline's parallax exactly.
    assert ppd.median < 2.0 and ppd.max < 5.0
    # Kinect v2 geometry: about 5 cm between the depth and colour cameras, along x.
    t = np.asarray(result.pinhole.depth_to_color)[:3, 3]
    assert 0.045 < t[0] < 0.06 and abs(t[1]) < 0.01 and abs(t[2]) < 0.01
    assert result.pinhole.color is not None
    assert 1000 < result.pinhole.color.fx < 1100  # Kinect v2 colour camera, ~84 degrees wide


def test_ntu_report_names_every_measured_projection(ntu_frames: list[list[NtuBody]]) -> None:
    text = ntu_projection_report(ntu_frames, SKELETON.name)
    assert text.startswith(f"{SKELETON.name}: ")
    assert "fit on 52 frames, errors on the other 51" in text
    assert text.count("median") == 6
