"""A synthetic cell: K pinhole cameras watching a seeded operator, and a robot's telemetry.

Everything is deterministic for a ``seed`` and exposed as ground truth: ``cell.timeline``
(``action_at(t)``, ``segments``), ``cell.telemetry`` (``contact_at(t)``,
``events_until(t)``), ``cell.cameras`` (id, calibration, projection). Times are seconds of the
stream clock (0 at the start; the publishing loop adds the wall-clock start).

Cameras stand on an arc in front of the two stations, 2.2 m high, looking at the cell centre;
each publishes its ``pinhole`` calibration (OpenCV axes, no distortion, depth camera = colour
camera, ``world_from_camera`` from its pose) and frames at 30 fps: an RGB image with the
floor, benches, shelf, robot and the operator drawn on it (cv2), optionally a registered
16-bit depth image (floor distance, operator bones at their depth), and the operator's body
with camera-frame joints and the pixels they project to (the same pinhole model, so
``pixels`` and the calibration agree exactly). Joints outside the image are "inferred" (1);
a frame whose pelvis is out of view has no body. ``black_after_s`` turns cameras into
failed ones from that stream time on (a black image, no body: the fault suite's
``camera-fail``). The robot publishes 200 Hz telemetry in
batches of ``joints_batch`` samples (``edge.sources.synthetic_robot``) and its calibration
(``robot_calibration``: a Panda on its 0.45 m box beside the first station, facing it; the
publishing loop re-sends it every second like the cameras'), so the edge's separation
monitor can place the arm.
"""

from __future__ import annotations

import heapq
import math
from collections.abc import Iterator
from dataclasses import dataclass

import cv2
import numpy as np

from edge.images import encode_depth, encode_rgb
from edge.sources.publish import Scheduled
from edge.sources.synthetic_motion import ROBOT_OFFSET, SHELF_OFFSET, STATIONS, Timeline
from edge.sources.synthetic_robot import RATE_HZ, RobotTelemetry
from shared.calibration import Calibration, RobotCalibration
from shared.keys import (
    camera_calibration_key,
    camera_frame_key,
    robot_calibration_key,
    robot_joints_key,
)
from shared.skeleton import NTU_EDGES, Joint
from shared.wire import Body, Frame

__all__ = ["FPS", "SyntheticCamera", "SyntheticCell", "camera_ids"]

FPS = 30.0
_CENTRE = np.array([0.2, 1.2, 1.0])
_MIN_DEPTH = 0.3  # m: nearer joints are behind the camera's useful range


def camera_ids(base: str, count: int) -> list[str]:
    """``[base]`` for one camera, ``[base-0, base-1, ...]`` for several."""
    return [base] if count == 1 else [f"{base}-{i}" for i in range(count)]


@dataclass(frozen=True, eq=False)
class SyntheticCamera:
    """A pinhole camera of the cell: pose, intrinsics and the calibration it publishes."""

    id: str
    width: int
    height: int
    K: np.ndarray  # (3, 3)
    R: np.ndarray  # (3, 3) camera_from_world rotation (rows: right, down, forward)
    position: np.ndarray  # (3,) world
    calibration: Calibration

    @classmethod
    def looking_at(
        cls, camera_id: str, position, target, size: tuple[int, int], focal: float
    ) -> SyntheticCamera:
        position = np.asarray(position, dtype=np.float64)
        forward = np.asarray(target, dtype=np.float64) - position
        forward /= np.linalg.norm(forward)
        right = np.cross(forward, [0.0, 0.0, 1.0])
        right /= np.linalg.norm(right)
        down = np.cross(forward, right)
        rotation = np.stack([right, down, forward])
        width, height = size
        K = np.array([[focal, 0, width / 2], [0, focal, height / 2], [0, 0, 1.0]])
        world_from_camera = np.eye(4)
        world_from_camera[:3, :3] = rotation.T
        world_from_camera[:3, 3] = position
        calibration = Calibration(
            id=f"{camera_id}-synthetic",
            model="pinhole",
            camera_axes="opencv",
            color_size={"width": width, "height": height},
            color={"fx": focal, "fy": focal, "cx": width / 2, "cy": height / 2},
            world_from_camera=tuple(tuple(float(v) for v in row) for row in world_from_camera),
        )
        return cls(camera_id, width, height, K, rotation, position, calibration)

    def to_camera(self, world: np.ndarray) -> np.ndarray:
        return (np.asarray(world, dtype=np.float64) - self.position) @ self.R.T

    def project(self, camera_points: np.ndarray) -> np.ndarray:
        """Pixels (x right, y down) of camera-frame points (z > 0)."""
        uvw = camera_points @ self.K.T
        return uvw[:, :2] / uvw[:, 2:3]

    def inside(self, pixels: np.ndarray) -> np.ndarray:
        return (
            (pixels[:, 0] >= 0)
            & (pixels[:, 0] < self.width)
            & (pixels[:, 1] >= 0)
            & (pixels[:, 1] < self.height)
        )


