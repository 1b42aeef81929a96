"""Cameras: the recorded joints, pixels, calibration and images agree with each other."""

from __future__ import annotations

import numpy as np

from edge.images import decode_depth, decode_rgb
from edge.preprocess.projection import camera_to_world, project_to_color


def test_recorded_joints_reproject_onto_their_pixels_through_the_recorded_calibration(
    mixed_recording,
):
    calibrations = mixed_recording.calibrations()
    errors = []
    for message, frame in mixed_recording.frames():
        calibration = calibrations[message.key.split("/")[3]]
        assert frame.calibration_id == calibration.id
        for body in frame.bodies:
            seen = body.tracked == 2
            projected = project_to_color(body.joints.astype(np.float64), calibration)
            errors += list(np.linalg.norm(projected - body.pixels, axis=1)[seen])
    assert len(errors) > 500  # both cameras saw the person for a while
    assert np.median(errors) < 0.5


def test_the_rendered_depth_at_a_tracked_joint_is_the_body_surface_just_in_front_of_it(
    mixed_recording,
):
    # A misaligned projection would put joints at the body's edges onto the background.
    checked, near = 0, 0
    for _, frame in mixed_recording.frames():
        if not frame.bodies or frame.depth is None:
            continue
        depth = decode_depth(frame.depth).astype(np.float64) / 1000.0
        body = frame.bodies[0]
        for joint, pixel, state in zip(body.joints, body.pixels, body.tracked, strict=True):
            col, row = np.round(pixel).astype(int)
            if state != 2 or not (0 <= row < depth.shape[0] and 0 <= col < depth.shape[1]):
                continue
            checked += 1
            near += joint[2] - 0.2 <= depth[row, col] <= joint[2] + 0.05
    assert checked > 500
    assert near / checked > 0.9


def test_frames_are_16_by_9_rgb_with_registered_depth_and_a_world_pose(mixed_recording):
    calibrations = mixed_recording.calibrations()
    assert set(calibrations) == {"cam0", "cam1"}
    for calibration in calibrations.values():
        assert calibration.model == "pinhole" and calibration.camera_axes == "opencv"
        assert (calibration.color_size.width, calibration.color_size.height) == (160, 90)
        position = camera_to_world(np.zeros((1, 3)), calibration)[0]
        assert 1.5 <= position[2] <= 2.6  # on the cell's edge, above head height
    _, frame = mixed_recording.frames("cam0")[30]
    assert decode_rgb(frame.rgb).shape == (90, 160, 3)
    assert decode_depth(frame.depth).shape == (90, 160)
    assert (frame.depth.width, frame.depth.height) == (frame.rgb.width, frame.rgb.height)
