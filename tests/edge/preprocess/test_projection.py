"""P1 eq. (9), P2 eq. (7)-(8) and camera -> world, on hand-computed cases."""

from __future__ import annotations

import math

import numpy as np
import pytest

from edge.errors import PreprocessError
from edge.preprocess.projection import (
    camera_to_world,
    depth_pixels_to_points,
    operator_position,
    ppd_affine,
    ppd_depth_to_color,
    project_to_color,
    project_to_depth,
)
from shared.calibration import Calibration, PixelsPerDegree
from shared.skeleton import Joint


def _translation(x: float, y: float, z: float) -> list[list[float]]:
    return [[1, 0, 0, x], [0, 1, 0, y], [0, 0, 1, z], [0, 0, 0, 1]]


def _pinhole(**overrides: object) -> Calibration:
    raw: dict[str, object] = {
        "id": "cam",
        "model": "pinhole",
        "color_size": {"width": 1920, "height": 1080},
        "color": {"fx": 1000.0, "fy": 900.0, "cx": 960.0, "cy": 540.0},
        "depth_size": {"width": 512, "height": 424},
        "depth": {"fx": 365.0, "fy": 365.0, "cx": 256.0, "cy": 212.0},
    }
    raw.update(overrides)
    return Calibration.model_validate(raw)


P2_NOMINAL = PixelsPerDegree(
    depth=(7, 7), color=(22, 20), depth_centre=(256, 212), color_centre=(960, 540)
)


def test_pinhole_projects_as_k_times_x_over_z() -> None:
    px = project_to_color(np.array([[0.0, 0.0, 2.0], [0.5, -0.2, 2.0]]), _pinhole())
    np.testing.assert_allclose(px, [[960, 540], [960 + 1000 * 0.25, 540 - 900 * 0.1]])


def test_depth_to_color_translation_shifts_by_f_t_over_z() -> None:
    cal = _pinhole(depth_to_color=_translation(0.05, 0.0, 0.0))
    px = project_to_color(np.array([0.0, 0.0, 4.0]), cal)
    np.testing.assert_allclose(px, [960 + 1000 * 0.05 / 4.0, 540])


def test_distortion_moves_an_off_axis_point_by_the_opencv_radial_term() -> None:
    cal = _pinhole(
        color={"fx": 1000, "fy": 1000, "cx": 0, "cy": 0, "distortion": [0.1, 0, 0, 0, 0]}
    )
    # x/z = 0.5, r^2 = 0.25: radial factor 1 + 0.1 * 0.25.
    np.testing.assert_allclose(project_to_color(np.array([1.0, 0.0, 2.0]), cal), [512.5, 0.0])


def test_kinect_v2_axes_put_positive_y_above_the_centre() -> None:
    cal = _pinhole(camera_axes="kinect_v2")
    px = project_to_color(np.array([0.5, 0.2, 2.0]), cal)
    np.testing.assert_allclose(px, [960 + 250, 540 - 90])


def test_points_behind_the_camera_or_non_finite_give_nan_pixels() -> None:
    pts = np.array([[[0, 0, -1.0], [0, 0, 0.0]], [[np.nan, 0, 2.0], [0, 0, 2.0]]])
    px = project_to_color(pts, _pinhole())
    assert px.shape == (2, 2, 2)
    assert np.isnan(px[0]).all() and np.isnan(px[1, 0]).all()
    np.testing.assert_allclose(px[1, 1], [960, 540])


def test_wrong_point_shape_is_refused() -> None:
    with pytest.raises(PreprocessError, match=r"\(\.\.\., 3\)"):
        project_to_color(np.zeros((25, 2)), _pinhole())


def test_depth_back_projection_inverts_depth_projection_with_distortion() -> None:
    cal = _pinhole(
        camera_axes="kinect_v2",
        depth={"fx": 365, "fy": 366, "cx": 256, "cy": 208, "distortion": [0.09, -0.27, 0, 0, 0.1]},
    )
    rng = np.random.default_rng(3)
    pts = np.column_stack([rng.uniform(-1, 1, 50), rng.uniform(-1, 1, 50), rng.uniform(1, 5, 50)])
    back = depth_pixels_to_points(project_to_depth(pts, cal), pts[:, 2], cal)
    np.testing.assert_allclose(back, pts, atol=1e-6)


def test_p2_centred_reading_maps_centre_to_centre_and_one_degree_to_pd_pixels() -> None:
    px = ppd_depth_to_color(np.array([[256, 212], [263, 219], [249, 205]]), P2_NOMINAL)
    np.testing.assert_allclose(px, [[960, 540], [982, 560], [938, 520]])


def test_p2_equation_as_printed_does_not_map_the_depth_centre_to_the_colour_centre() -> None:
    slope, offset = ppd_affine(P2_NOMINAL, reading="as_written")
    np.testing.assert_allclose(slope, [22 / 7, 20 / 7])
    # offset = C_rgb / PD_rgb - C_d / PD_d (degrees, added to pixels).
    np.testing.assert_allclose(offset, [960 / 22 - 256 / 7, 540 / 20 - 212 / 7])
    centre = np.array([256, 212]) * slope + offset
    assert abs(centre[0] - 960) > 100


def test_ppd_calibration_takes_joints_through_depth_intrinsics_then_eq_7_8() -> None:
    cal = Calibration.model_validate(
        {
            "id": "p2",
            "model": "kinect_v2_ppd",
            "color_size": {"width": 1920, "height": 1080},
            "depth_size": {"width": 512, "height": 424},
            "depth": {"fx": 365.0, "fy": 365.0, "cx": 256.0, "cy": 212.0},
            "ppd": P2_NOMINAL.model_dump(),
        }
    )
    # 0.2 m right at 3.65 m: 20 depth pixels right of centre, then 20 * 22 / 7 colour pixels.
    np.testing.assert_allclose(
        project_to_color(np.array([0.2, 0, 3.65]), cal), [960 + 440 / 7, 540]
    )


def test_camera_to_world_applies_rotation_then_translation() -> None:
    c, s = math.cos(math.pi / 2), math.sin(math.pi / 2)
    cal = _pinhole(
        world_from_camera=[[c, -s, 0, 1.0], [s, c, 0, 2.0], [0, 0, 1, 0.5], [0, 0, 0, 1]]
    )
    np.testing.assert_allclose(
        camera_to_world(np.array([1.0, 0.0, 3.0]), cal), [1, 3, 3.5], atol=1e-12
    )


def test_operator_position_is_spine_base_when_tracked_else_torso_mean_else_none() -> None:
    cal = _pinhole(world_from_camera=_translation(10, 0, 0))
    joints = np.zeros((25, 3))
    joints[Joint.SPINE_BASE] = [0.1, 0.2, 3.0]
    joints[Joint.SPINE_MID] = [0.3, 0.6, 3.0]
    tracked = np.full(25, 2, dtype=np.uint8)
    np.testing.assert_allclose(operator_position(joints, tracked, cal), [10.1, 0.2, 3.0])
    tracked[:] = 0
    tracked[Joint.SPINE_BASE] = 1  # inferred: not trusted alone, averaged with the torso
    tracked[Joint.SPINE_MID] = 1
    np.testing.assert_allclose(operator_position(joints, tracked, cal), [10.2, 0.4, 3.0])
    tracked[:] = 0
    assert operator_position(joints, tracked, cal) is None