def _polyline(cam: SyntheticCamera, points) -> np.ndarray | None:
    camera_points = cam.to_camera(np.asarray(points, dtype=np.float64))
    if (camera_points[:, 2] < _MIN_DEPTH).any():
        return None
    return np.round(cam.project(camera_points)).astype(np.int32)


def _box(cam, image, centre_xy, size_xy, height, colour) -> None:
    x, y = centre_xy
    w, d = size_xy[0] / 2, size_xy[1] / 2
    top = [
        (x - w, y - d, height),
        (x + w, y - d, height),
        (x + w, y + d, height),
        (x - w, y + d, height),
    ]
    front = [(x - w, y - d, 0), (x + w, y - d, 0), (x + w, y - d, height), (x - w, y - d, height)]
    for face, shade in ((front, 0.7), (top, 1.0)):
        pts = _polyline(cam, face)
        if pts is not None:
            cv2.fillConvexPoly(image, pts, tuple(int(c * shade) for c in colour))


def _background(cam: SyntheticCamera) -> tuple[np.ndarray, np.ndarray]:
    """The static scene (RGB) and its depth (uint16 mm, 0 where there is no floor)."""
    image = np.full((cam.height, cam.width, 3), (90, 94, 100), np.uint8)
    # Floor depth: intersect each pixel's ray with z = 0.
    u, v = np.meshgrid(np.arange(cam.width) + 0.5, np.arange(cam.height) + 0.5)
    rays = np.stack([u, v, np.ones_like(u)], axis=-1) @ np.linalg.inv(cam.K).T
    world_dir = rays @ cam.R
    with np.errstate(divide="ignore", invalid="ignore"):
        s = -cam.position[2] / world_dir[..., 2]
    floor = (world_dir[..., 2] < 0) & (s < 12.0)
    depth = np.where(floor, np.round(s * 1000.0), 0).astype(np.uint16)
    image[floor] = (150, 150, 140)
    for g in np.arange(-3.0, 5.01, 0.5):
        for line in (((g, -2.0, 0), (g, 5.0, 0)), ((-3.0, g, 0), (3.0, g, 0))):
            seg = np.linspace(line[0], line[1], 40)
            cam_pts = cam.to_camera(seg)
            keep = cam_pts[:, 2] > _MIN_DEPTH
            if keep.sum() >= 2:
                pts = np.round(cam.project(cam_pts[keep])).astype(np.int32)
                cv2.polylines(image, [pts], False, (125, 125, 118), 1, cv2.LINE_AA)
    for station in STATIONS:
        _box(cam, image, (station[0], station[1] + 0.6), (1.2, 0.6), 0.85, (150, 105, 60))
        shelf = np.add(station, SHELF_OFFSET)
        _box(cam, image, (shelf[0] - 0.5, shelf[1]), (0.4, 1.0), 1.6, (60, 90, 160))
    robot = np.add(STATIONS[0], ROBOT_OFFSET)
    _box(cam, image, robot, (0.6, 0.6), 0.45, (230, 140, 30))
    arm = _polyline(
        cam,
        [(robot[0], robot[1], 0.45), (robot[0], robot[1], 1.1), (robot[0] - 0.3, robot[1], 1.2)],
    )
    if arm is not None:
        cv2.polylines(image, [arm], False, (240, 240, 240), 9, cv2.LINE_AA)
    return image, depth


