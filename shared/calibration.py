"""Camera calibration, a wire message of its own (DESIGN.md section 6).

A camera node publishes one ``Calibration`` per camera; frames name it by ``calibration_id``.
Two projection models:

``pinhole``
    P1 eq. (9), ``P_uv = K_c T_c T_d^-1 P_d``: a point ``P_d`` in the depth camera's frame
    (where the skeleton's 3D joints are) goes through ``depth_to_color`` (``T_c T_d^-1``), then
    the colour camera's intrinsics ``color`` (``K_c``) with OpenCV's distortion
    ``(k1, k2, p1, p2, k3)``.
``kinect_v2_ppd``
    P2 eq. (7)-(8), the Kinect v2 pixels-per-degree model: a depth-image pixel maps to a
    colour-image pixel by scaling its angle from the depth image's centre. 3D joints first go
    to depth pixels through the depth intrinsics ``depth`` (no extrinsics: the joints are in
    the depth camera's frame), so ``depth`` is required for this model.

``camera_axes`` says how the joints' camera space is oriented. ``opencv``: x right, y down,
z forward in the (unmirrored) image, as Azure Kinect and OpenCV. ``kinect_v2``: the Kinect v2
SDK camera space (x to the sensor's left, y up, z forward) with the SDK's mirrored images;
seen from the images this is the reflection ``(x, y, z) -> (x, -y, z)``, which no rotation
can express, so it is stated here instead of hidden in an improper ``depth_to_color``.

``world_from_camera`` maps points in the joints' own camera space (as they arrive, before
any axis change) to the world frame of P1's ``O_b = T_b O_w``: ``p_w = R p + t``.

Everything is JSON-friendly (numbers, tuples that dump as lists): the wire codec sends
``model_dump(mode="json")`` and reads back with ``model_validate``. Numbers must be finite,
focal lengths and image sizes positive, rotations proper (orthonormal within ``ROTATION_TOL``,
determinant +1) with a last row ``0 0 0 1``.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Literal

import numpy as np
from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    ValidationError,
    ValidationInfo,
    field_validator,
    model_validator,
)

__all__ = [
    "IDENTITY_4X4",
    "P2_COLOR_PPD",
    "P2_DEPTH_PPD",
    "ROTATION_TOL",
    "Calibration",
    "ImageSize",
    "Intrinsics",
    "Matrix4",
    "PixelsPerDegree",
    "RobotCalibration",
    "check_rigid_transform",
    "load_robot_calibration",
]

#: Largest tolerated ``max |R^T R - I|`` and ``|det R - 1|``: loose enough for matrices typed
#: with 6 decimals, tight enough to refuse a scaled or sheared matrix.
ROTATION_TOL = 1e-5

#: P2 2.6.1: "pixels per degree for depth and RGB images, respectively equal to 7x7 and 22x20".
P2_DEPTH_PPD = (7.0, 7.0)
P2_COLOR_PPD = (22.0, 20.0)

Row4 = tuple[float, float, float, float]
Matrix4 = tuple[Row4, Row4, Row4, Row4]
IDENTITY_4X4: Matrix4 = (
    (1.0, 0.0, 0.0, 0.0),
    (0.0, 1.0, 0.0, 0.0),
    (0.0, 0.0, 1.0, 0.0),
    (0.0, 0.0, 0.0, 1.0),
)


def check_rigid_transform(matrix: Matrix4, what: str = "transform") -> Matrix4:
    """Return ``matrix`` if it is a rigid 4x4 transform ``[R t; 0 0 0 1]``, else ValueError."""
    m = np.asarray(matrix, dtype=np.float64)
    if m.shape != (4, 4):
        raise ValueError(f"{what}: expected a 4x4 matrix, got shape {m.shape}")
    if not np.all(np.isfinite(m)):
        raise ValueError(f"{what}: expected finite numbers, got {m.tolist()}")
    if not np.array_equal(m[3], [0.0, 0.0, 0.0, 1.0]):
        raise ValueError(f"{what}: expected the last row 0 0 0 1, got {m[3].tolist()}")
    r = m[:3, :3]
    off = float(np.abs(r.T @ r - np.eye(3)).max())
    if off > ROTATION_TOL:
        raise ValueError(
            f"{what}: the rotation part is not orthonormal (max |R^T R - I| = {off:.3g}, "
            f"tolerance {ROTATION_TOL})"
        )
    det = float(np.linalg.det(r))
    if abs(det - 1.0) > ROTATION_TOL:
        raise ValueError(
            f"{what}: the rotation part has determinant {det:.6g}, expected +1 (a reflection "
            "is not a rotation; for Kinect v2 camera space use camera_axes='kinect_v2')"
        )
    return matrix


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


class ImageSize(_Strict):
    width: int = Field(gt=0, le=65535)
    height: int = Field(gt=0, le=65535)


class Intrinsics(_Strict):
    """A pinhole camera's intrinsics ``K`` and OpenCV distortion ``(k1, k2, p1, p2, k3)``."""

    fx: float = Field(gt=0)
    fy: float = Field(gt=0)
    cx: float
    cy: float
    distortion: tuple[float, float, float, float, float] = (0.0, 0.0, 0.0, 0.0, 0.0)

    def matrix(self) -> np.ndarray:
        """``K`` as a 3x3 float64 array."""
        return np.array(
            [[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]], dtype=np.float64
        )

    def distortion_array(self) -> np.ndarray:
        return np.asarray(self.distortion, dtype=np.float64)


