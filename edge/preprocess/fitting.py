"""Fitting a calibration from 3D joints and their image pixels, and measuring it.

A Kinect v2 ``.skeleton`` file carries, per joint, the camera-space point, its depth-image
pixel and its colour-image pixel (the SDK's own mapping). That is enough to fit

- the colour pinhole of P1 eq. (9): ``K_c``, distortion and ``T_c T_d^-1`` (``fit_pinhole``,
  ``cv2.calibrateCamera`` on the non-planar point cloud of many frames treated as one view,
  started from an intrinsic guess);
- the depth intrinsics ``K_d`` the same way (the joints are in the depth camera's frame);
- P2 eq. (7)-(8)'s pixels-per-degree model, depth pixels -> colour pixels (``fit_ppd``,
  linear least squares per axis).

``ntu_projection_report`` fits on the first part of a clip and reports the pixel errors on
the rest (``hrc calibrate ntu FILE.skeleton`` reads the file and prints it; the numbers are in
``docs/preprocessing.md``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal, cast

import cv2
import numpy as np

from edge.errors import PreprocessError
from edge.preprocess.projection import (
    axes_matrix,
    ppd_affine,
    ppd_depth_to_color,
    project_to_color,
    project_to_depth,
)
from shared.calibration import (
    P2_DEPTH_PPD,
    Calibration,
    ImageSize,
    Intrinsics,
    Matrix4,
    PixelsPerDegree,
)

__all__ = [
    "DistortionModel",
    "ErrorStats",
    "NtuFit",
    "PinholeFit",
    "fit_ntu",
    "fit_pinhole",
    "fit_ppd",
    "ntu_projection_report",
    "pixel_errors",
]

#: Which distortion terms are fitted. ``k1k2p1p2`` is the default: the NTU joints cover only
#: the middle of the image, where a free ``k3`` fits noise and extrapolates badly.
DistortionModel = Literal["none", "k1k2", "k1k2p1p2", "full"]
_DISTORTION_FLAGS = {
    "none": cv2.CALIB_FIX_K1 | cv2.CALIB_FIX_K2 | cv2.CALIB_FIX_K3 | cv2.CALIB_ZERO_TANGENT_DIST,
    "k1k2": cv2.CALIB_FIX_K3 | cv2.CALIB_ZERO_TANGENT_DIST,
    "k1k2p1p2": cv2.CALIB_FIX_K3,
    "full": 0,
}
#: calibrateCamera needs a few more points than its 4 + 5 intrinsics and 6 pose unknowns.
_MIN_POINTS = 12


@dataclass(frozen=True)
class PinholeFit:
    """A fitted pinhole: intrinsics, the transform points -> camera, RMS pixel error of the fit."""

    intrinsics: Intrinsics
    transform: Matrix4
    rms_px: float
    points: int


@dataclass(frozen=True)
class ErrorStats:
    """Euclidean pixel errors over a set of points."""

    median: float
    p95: float
    max: float
    points: int

    def __str__(self) -> str:
        return (
            f"median {self.median:.4f} px, p95 {self.p95:.4f} px, max {self.max:.4f} px "
            f"({self.points} points)"
        )


def pixel_errors(predicted: np.ndarray, truth: np.ndarray) -> ErrorStats:
    """Distances between predicted and true pixels; raises if any prediction is missing."""
    p = np.asarray(predicted, dtype=np.float64).reshape(-1, 2)
    t = np.asarray(truth, dtype=np.float64).reshape(-1, 2)
    if p.shape != t.shape or p.shape[0] == 0:
        raise PreprocessError(f"pixel_errors: got {p.shape} predictions for {t.shape} truths")
    if not np.isfinite(p).all():
        raise PreprocessError(f"pixel_errors: {int((~np.isfinite(p)).any(axis=1).sum())} NaN")
    e = np.linalg.norm(p - t, axis=1)
    return ErrorStats(float(np.median(e)), float(np.percentile(e, 95)), float(e.max()), int(e.size))


def _pairs(points: np.ndarray, pixels: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    q = np.asarray(pixels, dtype=np.float64).reshape(-1, 2)
    if p.shape[0] != q.shape[0]:
        raise PreprocessError(f"got {p.shape[0]} points but {q.shape[0]} pixels")
    ok = np.isfinite(p).all(axis=1) & np.isfinite(q).all(axis=1) & (p[:, 2] > 0)
    if int(ok.sum()) < _MIN_POINTS:
        raise PreprocessError(
            f"a fit needs at least {_MIN_POINTS} finite points in front of the camera, "
            f"got {int(ok.sum())}"
        )
    return p[ok], q[ok]


def fit_pinhole(
    points: np.ndarray,
    pixels: np.ndarray,
    image_size: ImageSize,
    *,
    camera_axes: Literal["opencv", "kinect_v2"] = "opencv",
    distortion: DistortionModel = "k1k2p1p2",
    initial: Intrinsics | None = None,
) -> PinholeFit:
    """Fit ``K``, distortion and the rigid transform taking ``points`` to the camera.

    ``points`` (..., 3) in the joints' camera space, ``pixels`` (..., 2) their image pixels;
    non-finite pairs and points with ``z <= 0`` are left out. The points must not be
    coplanar (a person over many frames is not). ``initial`` defaults to ``f = max(w, h)``
    (about 90 degrees across the wider side) and the image centre; the fit is insensitive to
    it on the NTU data (f0 = 500 .. 3000 give the same result).
    """
    p, q = _pairs(points, pixels)
    p = p @ axes_matrix(camera_axes).T
    w, h = image_size.width, image_size.height
    k0 = (initial or Intrinsics(fx=max(w, h), fy=max(w, h), cx=w / 2, cy=h / 2)).matrix()
    d0 = np.zeros(5) if initial is None else initial.distortion_array()
    flags = cv2.CALIB_USE_INTRINSIC_GUESS | _DISTORTION_FLAGS[distortion]
    try:
        rms, k, dist, rvecs, tvecs = cv2.calibrateCamera(
            [p.astype(np.float32)], [q.astype(np.float32)], (w, h), k0, d0, flags=flags
        )
    except cv2.error as exc:
        raise PreprocessError(f"cv2.calibrateCamera failed on {p.shape[0]} points: {exc}") from exc
    r, _ = cv2.Rodrigues(rvecs[0])
    transform = np.eye(4)
    transform[:3, :3] = r
    transform[:3, 3] = np.asarray(tvecs[0]).ravel()
    d = np.asarray(dist, dtype=np.float64).ravel()[:5]
    intrinsics = Intrinsics(
        fx=float(k[0, 0]),
        fy=float(k[1, 1]),
        cx=float(k[0, 2]),
        cy=float(k[1, 2]),
        distortion=(float(d[0]), float(d[1]), float(d[2]), float(d[3]), float(d[4])),
    )
    as_tuple = cast("Matrix4", tuple(tuple(float(v) for v in row) for row in transform))
    return PinholeFit(intrinsics, as_tuple, float(rms), int(p.shape[0]))


def fit_ppd(
    depth_px: np.ndarray,
    color_px: np.ndarray,
    depth_size: ImageSize,
    *,
    depth_ppd: tuple[float, float] = P2_DEPTH_PPD,
) -> PixelsPerDegree:
    """Fit P2 eq. (7)-(8) (centred reading) from depth pixels and their colour pixels.

    The model is affine per axis, ``colour = slope * depth + offset``, so only two numbers
    per axis are identifiable. We keep P2's depth pixels-per-degree and the depth image's
    centre, and fit the colour pixels-per-degree (``slope * PD_d``) and the colour pixel the
    depth centre maps to (``C_rgb``, which absorbs the depth-colour baseline at the clip's
    distance, so it is not the geometric image centre).
    """
    d, c = (np.asarray(a, dtype=np.float64).reshape(-1, 2) for a in (depth_px, color_px))
    if d.shape != c.shape:
        raise PreprocessError(f"got {d.shape[0]} depth pixels but {c.shape[0]} colour pixels")
    ok = np.isfinite(d).all(axis=1) & np.isfinite(c).all(axis=1)
    if int(ok.sum()) < 2 or np.ptp(d[ok], axis=0).min() <= 0:
        raise PreprocessError("fit_ppd needs at least two distinct finite pixel pairs")
    centre = (depth_size.width / 2, depth_size.height / 2)
    slopes, centres = [], []
    for axis in (0, 1):
        a = np.stack([d[ok, axis], np.ones(int(ok.sum()))], axis=1)
        (slope, offset), *_ = np.linalg.lstsq(a, c[ok, axis], rcond=None)
        slopes.append(float(slope) * depth_ppd[axis])
        centres.append(float(offset + slope * centre[axis]))
    return PixelsPerDegree(
        depth=depth_ppd,
        color=(slopes[0], slopes[1]),
        depth_centre=centre,
        color_centre=(centres[0], centres[1]),
    )


@dataclass(frozen=True)
class NtuFit:
    """Both calibrations fitted on one NTU clip, and their held-out errors (px)."""

    pinhole: Calibration
    ppd: Calibration
    fit_frames: int
    test_frames: int
    errors: dict[str, ErrorStats]


def _stack(frames: Sequence[Sequence[object]], attr: str) -> np.ndarray:
    return np.concatenate([np.asarray(getattr(b, attr)) for f in frames for b in f])


def fit_ntu(
    frames: Sequence[Sequence[object]],
    *,
    fit_fraction: float = 0.5,
    calibration_id: str = "ntu-fit",
    color_size: ImageSize = ImageSize(width=1920, height=1080),
    depth_size: ImageSize = ImageSize(width=512, height=424),
) -> NtuFit:
    """Fit on the first ``fit_fraction`` of the frames, measure on the rest.

    ``frames`` are ``edge.sources.ntu.read_ntu_skeleton``'s output (bodies with ``joints``,
    ``depth_px``, ``color_px``). Every joint is used whatever its tracking state: the SDK
    maps inferred joints with the same projection.
    """
    if not 0 < fit_fraction < 1:
        raise PreprocessError(f"fit_fraction: expected a number in (0, 1), got {fit_fraction}")
    cut = math.ceil(len(frames) * fit_fraction)
    fit, test = frames[:cut], frames[cut:]
    if not any(fit) or not any(test):
        raise PreprocessError(f"need bodies in both parts, got {len(fit)} + {len(test)} frames")
    color = fit_pinhole(
        _stack(fit, "joints"), _stack(fit, "color_px"), color_size, camera_axes="kinect_v2"
    )
    depth = fit_pinhole(
        _stack(fit, "joints"), _stack(fit, "depth_px"), depth_size, camera_axes="kinect_v2"
    )
    ppd = fit_ppd(_stack(fit, "depth_px"), _stack(fit, "color_px"), depth_size)
    common = {"camera_axes": "kinect_v2", "color_size": color_size, "depth_size": depth_size}
    pinhole_cal = Calibration(
        id=calibration_id,
        model="pinhole",
        color=color.intrinsics,
        depth=depth.intrinsics,
        depth_to_color=color.transform,
        **common,
    )
    ppd_cal = Calibration(
        id=calibration_id + "-ppd",
        model="kinect_v2_ppd",
        depth=depth.intrinsics,
        ppd=ppd,
        **common,
    )
    joints, d_px, c_px = (_stack(test, a) for a in ("joints", "depth_px", "color_px"))
    nominal = PixelsPerDegree.p2(depth_size, color_size)
    slope, offset = ppd_affine(nominal, reading="as_written")
    errors = {
        "pinhole eq. (9), fitted: 3D joints -> colour px": pixel_errors(
            project_to_color(joints, pinhole_cal), c_px
        ),
        "depth pinhole K_d, fitted: 3D joints -> depth px": pixel_errors(
            project_to_depth(joints, pinhole_cal), d_px
        ),
        "eq. (7)-(8), fitted: depth px -> colour px": pixel_errors(
            ppd_depth_to_color(d_px, ppd), c_px
        ),
        "eq. (7)-(8), fitted: 3D joints -> K_d -> colour px": pixel_errors(
            project_to_color(joints, ppd_cal), c_px
        ),
        "eq. (7)-(8), P2's 7x7 / 22x20 and image centres: depth px -> colour px": pixel_errors(
            ppd_depth_to_color(d_px, nominal), c_px
        ),
        "eq. (7)-(8) as printed, P2's values: depth px -> colour px": pixel_errors(
            d_px * slope + offset, c_px
        ),
    }
    return NtuFit(pinhole_cal, ppd_cal, len(fit), len(test), errors)


def ntu_projection_report(
    frames: Sequence[Sequence[object]], name: str, *, fit_fraction: float = 0.5
) -> str:
    """Fit both models on an NTU clip's frames (as ``edge.sources.ntu.read_ntu_skeleton``
    reads them; ``name`` heads the report) and describe the held-out errors."""
    result = fit_ntu(frames, fit_fraction=fit_fraction)
    c, d = result.pinhole.color, result.pinhole.depth
    t = np.asarray(result.pinhole.depth_to_color)
    ppd = result.ppd.ppd
    if c is None or d is None or ppd is None:  # fit_ntu always sets them
        raise PreprocessError("fit_ntu returned a calibration without its parameters")
    angle = math.degrees(math.acos(max(-1.0, min(1.0, (np.trace(t[:3, :3]) - 1) / 2))))
    lines = [
        f"{name}: fit on {result.fit_frames} frames, errors on the other {result.test_frames}",
        f"  K_c fx {c.fx:.2f} fy {c.fy:.2f} cx {c.cx:.2f} cy {c.cy:.2f} "
        f"dist {[round(v, 4) for v in c.distortion]}",
        f"  T_c T_d^-1: t {np.round(t[:3, 3], 4).tolist()} m, rotation {angle:.3f} deg",
        f"  K_d fx {d.fx:.2f} fy {d.fy:.2f} cx {d.cx:.2f} cy {d.cy:.2f}",
        f"  PD_rgb fitted {ppd.color[0]:.3f} x {ppd.color[1]:.3f} (P2: 22 x 20), "
        f"C_rgb {ppd.color_centre[0]:.1f}, {ppd.color_centre[1]:.1f}",
    ]
    lines += [f"  {name}: {stats}" for name, stats in result.errors.items()]
    return "\n".join(lines)