class SyntheticCell:
    """A ``Source`` (``edge.sources.publish``): cameras and a robot of one synthetic cell."""

    def __init__(
        self,
        *,
        cell: str,
        cameras: list[str],
        robot: str | None = None,
        seed: int = 0,
        duration_s: float | None = 60.0,
        size: tuple[int, int] = (640, 360),
        focal: float = 500.0,
        depth: bool = False,
        joints_batch: int = 10,
        black_after_s: float | None = None,
        black_cameras: frozenset[str] | None = None,
    ) -> None:
        self.timeline = Timeline(seed)
        #: from this stream time on, ``black_cameras`` (None: all) fail as a camera does
        self.black_after_s = black_after_s
        self.black_cameras = black_cameras
        self.telemetry = RobotTelemetry(self.timeline, seed) if robot is not None else None
        self.duration_s = duration_s
        self.depth = depth
        self.joints_batch = joints_batch
        spread = math.radians(50.0)
        self.cameras = []
        for i, camera_id in enumerate(cameras):
            angle = -math.pi / 2 + (i - (len(cameras) - 1) / 2) * spread
            position = _CENTRE + np.array([4.5 * math.cos(angle), 4.5 * math.sin(angle), 1.2])
            self.cameras.append(
                SyntheticCamera.looking_at(camera_id, position, _CENTRE, size, focal)
            )
        self._backgrounds = [_background(cam) for cam in self.cameras]
        self.frame_keys = [camera_frame_key(cell, cam.id) for cam in self.cameras]
        self.calibration_keys = [camera_calibration_key(cell, cam.id) for cam in self.cameras]
        self.joints_key = robot_joints_key(cell, robot) if robot is not None else None
        self.robot_calibration = (
            None if robot is None else synthetic_robot_calibration(robot, self.timeline)
        )
        self.robot_calibration_key = None if robot is None else robot_calibration_key(cell, robot)
        self.period = float("inf") if duration_s is None else float(duration_s)

    def keys(self) -> list[str]:
        keys = [*self.calibration_keys, *self.frame_keys]
        if self.joints_key and self.robot_calibration_key:
            keys += [self.joints_key, self.robot_calibration_key]
        return keys

    def body(self, index: int, t: float) -> Body | None:
        """The body camera ``index`` sees at time ``t`` (None when the pelvis is out of view)."""
        cam = self.cameras[index]
        joints = cam.to_camera(self.timeline.joints_at(t))
        if (joints[:, 2] < _MIN_DEPTH).any():
            return None
        pixels = cam.project(joints)
        inside = cam.inside(pixels)
        if not inside[Joint.SPINE_BASE]:
            return None
        tracked = np.where(inside, 2, 1).astype(np.uint8)
        return Body(id="1", joints=joints, tracked=tracked, pixels=pixels)

    def render(self, index: int, body: Body | None) -> tuple[np.ndarray, np.ndarray]:
        """RGB and depth images of camera ``index`` with ``body`` drawn on the background."""
        background, floor_depth = self._backgrounds[index]
        image, depth = background.copy(), floor_depth.copy()
        if body is None:
            return image, depth
        focal = float(self.cameras[index].K[0, 0])
        pixels = np.round(body.pixels).astype(np.int32)
        for a, b in NTU_EDGES:
            z = float(body.joints[a, 2] + body.joints[b, 2]) / 2
            thickness = max(2, int(0.09 * focal / z))
            pa, pb = tuple(map(int, pixels[a])), tuple(map(int, pixels[b]))
            cv2.line(image, pa, pb, (40, 110, 190), thickness, cv2.LINE_AA)
            cv2.line(depth, pa, pb, int(z * 1000), thickness)
        head_z = float(body.joints[Joint.HEAD, 2])
        head = tuple(map(int, pixels[Joint.HEAD]))
        cv2.circle(
            image, head, max(3, int(0.11 * focal / head_z)), (205, 170, 140), -1, cv2.LINE_AA
        )
        cv2.circle(depth, head, max(3, int(0.11 * focal / head_z)), int(head_z * 1000), -1)
        return image, depth

    def black(self, index: int, t: float) -> bool:
        """Whether camera ``index`` sends black frames at ``t`` (a failed sensor: a black
        image, nobody tracked, the floor's depth gone)."""
        if self.black_after_s is None or t < self.black_after_s:
            return False
        return self.black_cameras is None or self.cameras[index].id in self.black_cameras

    def frame(self, index: int, t: float) -> Frame:
        if self.black(index, t):
            cam = self.cameras[index]
            return Frame(
                seq=0,
                t=t,
                rgb=encode_rgb(np.zeros((cam.height, cam.width, 3), np.uint8), "jpeg", quality=85),
                bodies=(),
                depth=encode_depth(np.zeros((cam.height, cam.width), np.uint16), "png")
                if self.depth
                else None,
                calibration_id=cam.calibration.id,
            )
        body = self.body(index, t)
        rgb, depth = self.render(index, body)
        return Frame(
            seq=0,
            t=t,
            rgb=encode_rgb(rgb, "jpeg", quality=85),
            bodies=(body,) if body is not None else (),
            depth=encode_depth(depth, "png") if self.depth else None,
            calibration_id=self.cameras[index].calibration.id,
        )

    def _camera_stream(self, index: int) -> Iterator[Scheduled]:
        key = self.frame_keys[index]
        i = 0
        while self.duration_s is None or i / FPS < self.duration_s:
            t = i / FPS
            yield Scheduled(t, key, self.frame(index, t))
            i += 1

    def _robot_stream(self, telemetry: RobotTelemetry, key: str) -> Iterator[Scheduled]:
        first = 0
        while True:
            count = self.joints_batch
            if self.duration_s is not None:
                count = min(count, math.ceil(self.duration_s * RATE_HZ) - first)
                if count <= 0:
                    return
            samples = telemetry.samples(first, count)
            yield Scheduled(float(samples.t[-1]), key, samples)
            first += count

    def schedule(self) -> Iterator[Scheduled]:
        """Calibrations at 0, then frames and telemetry batches merged in time order."""
        for cam, key in zip(self.cameras, self.calibration_keys, strict=True):
            yield Scheduled(0.0, key, cam.calibration)
        if self.robot_calibration is not None and self.robot_calibration_key is not None:
            yield Scheduled(0.0, self.robot_calibration_key, self.robot_calibration)
        streams = [self._camera_stream(i) for i in range(len(self.cameras))]
        if self.telemetry is not None and self.joints_key is not None:
            streams.append(self._robot_stream(self.telemetry, self.joints_key))
        yield from heapq.merge(*streams, key=lambda item: item.at)


def synthetic_robot_calibration(robot: str, timeline: Timeline) -> RobotCalibration:
    """The synthetic cell's arm: a Panda base on top of its 0.45 m box, its x axis toward the
    first station (where the operator works)."""
    x, y = timeline.robot_position()
    sx, sy = STATIONS[0][:2]
    yaw = math.atan2(sy - y, sx - x)
    c, s = math.cos(yaw), math.sin(yaw)
    pose = (
        (c, -s, 0.0, float(x)),
        (s, c, 0.0, float(y)),
        (0.0, 0.0, 1.0, 0.45),
        (0.0, 0.0, 0.0, 1.0),
    )
    return RobotCalibration(
        robot_id=robot,
        model="panda",
        world_from_robot_base=pose,
        calibration_id=f"{robot}-synthetic",
    )
