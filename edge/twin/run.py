"""``record``: one twin recording from a seed, start to finish (``hrc twin record``).

The loop, in simulated time from ``start`` (a fixed epoch, so the same seed and arguments
give the same labels and telemetry byte for byte):

- every 1 ms: one control tick of the arm (``World.tick``) and the contact ground truth;
- every 5 ms (``PERSON_HZ``): the current behaviour poses the person; a finished behaviour
  is followed by the scenario's next one; every 5 ms also one telemetry sample;
- at ``fps`` (30 by default): each camera's image, body and safety label, at capture times
  ``start + i / fps`` (the state of the last tick at or before that time).

Randomness: the seed's generator draws the subject (from the seed alone: one subject per
seed), the robot's identification errors, the scene and the behaviours; the view's
generator draws the camera rig (``view`` defaults to the seed). Nothing else is random.
"""

from __future__ import annotations

import json
import math
import platform
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from edge.errors import TwinError
from edge.twin.behaviours.base import Behaviour, Ctx
from edge.twin.cameras import CameraFault, KinectTracker, draw_rig
from edge.twin.human import HumanModel, draw_subject
from edge.twin.labels import ContactTracker, SafetyInputs, safety_state
from edge.twin.recorder import Recorder
from edge.twin.recording import RecordingWriter
from edge.twin.robot_motion import SLOW
from edge.twin.scenario import BEHAVIOURS, SCENARIOS, Scenario
from edge.twin.scene import Layout, world_from_robot_base
from edge.twin.world import PERSON_HZ, TELEMETRY_HZ, World
from shared.calibration import RobotCalibration
from shared.skeleton import Joint

__all__ = ["HELD_OUT_SEEDS", "MAX_CAMERAS", "RecordResult", "TwinConfig", "record"]

#: Seeds from here on are reserved for the product's held-out evaluation.
HELD_OUT_SEEDS = 90000
MAX_CAMERAS = 4
_TICKS_PER_PERSON = 1000 // PERSON_HZ
_TICKS_PER_SAMPLE = 1000 // TELEMETRY_HZ


@dataclass(frozen=True)
class TwinConfig:
    """What a recording is made of (every field lands in its ``hrc.twin`` metadata)."""

    seed: int
    duration: float = 20.0
    cameras: int = 2
    scenario: str = "mixed"
    width: int = 640
    height: int = 360
    fps: float = 30.0
    start: float = 0.0
    view: int | None = None
    depth: bool = True
    joint_noise: float = 0.0
    dropout: float = 0.0
    jpeg_quality: int = 90
    cell: str = "cell-1"
    robot: str = "panda"
    camera_prefix: str = "cam"
    #: Behaviours (``scenario.BEHAVIOURS`` names) played first, in order, then the scenario.
    script: tuple[str, ...] = ()

    def check(self) -> None:
        """``TwinError`` naming the first argument that cannot be used."""
        if self.scenario not in SCENARIOS:
            raise TwinError(f"scenario: expected one of {list(SCENARIOS)}, got {self.scenario!r}")
        if not 0 <= self.cameras <= MAX_CAMERAS:
            raise TwinError(f"cameras: expected 0..{MAX_CAMERAS}, got {self.cameras}")
        if not (isinstance(self.seed, int) and self.seed >= 0):
            raise TwinError(f"seed: expected an integer >= 0, got {self.seed!r}")
        if not (math.isfinite(self.duration) and 0 < self.duration <= 3600):
            raise TwinError(f"duration: expected 0 < seconds <= 3600, got {self.duration}")
        if not (16 <= self.width <= 1920 and 9 <= self.height <= 1080):
            raise TwinError(f"size: expected 16x9 .. 1920x1080, got {self.width}x{self.height}")
        if not 1 <= self.fps <= 60:
            raise TwinError(f"fps: expected 1..60, got {self.fps}")
        if not (math.isfinite(self.start) and self.start >= 0):
            raise TwinError(f"start: expected Unix seconds >= 0, got {self.start}")
        if not (0 <= self.joint_noise <= 0.1 and 0 <= self.dropout < 1):
            raise TwinError("joint noise: expected 0..0.1 m; dropout: expected 0 <= p < 1")
        unknown = [name for name in self.script if name not in BEHAVIOURS]
        if unknown:
            raise TwinError(f"script: unknown behaviour(s) {unknown}; known: {sorted(BEHAVIOURS)}")

    @property
    def view_id(self) -> int:
        return self.seed if self.view is None else self.view


@dataclass
class RecordResult:
    """What ``record`` wrote."""

    path: Path
    subject: str
    frames: int
    batches: int
    contacts: list[dict] = field(default_factory=list)
    bytes: int = 0


def _generators(config: TwinConfig):
    root = np.random.default_rng(np.random.SeedSequence([config.seed]))
    subject, world, scenario, trackers = root.spawn(4)
    view = np.random.default_rng(np.random.SeedSequence([config.view_id, 0x7669]))
    return subject, world, scenario, trackers, view


