"""The label definitions (DESIGN.md section 11) hold on the recorded ground truth, checked
with the test's own geometry: an independent Panda kinematics (``panda_dh``), the recorded
joints taken back to the world through the recorded calibration."""

from __future__ import annotations

import math

import numpy as np

from edge.images import decode_rgb
from edge.preprocess.projection import camera_to_world
from shared.skeleton import Joint
from shared.vocab import SafetyState
from tests.edge.twin.panda_dh import chain, distance_to_chain

REACH = 0.855  # the Panda's reach: the envelope's radius about the base axis
HANDS = [Joint.HAND_LEFT, Joint.HAND_RIGHT, Joint.HAND_TIP_LEFT, Joint.HAND_TIP_RIGHT]


def _facing_deg(world: np.ndarray) -> float:
    across = world[Joint.SHOULDER_LEFT] - world[Joint.SHOULDER_RIGHT]
    forward = np.array([across[1], -across[0]])  # (left - right) x z: the chest's front
    to_robot = -world[Joint.SPINE_BASE, :2]
    cos = forward @ to_robot / (np.linalg.norm(forward) * np.linalg.norm(to_robot))
    return math.degrees(math.acos(float(np.clip(cos, -1, 1))))


def _cases(recording):
    """Per camera frame: label, world joints (or None), pelvis speed, robot q and dq."""
    telemetry = recording.telemetry()
    labels = recording.frame_labels()
    calibration = recording.calibrations()["cam0"]
    last = None
    for message, frame in recording.frames("cam0"):
        label = labels[(message.key, frame.seq)]
        k = int(np.clip(np.searchsorted(telemetry["t"], frame.t), 0, len(telemetry["t"]) - 1))
        world = camera_to_world(frame.bodies[0].joints.astype(float), calibration) \
            if frame.bodies else None  # fmt: skip
        pelvis = None if world is None else world[Joint.SPINE_BASE, :2]
        speed = None if last is None or pelvis is None else float(
            np.linalg.norm(pelvis - last) * recording.config.fps)  # fmt: skip
        last = pelvis
        window = slice(max(k - 2, 0), k + 1)
        yield label, frame, world, speed, telemetry["q"][k], np.abs(telemetry["dq"][window]).max()


def test_every_state_occurs_and_its_definition_holds_on_the_ground_truth(safety_recording):
    seen: dict[SafetyState, int] = {}
    previous_rgb = None
    for label, frame, world, speed, q, dq in _cases(safety_recording):
        state = label.safety
        rgb = decode_rgb(frame.rgb)
        if state is not None:
            seen[state] = seen.get(state, 0) + 1
        if state is SafetyState.FAIL:
            frozen = previous_rgb is not None and np.array_equal(rgb, previous_rgb)
            constant = rgb.min() == rgb.max()
            few = not frame.bodies or (frame.bodies[0].tracked == 2).mean() < 0.5
            assert frozen or constant or few, f"fail at {frame.t}: a good view of the person"
        elif state is not None:
            assert world is not None, f"{state} at {frame.t} without a body"
            points = chain(q)
            envelope = float((np.hypot(world[:, 0], world[:, 1]) - REACH).min())
            if state is SafetyState.DANGEROUS_OBSERVATION:
                assert distance_to_chain(world[Joint.HEAD], points) < 0.5 + 0.15
                assert dq > 0.05  # the robot moves
            elif state is SafetyState.INTERACTION:
                near = min(distance_to_chain(world[j], points[3:]) for j in HANDS)
                assert near < 0.15 + 0.12
                assert dq < 0.6  # slowed
            elif state is SafetyState.OBSERVATION:
                assert 0.5 - 0.01 <= envelope <= 1.2 + 0.01
                assert _facing_deg(world) < 45 + 3
                assert speed is None or speed < 0.25 + 0.05
            elif state is SafetyState.PASSING:
                assert envelope > 1.2 - 0.01
                assert _facing_deg(world) > 60 - 3
                assert speed is None or speed > 0.4 - 0.05
        previous_rgb = rgb
    assert set(seen) == set(SafetyState), seen


def test_frame_labels_name_the_subject_and_batches_carry_no_safety_state(safety_recording):
    subject = safety_recording.metadata["hrc.twin"]["subject"]
    assert subject == "S00002"
    assert {lab.subject for lab in safety_recording.labels} == {subject}
    for lab in safety_recording.labels:
        if lab.key.endswith("/joints"):
            assert lab.safety is None and lab.contact is not None
        else:
            assert lab.contact is None and lab.contact_onset is None


def test_the_true_separation_is_recorded_on_every_frame_with_the_person_in_the_cell(
    safety_recording,
):
    # An independent check of MuJoCo's distance: the person's joints lie inside their body,
    # the chain's axis inside the robot's links, so the true surface distance is at most a
    # joint's distance to the chain; and a head within 0.5 m of a link (the state's
    # definition) bounds it from above too.
    with_distance = 0
    for label, _frame, world, _speed, q, _dq in _cases(safety_recording):
        if label.separation_m is None:
            assert label.closest is None
            continue
        with_distance += 1
        human, robot = label.closest
        assert human in {"head", "chest", "abdomen", "pelvis"} or "_" in human, human
        assert robot in {f"link{i}" for i in range(1, 8)} | {"hand"}, robot
        if world is None or label.safety is SafetyState.FAIL:
            continue
        points = chain(q)
        nearest_joint = min(distance_to_chain(p, points) for p in world)
        assert label.separation_m <= nearest_joint + 1e-6
        if label.safety is SafetyState.DANGEROUS_OBSERVATION:
            assert label.separation_m < 0.5
        elif label.safety is SafetyState.PASSING:
            assert label.separation_m > 0.5
    frames = sum(1 for m in safety_recording.messages if m.key.endswith("/frame"))
    # the script's "leave" takes the person out of the cell: those frames have no distance
    assert 0.5 * frames < with_distance < frames
