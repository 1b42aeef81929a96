"""A camera's pose in the cell from images of a ChArUco board at a known pose.

The separation monitor needs each camera's ``world_from_camera``. On a real cell it is
measured, not typed: a ChArUco board (a chessboard with ArUco markers in its white squares,
OpenCV's ``aruco`` module) is placed at a known pose in the robot's base frame (on a jig
bolted to the robot's table, or held by the robot's flange), the camera takes a few images,
and this module solves the pose:

1. detect the board's inner chessboard corners in each image (``cv2.aruco.CharucoDetector``;
   a corner is found only between two identified markers, so a partial view still works);
2. put each image's corners in the robot base frame through that image's
   ``base_from_board`` (the board may be moved between images to cover the view);
3. one PnP over all corners (``cv2.solvePnP``, iterative refinement from IPPE's start on the
   first image) gives ``camera_from_base`` of the colour camera's optical frame;
4. ``world_from_camera = world_from_base @ base_from_optical @ unmirror @ depth_to_color @
   axes``, i.e. in the joints' own camera space as ``shared.calibration`` defines it.

Board frame: OpenCV's, origin at the outer corner of the printed board's top-left square,
x along the printed rows (to the right), y down the printed image, z into the board (away
from a viewer of its printed face).

Kinect v2 (``camera_axes="kinect_v2"``) delivers mirrored colour images; a mirrored board
cannot be decoded (its markers are mirrored too), so images are un-mirrored first and the
intrinsics with them (``cx -> W - 1 - cx``, ``p2 -> -p2``); the un-mirroring enters the chain
above as ``diag(-1, 1, 1)``, which keeps the result a proper rotation.

Only cameras with colour intrinsics (``model="pinhole"``) can be solved: the P2
pixels-per-degree model has none.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import cv2
import numpy as np

from edge.errors import PreprocessError
from edge.preprocess.projection import axes_matrix
from shared.calibration import Calibration

__all__ = [
    "BoardView",
    "CharucoBoard",
    "ExtrinsicsResult",
    "solve_extrinsics",
    "with_world_from_camera",
]

#: Fewest corners (over all images) for a pose worth reporting: PnP needs 4, a trustworthy
#: pose many more spread over the image.
MIN_CORNERS = 12
_UNMIRROR = np.diag([-1.0, 1.0, 1.0])


@dataclass(frozen=True)
class CharucoBoard:
    """A ChArUco board: squares across and down, square and marker sides (m), dictionary."""

    squares_x: int = 7
    squares_y: int = 5
    square_m: float = 0.06
    marker_m: float = 0.045
    dictionary: str = "DICT_5X5_100"

    def __post_init__(self) -> None:
        if self.squares_x < 3 or self.squares_y < 3:
            raise PreprocessError(
                f"board: expected at least 3 x 3 squares, got {self.squares_x} x {self.squares_y}"
            )
        if not 0 < self.marker_m < self.square_m:
            raise PreprocessError(
                f"board: expected 0 < marker side < square side, got {self.marker_m} and "
                f"{self.square_m} m"
            )
        if not self.dictionary.startswith("DICT_") or not hasattr(cv2.aruco, self.dictionary):
            raise PreprocessError(f"board: unknown ArUco dictionary {self.dictionary!r}")

    @classmethod
    def parse(cls, text: str) -> CharucoBoard:
        """``"7x5:0.06:0.045:DICT_5X5_100"`` (the dictionary may be left out)."""
        parts = text.split(":")
        try:
            if len(parts) not in (3, 4):
                raise ValueError
            sx, sy = (int(v) for v in parts[0].lower().split("x"))
            square, marker = float(parts[1]), float(parts[2])
        except ValueError:
            raise PreprocessError(
                f"board: expected SXxSY:SQUARE_M:MARKER_M[:DICT], e.g. 7x5:0.06:0.045, got {text!r}"
            ) from None
        extra = {"dictionary": parts[3]} if len(parts) > 3 else {}
        return cls(sx, sy, square, marker, **extra)

    def opencv(self) -> cv2.aruco.CharucoBoard:
        dictionary = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, self.dictionary))
        return cv2.aruco.CharucoBoard(
            (self.squares_x, self.squares_y), self.square_m, self.marker_m, dictionary
        )

    @property
    def size_m(self) -> tuple[float, float]:
        return self.squares_x * self.square_m, self.squares_y * self.square_m

    def image(self, pixels_per_square: int = 100) -> np.ndarray:
        """The printable board (grey uint8, no margin): what is printed, or the twin's texture."""
        size = (self.squares_x * pixels_per_square, self.squares_y * pixels_per_square)
        return self.opencv().generateImage(size, marginSize=0, borderBits=1)