def record(config: TwinConfig, out: str | Path, *, argv: list[str] | None = None) -> RecordResult:
    """Simulate ``config`` and write the recording to ``out`` (see the module docstring)."""
    config.check()
    out = Path(out)
    subject_rng, world_rng, scenario_rng, tracker_rng, view_rng = _generators(config)
    subject = draw_subject(subject_rng, config.seed)
    cameras = draw_rig(
        view_rng,
        config.cameras,
        centre=Layout.CENTRE,
        size=(config.width, config.height),
        prefix=config.camera_prefix,
    )
    # Open the file first: an unwritable path fails before any simulation.
    meta = _metadata(config, subject, cameras, argv)
    writer = RecordingWriter(out, cell=config.cell, metadata=meta)
    world = None
    try:
        person = HumanModel(subject)
        world = World(world_rng, person, cameras, start=config.start)
        ctx = Ctx(person=person, subject=subject, world=world)
        trackers = [
            KinectTracker(c, r, noise_m=config.joint_noise, dropout=config.dropout)
            for c, r in zip(cameras, tracker_rng.spawn(len(cameras)), strict=True)
        ]
        scenario = Scenario(
            config.scenario, ctx, scenario_rng, config.cameras, script=tuple(config.script)
        )
        recorder = Recorder(
            writer,
            cell=config.cell,
            robot=config.robot,
            cameras=cameras,
            subject=subject.id,
            start=config.start,
            jpeg_quality=config.jpeg_quality,
            depth=config.depth,
            robot_calibration=RobotCalibration(
                robot_id=config.robot,
                model="panda",
                world_from_robot_base=world_from_robot_base(),
                calibration_id="twin-base",
            ),
        )
        contacts = _simulate(config, world, scenario, recorder, trackers)
        recorder.flush()
        events = [e.as_json() for e in contacts.events]
        writer.add_metadata("hrc.twin.contacts", {"events": json.dumps(events)})
    finally:
        writer.close()
        if world is not None:
            world.close()
    return RecordResult(out, subject.id, recorder.frames, recorder.batches, events, writer.bytes)


def _simulate(config, world: World, scenario: Scenario, recorder: Recorder, trackers):
    person = world.person
    q = person.rest()
    x, y, yaw = Layout.WORK_SPOT
    q[person.index["root_x"]], q[person.index["root_y"]], q[person.index["root_yaw"]] = x, y, yaw
    behaviour: Behaviour = scenario.next(q)
    began, action_id, next_id = 0.0, None, 0
    contact = ContactTracker()
    ticks = round(config.duration * 1000)
    frame_i, last_pelvis = 0, None

    def start_behaviour(b: Behaviour) -> None:
        nonlocal action_id, next_id
        if b.action is not None:
            action_id, next_id = next_id, next_id + 1
        else:
            action_id = None
        recorder.action(b.action, action_id)
        if b.robot_program:
            world.motion.set_program(b.robot_program)
        world.motion.target_scale = SLOW if b.robot_slow else 1.0
        world.place_occluder(b.occlude)

    start_behaviour(behaviour)
    for k in range(ticks + 1):
        t_rel = k / 1000
        if k % _TICKS_PER_PERSON == 0:
            while t_rel - began >= behaviour.duration:
                began += behaviour.duration
                behaviour = scenario.next(behaviour.qpos(behaviour.duration))
                start_behaviour(behaviour)
            q = behaviour.qpos(t_rel - began)
            world.set_person(q)
            hidden = behaviour.hidden_at(t_rel - began)
            if hidden:
                world.hide_person()
        # frames at start + i / fps for i / fps < duration (30 per second at 30 fps)
        while (
            trackers
            and math.floor(frame_i * 1000 / config.fps + 1e-9) == k
            and frame_i / config.fps < config.duration - 1e-9
        ):
            t = config.start + frame_i / config.fps
            joints = person.joints()
            pelvis = joints[Joint.SPINE_BASE, :2]
            speed = (
                0.0
                if last_pelvis is None
                else float(np.linalg.norm(pelvis - last_pelvis) * config.fps)
            )
            last_pelvis = pelvis
            geometry = world.geometry()
            separation = None if hidden else world.separation()
            fault = behaviour.fault
            for i, tracker in enumerate(trackers):
                faulty = fault is not None and fault[0] in (None, i)
                visible = world.visible(i, joints)
                if hidden:
                    body, fraction, in_view = None, 0.0, False
                else:
                    body, fraction = tracker.observe(joints, visible)
                    in_view = tracker.in_view(joints)
                state = safety_state(
                    SafetyInputs(joints, person.forward(), speed, in_view, fraction, faulty),
                    geometry,
                )
                rgb, depth = world.render(i, depth=config.depth)
                kind = fault[1] if faulty else None
                if kind == CameraFault.BLACK:
                    rgb, depth, body = np.zeros_like(rgb), None, None
                elif kind == CameraFault.SATURATED:
                    rgb, depth, body = np.full_like(rgb, 255), None, None
                recorder.frame(
                    i,
                    t,
                    rgb,
                    depth,
                    body,
                    state,
                    frozen=kind == CameraFault.FROZEN,
                    separation=separation,
                )
            frame_i += 1
        if k == ticks:
            break
        world.tick()
        link, force = world.contact()
        label, onset = contact.update(
            world.t, link, force, behaviour.intentional
        )  # 1 kHz: exact onsets
        if (k + 1) % _TICKS_PER_SAMPLE == 0:
            recorder.sample(world.sample(), label, onset)
    return contact


def _metadata(config: TwinConfig, subject, cameras, argv) -> dict[str, str]:
    import mujoco

    meta = {k: json.dumps(v) if not isinstance(v, str) else v for k, v in asdict(config).items()}
    meta.update(
        format="1",
        subject=subject.id,
        subject_params=json.dumps(asdict(subject)),
        view=str(config.view_id),
        camera_ids=",".join(c.id for c in cameras),
        held_out=json.dumps(config.seed >= HELD_OUT_SEEDS),
        mujoco=mujoco.__version__,
        python=platform.python_version(),
        command=json.dumps(argv or []),
    )
    return meta
