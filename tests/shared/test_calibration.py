"""The Calibration wire message: round trip through JSON and refusal of bad parameters."""

from __future__ import annotations

import json
import math
from typing import Any

import numpy as np
import pytest
from pydantic import ValidationError

from shared.calibration import (
    IDENTITY_4X4,
    Calibration,
    ImageSize,
    PixelsPerDegree,
    check_rigid_transform,
)


def _rotation_z(deg: float) -> list[list[float]]:
    c, s = math.cos(math.radians(deg)), math.sin(math.radians(deg))
    return [[c, -s, 0.0, 0.1], [s, c, 0.0, -0.2], [0.0, 0.0, 1.0, 3.0], [0.0, 0.0, 0.0, 1.0]]


def _pinhole() -> dict[str, Any]:
    return {
        "id": "cell1.cam0",
        "model": "pinhole",
        "camera_axes": "kinect_v2",
        "color_size": {"width": 1920, "height": 1080},
        "color": {
            "fx": 1057.3,
            "fy": 1055.9,
            "cx": 961.1,
            "cy": 563.7,
            "distortion": [0.02, -0.01, -0.001, -0.002, 0.0],
        },
        "depth_to_color": _rotation_z(0.25),
        "world_from_camera": _rotation_z(90.0),
    }


def _ppd() -> dict[str, Any]:
    return {
        "id": "p2-kinect",
        "model": "kinect_v2_ppd",
        "camera_axes": "kinect_v2",
        "color_size": {"width": 1920, "height": 1080},
        "depth_size": {"width": 512, "height": 424},
        "depth": {"fx": 365.5, "fy": 365.5, "cx": 256.3, "cy": 208.5},
        "ppd": {
            "depth": [7, 7],
            "color": [22, 20],
            "depth_centre": [256, 212],
            "color_centre": [960, 540],
        },
    }


@pytest.mark.parametrize("raw", [_pinhole(), _ppd()], ids=["pinhole", "kinect_v2_ppd"])
def test_calibration_round_trips_through_json_mode_dump(raw: dict[str, Any]) -> None:
    cal = Calibration.model_validate(raw)
    dumped = cal.model_dump(mode="json")
    # The wire codec sends this: it must be plain JSON (lists, numbers, strings, null).
    text = json.dumps(dumped, allow_nan=False)
    again = Calibration.model_validate(json.loads(text))
    assert again == cal
    assert isinstance(dumped["depth_to_color"], list)
    assert isinstance(dumped["depth_to_color"][0], list)


def test_pinhole_gives_numpy_views_of_its_parameters() -> None:
    cal = Calibration.model_validate(_pinhole())
    assert cal.color is not None
    np.testing.assert_allclose(
        cal.color.matrix(), [[1057.3, 0, 961.1], [0, 1055.9, 563.7], [0, 0, 1]]
    )
    np.testing.assert_allclose(cal.depth_to_color_array(), _rotation_z(0.25))
    np.testing.assert_allclose(cal.world_from_camera_array()[:3, 3], [0.1, -0.2, 3.0])


def test_defaults_are_identity_extrinsics_and_no_distortion() -> None:
    raw = _pinhole()
    del raw["depth_to_color"], raw["world_from_camera"], raw["color"]["distortion"]
    cal = Calibration.model_validate(raw)
    assert cal.depth_to_color == IDENTITY_4X4
    assert cal.world_from_camera == IDENTITY_4X4
    assert cal.color is not None and cal.color.distortion == (0.0,) * 5


def test_calibration_is_frozen() -> None:
    cal = Calibration.model_validate(_pinhole())
    with pytest.raises(ValidationError):
        cal.id = "other"  # type: ignore[misc]


def _set(raw: dict[str, Any], path: str, value: Any) -> dict[str, Any]:
    node = raw
    *parents, leaf = path.split(".")
    for key in parents:
        node = node[key]
    node[leaf] = value
    return raw