@dataclass(frozen=True)
class BoardView:
    """One image of the board and the board's pose in the robot base frame when it was taken."""

    image: np.ndarray  # (H, W, 3) RGB or (H, W) grey, uint8
    base_from_board: np.ndarray = field(default_factory=lambda: np.eye(4))


@dataclass(frozen=True)
class ExtrinsicsResult:
    """The solved pose and how well it fits."""

    world_from_camera: np.ndarray  # joints' camera space -> world (what Calibration carries)
    base_from_optical: np.ndarray  # the colour camera's OpenCV frame -> robot base
    corners: tuple[int, ...]  # corners found per image
    rms_px: float  # reprojection error over all corners
    max_px: float

    def summary(self) -> str:
        t = self.world_from_camera[:3, 3]
        return (
            f"{sum(self.corners)} corners in {len(self.corners)} images "
            f"({', '.join(map(str, self.corners))}); reprojection rms {self.rms_px:.2f} px, "
            f"max {self.max_px:.2f} px; camera at world ({t[0]:.3f}, {t[1]:.3f}, {t[2]:.3f}) m"
        )


def _rigid(m: np.ndarray, what: str) -> np.ndarray:
    a = np.asarray(m, dtype=np.float64)
    if a.shape != (4, 4) or not np.all(np.isfinite(a)):
        raise PreprocessError(f"{what}: expected a finite 4x4 matrix, got shape {a.shape}")
    r = a[:3, :3]
    if np.abs(r.T @ r - np.eye(3)).max() > 1e-5 or abs(np.linalg.det(r) - 1) > 1e-5:
        raise PreprocessError(f"{what}: the rotation part is not a proper rotation")
    return a


def _grey(image: np.ndarray) -> np.ndarray:
    a = np.asarray(image)
    if a.dtype != np.uint8 or a.ndim not in (2, 3) or (a.ndim == 3 and a.shape[2] != 3):
        raise PreprocessError(f"image: expected (H, W) or (H, W, 3) uint8, got {a.shape} {a.dtype}")
    return a if a.ndim == 2 else cv2.cvtColor(a, cv2.COLOR_RGB2GRAY)