class PixelsPerDegree(_Strict):
    """P2 eq. (7)-(8): pixels per degree of each image, and each image's centre (pixels).

    P2's values: depth 7 x 7, RGB 22 x 20 pixels per degree; the centres are the images'.
    """

    depth: tuple[float, float] = Field(description="PD_xd, PD_yd")
    color: tuple[float, float] = Field(description="PD_xrgb, PD_yrgb")
    depth_centre: tuple[float, float] = Field(description="C_xd, C_yd")
    color_centre: tuple[float, float] = Field(description="C_xrgb, C_yrgb")

    @classmethod
    def p2(cls, depth_size: ImageSize, color_size: ImageSize) -> PixelsPerDegree:
        """P2's values (depth 7 x 7, RGB 22 x 20) with the images' centres ``(W/2, H/2)``."""
        return cls(
            depth=P2_DEPTH_PPD,
            color=P2_COLOR_PPD,
            depth_centre=(depth_size.width / 2, depth_size.height / 2),
            color_centre=(color_size.width / 2, color_size.height / 2),
        )

    @field_validator("depth", "color")
    @classmethod
    def _positive(cls, value: tuple[float, float]) -> tuple[float, float]:
        if not all(v > 0 for v in value):
            raise ValueError(f"pixels per degree must be positive, got {value}")
        return value


class Calibration(_Strict):
    """One camera's calibration; see the module docstring for the models and frames."""

    id: str = Field(min_length=1, max_length=128, pattern=r"^[A-Za-z0-9._:-]+$")
    model: Literal["pinhole", "kinect_v2_ppd"]
    camera_axes: Literal["opencv", "kinect_v2"] = "opencv"
    color_size: ImageSize
    color: Intrinsics | None = Field(default=None, description="K_c; required for pinhole")
    depth_size: ImageSize | None = None
    depth: Intrinsics | None = Field(
        default=None, description="K_d; required for kinect_v2_ppd (3D joints -> depth pixels)"
    )
    depth_to_color: Matrix4 = Field(default=IDENTITY_4X4, description="T_c T_d^-1")
    world_from_camera: Matrix4 = IDENTITY_4X4
    ppd: PixelsPerDegree | None = Field(default=None, description="required for kinect_v2_ppd")

    @field_validator("depth_to_color", "world_from_camera")
    @classmethod
    def _rigid(cls, value: Matrix4, info: ValidationInfo) -> Matrix4:
        return check_rigid_transform(value, info.field_name or "transform")

    @model_validator(mode="after")
    def _model_has_its_parameters(self) -> Calibration:
        if self.model == "pinhole" and self.color is None:
            raise ValueError("model 'pinhole' needs the colour intrinsics 'color' (K_c)")
        if self.model == "kinect_v2_ppd":
            missing = [
                name
                for name, value in (
                    ("ppd", self.ppd),
                    ("depth", self.depth),
                    ("depth_size", self.depth_size),
                )
                if value is None
            ]
            if missing:
                raise ValueError(f"model 'kinect_v2_ppd' needs {missing}")
        if self.depth is not None and self.depth_size is None:
            raise ValueError("'depth' intrinsics given without 'depth_size'")
        return self

    def depth_to_color_array(self) -> np.ndarray:
        """``T_c T_d^-1`` as a 4x4 float64 array."""
        return np.asarray(self.depth_to_color, dtype=np.float64)

    def world_from_camera_array(self) -> np.ndarray:
        return np.asarray(self.world_from_camera, dtype=np.float64)


class RobotCalibration(_Strict):
    """Where a robot arm stands in the cell: ``world_from_robot_base`` maps points in the arm's
    base frame (its first link's frame, the one forward kinematics starts from) to the world
    frame the cameras' ``world_from_camera`` map to. ``model`` names the arm's kinematics:
    ``panda`` (built in) or a name the edge resolves to a URDF from its configuration.

    The robot's stopping time and distance are the edge's configuration, not part of this.
    """

    robot_id: str = Field(min_length=1, max_length=64, pattern=r"^[A-Za-z0-9_.-]+$")
    model: str = Field(min_length=1, max_length=64, pattern=r"^[A-Za-z0-9_.-]+$")
    world_from_robot_base: Matrix4
    calibration_id: str = Field(min_length=1, max_length=128, pattern=r"^[A-Za-z0-9._:-]+$")

    @field_validator("world_from_robot_base")
    @classmethod
    def _rigid(cls, value: Matrix4) -> Matrix4:
        return check_rigid_transform(value, "world_from_robot_base")

    def world_from_robot_base_array(self) -> np.ndarray:
        return np.asarray(self.world_from_robot_base, dtype=np.float64)


def load_robot_calibration(path: str | Path) -> RobotCalibration:
    """A ``RobotCalibration`` from a JSON file (or YAML, ``.yaml``/``.yml``, with pyyaml
    installed): an object of its four fields. ``ValueError`` naming the file otherwise."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ValueError(f"robot calibration {path}: cannot read it ({exc})") from None
    try:
        if path.suffix.lower() in (".yaml", ".yml"):
            import yaml  # optional: JSON needs nothing

            data = yaml.safe_load(text)
        else:
            data = json.loads(text)
    except ImportError:
        raise ValueError(f"robot calibration {path}: YAML needs pyyaml (or give JSON)") from None
    except ValueError as exc:  # json.JSONDecodeError, yaml.YAMLError is not one: below
        raise ValueError(f"robot calibration {path}: not JSON ({exc})") from None
    except Exception as exc:  # yaml.YAMLError
        raise ValueError(f"robot calibration {path}: not YAML ({exc})") from None
    try:
        return RobotCalibration.model_validate(data)
    except ValidationError as exc:
        problems = "; ".join(
            f"{'.'.join(map(str, e['loc'])) or '(root)'}: {e['msg']}" for e in exc.errors()[:5]
        )
        raise ValueError(f"robot calibration {path}: {problems}") from None
