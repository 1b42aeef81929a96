"""A cell the separation monitor can measure, fed into a running test edge: the Panda placed
as in the twin's cell (robot calibration on the wire), a calibrated 640 x 360 camera 3.5 m in
front of it, a standing person between them, telemetry at 50 Hz and frames at 25 fps, all
captured now (the monitor wants telemetry fresher than 0.1 s)."""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager

import numpy as np

from edge.images import encode_rgb
from shared.calibration import Calibration, RobotCalibration
from shared.keys import camera_calibration_key, robot_calibration_key, robot_joints_key
from shared.wire import (
    Frame,
    JointSamples,
    encode_calibration,
    encode_frame,
    encode_joints,
    encode_robot_calibration,
)
from tests.edge.separation import scene
from tests.edge.support.runtime import Edge, frames_key

__all__ = ["feeding_separation"]


@contextmanager
def feeding_separation(
    edge: Edge, cell: str = "cell-1", lean_in: threading.Event | None = None
) -> Iterator[Calibration]:
    """Feed ``edge`` until the block ends; yields the camera's calibration. Once ``lean_in``
    is set the person stands right in front of the robot (a scripted lean-in: danger)."""
    cal = scene.calibration(cid="cal-live")
    base = scene.yaw_transform(scene.BASE_POS, scene.BASE_YAW)
    robot = RobotCalibration(
        robot_id="panda",
        model="panda",
        calibration_id="base-1",
        world_from_robot_base=tuple(map(tuple, base.tolist())),
    )
    edge.put(robot_calibration_key(cell, "panda"), encode_robot_calibration(robot))
    edge.put(camera_calibration_key(cell, "cam-1"), encode_calibration(cal))
    person = scene.body(scene.standing(0.0, -1.5, math.pi / 2), cal)
    close = scene.body(scene.standing(0.0, -0.35, math.pi / 2, lean=0.4), cal)
    image = encode_rgb(np.full((360, 640, 3), 90, np.uint8))
    q = np.tile(scene.HOME, (2, 1)).astype(np.float32)
    z = np.zeros((2, 7), np.float32)
    stop = threading.Event()

    def feed() -> None:
        seq = 0
        while not stop.is_set():
            now = time.time()
            t = np.array([now - 0.005, now])
            samples = JointSamples(seq=seq, t=t, tau_j=z, tau_ext=z, q=q, dq=z)
            edge.put(robot_joints_key(cell, "panda"), encode_joints(samples))
            if seq % 2 == 0:
                near = lean_in is not None and lean_in.is_set()
                shot = Frame(seq=seq, t=now, rgb=image, bodies=(close if near else person,))
                edge.put(frames_key(), encode_frame(shot))
            seq += 1
            stop.wait(0.02)

    feeder = threading.Thread(target=feed, daemon=True)
    feeder.start()
    try:
        yield cal
    finally:
        stop.set()
        feeder.join(5)
