"""The recorder: it only observes. It turns what the simulation shows it into exactly the
wire messages a camera node and a robot node would publish (``shared.wire`` encoders,
``shared.keys`` keys, the image codec of the edge) and the labels, and writes both to a
``RecordingWriter`` in time order. It draws nothing and changes nothing in the simulation.

Per camera: its calibration when the recording starts and every second after (as a camera
node does, so an edge that joins late gets one), and one frame per image. Per robot: one
batch of ``batch`` telemetry samples (50 ms at 200 Hz by default), and its calibration (the
true ``world_from_robot_base`` of the scene) when the recording starts and every second
after, as a robot node would publish it.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from edge.images import encode_depth, encode_rgb
from edge.twin.cameras import CameraSpec, depth_mm
from edge.twin.recording import Label, RecordingWriter
from edge.twin.world import Sample
from shared.calibration import RobotCalibration
from shared.keys import (
    camera_calibration_key,
    camera_frame_key,
    robot_calibration_key,
    robot_joints_key,
)
from shared.vocab import ContactType, SafetyState
from shared.wire import (
    Body,
    Frame,
    JointSamples,
    encode_calibration,
    encode_frame,
    encode_joints,
    encode_robot_calibration,
)

__all__ = ["Recorder"]

CALIBRATION_EVERY_S = 1.0


@dataclasses.dataclass
class _Camera:
    spec: CameraSpec
    frame_key: str
    calibration_key: str
    calibration: bytes
    seq: int = 0
    next_calibration: float = 0.0
    last: Frame | None = None


class Recorder:
    """Writes one recording's messages and labels (see the module docstring)."""

    def __init__(
        self,
        writer: RecordingWriter,
        *,
        cell: str,
        robot: str,
        cameras: list[CameraSpec],
        subject: str,
        start: float,
        batch: int = 10,
        jpeg_quality: int = 90,
        depth: bool = True,
        robot_calibration: RobotCalibration | None = None,
    ) -> None:
        self.writer = writer
        self.subject = subject
        self.batch = batch
        self.jpeg_quality = jpeg_quality
        self.depth = depth
        self.joints_key = robot_joints_key(cell, robot)
        self.cameras = [
            _Camera(
                c,
                camera_frame_key(cell, c.id),
                camera_calibration_key(cell, c.id),
                encode_calibration(c.calibration()),
                next_calibration=start,
            )
            for c in cameras
        ]
        self._samples: list[Sample] = []
        self._contact: tuple[ContactType, float | None] = (ContactType.NO_CONTACT, None)
        self._action: tuple[str | None, int | None] = (None, None)
        self._joints_seq = 0
        self.robot_calibration_key = robot_calibration_key(cell, robot)
        self._robot_calibration = (
            None if robot_calibration is None else encode_robot_calibration(robot_calibration)
        )
        self._next_robot_calibration = start
        self.frames = 0
        self.batches = 0

    def _label(self, key: str, seq: int, t: float, **fields) -> None:
        """The labels message of the message just written (subject and action filled in)."""
        action, action_id = self._action
        self.writer.write_label(
            Label(
                key=key,
                seq=seq,
                t=t,
                subject=self.subject,
                action=action,
                action_id=action_id,
                **fields,
            )
        )

    def action(self, label: str | None, action_id: int | None) -> None:
        """The operator's current action (labels of everything that follows)."""
        self._action = (label, action_id)

    def frame(
        self,
        index: int,
        t: float,
        rgb: np.ndarray,
        depth_m: np.ndarray | None,
        body: Body | None,
        safety: SafetyState | None,
        *,
        frozen: bool = False,
        separation: tuple[float, str, str] | None = None,
    ) -> None:
        """Camera ``index``'s image at capture time ``t``; ``frozen`` repeats its last image
        and bodies (a stuck camera) with a new ``seq`` and ``t``; ``separation`` the true
        minimum human-robot distance and its pair (``World.separation``) for the label."""
        self._robot_calibration_due(t)
        cam = self.cameras[index]
        while t >= cam.next_calibration - 1e-9:
            self.writer.write_wire(cam.calibration_key, cam.next_calibration, cam.calibration)
            cam.next_calibration += CALIBRATION_EVERY_S
        if frozen and cam.last is not None:
            message = dataclasses.replace(cam.last, seq=cam.seq, t=t)
        else:
            depth = None
            if self.depth and depth_m is not None:
                depth = encode_depth(depth_mm(depth_m), "png")
            message = Frame(
                seq=cam.seq,
                t=t,
                rgb=encode_rgb(rgb, "jpeg", quality=self.jpeg_quality),
                bodies=(body,) if body is not None else (),
                depth=depth,
                calibration_id=cam.spec.calibration().id,
            )
        self.writer.write_wire(cam.frame_key, t, encode_frame(message))
        distance, closest = (None, None) if separation is None else (separation[0], separation[1:])
        self._label(
            cam.frame_key, cam.seq, t, safety=safety, separation_m=distance, closest=closest
        )
        cam.last = message
        cam.seq += 1
        self.frames += 1

    def _robot_calibration_due(self, t: float) -> None:
        """The robot's calibration once a second, stamped with the message about to be
        written (``t``): the file stays in log order whichever stream comes first."""
        if self._robot_calibration is None or t < self._next_robot_calibration - 1e-9:
            return
        self.writer.write_wire(self.robot_calibration_key, t, self._robot_calibration)
        while self._next_robot_calibration <= t + 1e-9:
            self._next_robot_calibration += CALIBRATION_EVERY_S

    def sample(self, sample: Sample, contact: ContactType, onset: float | None) -> None:
        """One telemetry sample with its contact label; a full batch is written."""
        self._samples.append(sample)
        self._contact = (contact, onset)
        if len(self._samples) >= self.batch:
            self.flush()

    def flush(self) -> None:
        """Write the samples collected so far as one batch (the last, shorter one at the end)."""
        if not self._samples:
            return
        s = self._samples
        batch = JointSamples(
            seq=self._joints_seq,
            t=np.array([x.t for x in s]),
            tau_j=np.array([x.tau_j for x in s]),
            tau_ext=np.array([x.tau_ext for x in s]),
            q=np.array([x.q for x in s]),
            dq=np.array([x.dq for x in s]),
        )
        t = float(batch.t[-1])
        self._robot_calibration_due(t)
        self.writer.write_wire(self.joints_key, t, encode_joints(batch))
        contact, onset = self._contact
        self._label(self.joints_key, self._joints_seq, t, contact=contact, contact_onset=onset)
        self._joints_seq += 1
        self._samples = []
        self.batches += 1