def solve_extrinsics(
    views: Sequence[BoardView],
    board: CharucoBoard,
    calibration: Calibration,
    world_from_base: np.ndarray | None = None,
) -> ExtrinsicsResult:
    """The camera's ``world_from_camera`` from images of ``board`` (see the module doc)."""
    if calibration.model != "pinhole" or calibration.color is None:
        raise PreprocessError(
            f"calibration {calibration.id!r}: extrinsics need colour intrinsics (model "
            f"'pinhole'), got model {calibration.model!r}"
        )
    if not views:
        raise PreprocessError("extrinsics: no images")
    world_base = (
        np.eye(4) if world_from_base is None else _rigid(world_from_base, "world_from_base")
    )
    mirrored = calibration.camera_axes == "kinect_v2"
    size = calibration.color_size
    intr = calibration.color
    K = intr.matrix()
    dist = intr.distortion_array().copy()
    if mirrored:
        K[0, 2] = (size.width - 1) - K[0, 2]
        dist[3] = -dist[3]
    detector = cv2.aruco.CharucoDetector(board.opencv())
    cv_board = board.opencv()
    objects, pixels, counts = [], [], []
    for k, view in enumerate(views):
        grey = _grey(view.image)
        if grey.shape != (size.height, size.width):
            raise PreprocessError(
                f"image {k}: expected {size.width}x{size.height} (the calibration's colour "
                f"size), got {grey.shape[1]}x{grey.shape[0]}"
            )
        if mirrored:
            grey = np.ascontiguousarray(grey[:, ::-1])
        corners, ids, _, _ = detector.detectBoard(grey)
        n = 0 if ids is None else len(ids)
        counts.append(n)
        if n < 4:
            continue
        obj, img = cv_board.matchImagePoints(corners, ids)
        base_board = _rigid(view.base_from_board, f"image {k}: base_from_board")
        obj = obj.reshape(-1, 3) @ base_board[:3, :3].T + base_board[:3, 3]
        objects.append(obj)
        pixels.append(img.reshape(-1, 2))
    if sum(counts) < MIN_CORNERS or not objects:
        raise PreprocessError(
            f"extrinsics: found {sum(counts)} board corners in {len(views)} images (per image "
            f"{counts}), need at least {MIN_CORNERS}: is the board {board.squares_x}x"
            f"{board.squares_y} {board.dictionary} in view and lit?"
        )
    obj = np.concatenate(objects).astype(np.float64)
    img = np.concatenate(pixels).astype(np.float64)
    # The corners are coplanar only when every image has the board at one pose: then IPPE
    # (exact for planes) gives the start; the iterative refinement handles both cases.
    ok, rvec, tvec = cv2.solvePnP(objects[0], pixels[0], K, dist, flags=cv2.SOLVEPNP_IPPE)
    if not ok:
        raise PreprocessError("extrinsics: PnP found no pose")
    ok, rvec, tvec = cv2.solvePnP(
        obj, img, K, dist, rvec, tvec, useExtrinsicGuess=True, flags=cv2.SOLVEPNP_ITERATIVE
    )
    if not ok:
        raise PreprocessError("extrinsics: PnP refinement failed")
    projected, _ = cv2.projectPoints(obj, rvec, tvec, K, dist)
    err = np.linalg.norm(projected.reshape(-1, 2) - img, axis=1)
    optical_from_base = np.eye(4)
    optical_from_base[:3, :3] = cv2.Rodrigues(rvec)[0]
    optical_from_base[:3, 3] = tvec.ravel()
    base_from_optical = np.linalg.inv(optical_from_base)
    # joints' space -> (axes) -> depth camera, OpenCV axes -> (depth_to_color) -> colour
    # optical frame of the delivered image -> (unmirror) -> the true optical frame.
    chain = np.eye(4)
    chain[:3, :3] = axes_matrix(calibration.camera_axes)
    chain = calibration.depth_to_color_array() @ chain
    if mirrored:
        unmirror = np.eye(4)
        unmirror[:3, :3] = _UNMIRROR
        chain = unmirror @ chain
    world_from_camera = world_base @ base_from_optical @ chain
    return ExtrinsicsResult(
        world_from_camera=world_from_camera,
        base_from_optical=base_from_optical,
        corners=tuple(counts),
        rms_px=float(np.sqrt(np.mean(err**2))),
        max_px=float(err.max()),
    )


def with_world_from_camera(calibration: Calibration, world_from_camera: np.ndarray) -> Calibration:
    """``calibration`` with the solved pose (re-orthonormalised to the message's tolerance)."""
    m = np.asarray(world_from_camera, dtype=np.float64).copy()
    u, _, vt = np.linalg.svd(m[:3, :3])
    m[:3, :3] = u @ vt
    m[3] = (0.0, 0.0, 0.0, 1.0)
    pose = tuple(tuple(float(v) for v in row) for row in m)
    return Calibration.model_validate({**calibration.model_dump(), "world_from_camera": pose})