@pytest.mark.parametrize(
    ("path", "value", "message"),
    [
        ("color.fx", 0.0, "greater than 0"),
        ("color.fy", -5.0, "greater than 0"),
        ("color.cx", float("nan"), "finite"),
        ("color.distortion", [0.0, float("inf"), 0.0, 0.0, 0.0], "finite"),
        ("color.distortion", [0.0, 0.0, 0.0, 0.0], r"color\.distortion\.4\s+Field required"),
        ("color_size.width", 0, "greater than 0"),
        ("model", "fisheye", "'pinhole' or 'kinect_v2_ppd'"),
        ("camera_axes", "ros", "'opencv' or 'kinect_v2'"),
        ("id", "", "at least 1"),
        ("id", "a b", "pattern"),
        ("extra_field", 1, "Extra inputs are not permitted"),
        (
            "depth_to_color",
            [[1, 0, 0, 0], [0, -1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]],
            "determinant",
        ),
        ("depth_to_color", [[2, 0, 0, 0], [0, 2, 0, 0], [0, 0, 2, 0], [0, 0, 0, 1]], "orthonormal"),
        (
            "world_from_camera",
            [[1, 0.01, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]],
            "orthonormal",
        ),
        ("world_from_camera", [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 1, 1]], "last row"),
        (
            "world_from_camera",
            [[1, 0, 0], [0, 1, 0], [0, 0, 1]],
            r"world_from_camera\.3\s+Field required",
        ),
        (
            "world_from_camera",
            [[1, 0, 0, float("nan")], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]],
            "finite",
        ),
    ],
)
def test_bad_parameters_are_refused_with_a_message_naming_them(
    path: str, value: Any, message: str
) -> None:
    raw = _set(_pinhole(), path, value)
    with pytest.raises(ValidationError, match=message):
        Calibration.model_validate(raw)


def test_pinhole_without_colour_intrinsics_is_refused() -> None:
    raw = _pinhole()
    del raw["color"]
    with pytest.raises(ValidationError, match="needs the colour intrinsics"):
        Calibration.model_validate(raw)


@pytest.mark.parametrize("missing", ["ppd", "depth", "depth_size"])
def test_ppd_model_without_its_parameters_is_refused(missing: str) -> None:
    raw = _ppd()
    del raw[missing]
    with pytest.raises(ValidationError, match=missing):
        Calibration.model_validate(raw)


def test_non_positive_pixels_per_degree_are_refused() -> None:
    raw = _set(_ppd(), "ppd.color", [22, 0])
    with pytest.raises(ValidationError, match="pixels per degree must be positive"):
        Calibration.model_validate(raw)


def test_rotation_tolerance_accepts_six_decimal_matrices() -> None:
    rounded = [[round(v, 6) for v in row] for row in _rotation_z(33.0)]
    check_rigid_transform(tuple(tuple(r) for r in rounded))  # type: ignore[arg-type]
    raw = _set(_pinhole(), "world_from_camera", rounded)
    assert Calibration.model_validate(raw).world_from_camera[0][0] == rounded[0][0]


def test_p2_pixels_per_degree_are_seven_by_seven_and_22_by_20_at_the_image_centres() -> None:
    ppd = PixelsPerDegree.p2(ImageSize(width=512, height=424), ImageSize(width=1920, height=1080))
    assert (ppd.depth, ppd.color) == ((7, 7), (22, 20))
    assert (ppd.depth_centre, ppd.color_centre) == ((256, 212), (960, 540))


def test_a_robot_calibration_file_loads_and_a_bad_one_says_why(tmp_path):
    from shared.calibration import IDENTITY_4X4, RobotCalibration, load_robot_calibration

    good = {"robot_id": "panda", "model": "panda", "calibration_id": "base-1",
            "world_from_robot_base": [list(r) for r in IDENTITY_4X4]}  # fmt: skip
    path = tmp_path / "panda.json"
    path.write_text(json.dumps(good))
    assert load_robot_calibration(path) == RobotCalibration.model_validate(good)
    yaml_path = tmp_path / "panda.yaml"
    yaml_path.write_text(
        "robot_id: panda\nmodel: panda\ncalibration_id: base-1\nworld_from_robot_base:\n"
        + "".join(f"  - {list(r)}\n" for r in IDENTITY_4X4)
    )
    assert load_robot_calibration(yaml_path).robot_id == "panda"
    bad = tmp_path / "bad.json"
    bad.write_text(
        json.dumps(
            {
                **good,
                "world_from_robot_base": [[2, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]],
            }
        )
    )
    with pytest.raises(ValueError, match=r"bad\.json.*orthonormal"):
        load_robot_calibration(bad)
    (tmp_path / "junk.json").write_text("{")
    with pytest.raises(ValueError, match="not JSON"):
        load_robot_calibration(tmp_path / "junk.json")
    with pytest.raises(ValueError, match="cannot read"):
        load_robot_calibration(tmp_path / "missing.json")
