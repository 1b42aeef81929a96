"""The synthetic cell through real zenoh: labelled actions, consistent pixels, 200 Hz telemetry."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from edge.images import decode_depth, decode_rgb
from edge.sources.publish import publish
from edge.sources.synthetic import SyntheticCell
from edge.sources.synthetic_motion import Timeline
from shared.skeleton import Joint
from shared.vocab import Action, ContactType
from shared.wire import (
    decode_calibration,
    decode_frame,
    decode_joints,
    decode_robot_calibration,
)

T0 = 1_700_000_000.0


def test_synthetic_cell_publishes_cameras_calibrations_and_telemetry(source_session, collect):
    everything = collect("hrc/cell-s/**")
    cell = SyntheticCell(cell="cell-s", cameras=["a", "b"], robot="panda", seed=3, duration_s=3.0)
    stats = publish(
        source_session, cell, realtime=False, wait_subscribers_s=20, t0=T0, block_frames=True
    )
    assert stats.subscribers_matched
    assert stats.frames == 180 and stats.joint_samples == 600
    everything.wait_for_count(stats.joint_batches, "/joints")
    everything.wait_for_count(180, "/frame")

    for camera in ("a", "b"):
        frames = [decode_frame(p) for _, p in everything.samples(f"/camera/{camera}/frame")]
        assert [f.seq for f in frames] == list(range(90))
        np.testing.assert_allclose([f.t - T0 for f in frames], np.arange(90) / 30, atol=1e-6)
        calibrations = [
            decode_calibration(p) for _, p in everything.samples(f"/{camera}/calibration")
        ]
        # Latched: published at the start and again every second of stream time.
        assert len(calibrations) >= 3
        calibration = calibrations[0]
        assert all(f.calibration_id == calibration.id for f in frames)
        # The pixels are the joints projected with the published calibration.
        intrinsics = calibration.color.matrix()
        for frame in frames[::15]:
            (body,) = frame.bodies
            uvw = body.joints.astype(np.float64) @ intrinsics.T
            np.testing.assert_allclose(body.pixels, uvw[:, :2] / uvw[:, 2:], atol=1e-2)
            image = decode_rgb(frame.rgb)
            assert image.shape == (360, 640, 3)
            # The operator is drawn where the head projects: skin colour near the head pixel.
            u, v = np.round(body.pixels[Joint.HEAD]).astype(int)
            patch = image[v - 2 : v + 3, u - 2 : u + 3].reshape(-1, 3).mean(axis=0)
            assert patch[0] > patch[2] + 30  # warm skin, not the grey/blue scene

    batches = [decode_joints(p) for _, p in everything.samples("/robot/panda/joints")]
    assert [b.seq for b in batches] == list(range(len(batches)))
    t = np.concatenate([b.t for b in batches])
    assert len(t) == 600
    np.testing.assert_allclose(np.diff(t), 0.005, atol=1e-6)
    assert t[0] == pytest.approx(T0)
    q = np.concatenate([b.q for b in batches])
    dq = np.concatenate([b.dq for b in batches])
    # dq is the derivative of q (central differences at 200 Hz).
    np.testing.assert_allclose((q[2:] - q[:-2]) / 0.01, dq[1:-1], atol=2e-3)
    # The arm's calibration, latched like the cameras': a Panda facing the first station.
    robots = [decode_robot_calibration(p) for _, p in everything.samples("/panda/calibration")]
    assert len(robots) >= 3 and robots[0] == cell.robot_calibration
    assert robots[0].robot_id == "panda" and robots[0].model == "panda"


def test_same_seed_same_cell_other_seed_other_cell():
    a, b, c = Timeline(7), Timeline(7), Timeline(8)
    times = np.arange(0, 30, 0.5)
    assert [a.action_at(t) for t in times] == [b.action_at(t) for t in times]
    np.testing.assert_array_equal(a.joints_at(12.3), b.joints_at(12.3))
    assert [a.action_at(t) for t in times] != [c.action_at(t) for t in times]


def test_timeline_covers_all_five_actions_in_segments_of_two_to_five_seconds():
    timeline = Timeline(0)
    timeline.segment_at(120.0)
    segments = timeline.segments
    assert {s.action for s in segments} == set(Action)
    for before, after in itertools.pairwise(segments):
        assert before.end == after.start
        assert before.action is not after.action
    assert all(2.0 <= s.end - s.start <= 5.0 for s in segments)


def test_station_changing_moves_the_operator_to_the_other_station():
    timeline = Timeline(0)
    timeline.segment_at(200.0)
    change = next(s for s in timeline.segments if s.action is Action.STATION_CHANGING)
    start = timeline.joints_at(change.start + 0.01)[Joint.SPINE_BASE, :2]
    end = timeline.joints_at(change.end - 0.01)[Joint.SPINE_BASE, :2]
    assert np.linalg.norm(end - start) > 2.0


def test_guiding_raises_the_right_hand_and_picking_bends_down_to_the_shelf():
    timeline = Timeline(1)
    timeline.segment_at(200.0)
    guiding = next(s for s in timeline.segments if s.action is Action.ROBOT_GUIDING)
    picking = next(s for s in timeline.segments if s.action is Action.PART_PICKING)
    g = timeline.joints_at((guiding.start + guiding.end) / 2)
    p = timeline.joints_at(picking.start + 0.5 * (picking.end - picking.start))
    assert g[Joint.HAND_RIGHT, 2] > g[Joint.SHOULDER_RIGHT, 2] - 0.15
    # Bent over the shelf: the hand low and well ahead of the pelvis.
    assert p[Joint.HAND_RIGHT, 2] < p[Joint.SHOULDER_RIGHT, 2] - 0.35
    assert np.linalg.norm(p[Joint.HAND_RIGHT, :2] - p[Joint.SPINE_BASE, :2]) > 0.3
    bone = np.linalg.norm(g[Joint.ELBOW_RIGHT] - g[Joint.SHOULDER_RIGHT])
    assert bone == pytest.approx(0.29, abs=1e-6)


def test_contact_labels_match_the_external_torques():
    cell = SyntheticCell(cell="c", cameras=[], robot="r", seed=2, duration_s=60.0)
    telemetry = cell.telemetry
    chunks = [telemetry.samples(first, 2000) for first in range(0, 60 * 200, 2000)]
    t = np.concatenate([c.t for c in chunks])
    tau_ext = np.concatenate([c.tau_ext for c in chunks])
    events = telemetry.events_until(60.0)
    kinds = {e.contact_type for e in events}
    assert ContactType.INTENTIONAL_LINK5 in kinds or ContactType.INTENTIONAL_LINK6 in kinds
    assert any(not e.intentional for e in events)
    in_contact = np.zeros(len(t), bool)
    for event in events:
        window = (t >= event.start) & (t <= event.end)
        in_contact |= window
        peak = np.abs(tau_ext[window, event.link - 1]).max()
        assert peak > 0.8 * event.peak
        middle = (event.start + event.end) / 2 if event.intentional else event.start + 0.02
        assert telemetry.contact_at(middle) is event.contact_type
    # Outside contacts tau_ext is sensor noise only (sigma 0.15 N m).
    assert np.abs(tau_ext[~in_contact]).max() < 1.0
    assert telemetry.contact_at(float(t[~in_contact][0])) is ContactType.NO_CONTACT
    # Every robot_guiding segment holds an intentional contact.
    for seg in cell.timeline.segments:
        if seg.action is Action.ROBOT_GUIDING and seg.end < 60:
            assert any(e.intentional and seg.start <= e.start < seg.end for e in events)


def test_batching_does_not_change_the_samples():
    a = SyntheticCell(cell="c", cameras=[], robot="r", seed=5).telemetry
    b = SyntheticCell(cell="c", cameras=[], robot="r", seed=5).telemetry
    whole = a.samples(0, 400)
    parts = [b.samples(i, 40) for i in range(0, 400, 40)]
    np.testing.assert_array_equal(whole.tau_ext, np.concatenate([p.tau_ext for p in parts]))
    np.testing.assert_array_equal(whole.t, np.concatenate([p.t for p in parts]))


def test_depth_image_holds_the_operator_at_its_depth():
    cell = SyntheticCell(cell="c", cameras=["a"], seed=0, depth=True, duration_s=1.0)
    frame = cell.frame(0, 0.5)
    depth = decode_depth(frame.depth)
    (body,) = frame.bodies
    u, v = np.round(body.pixels[Joint.SPINE_MID]).astype(int)
    assert depth[v, u] == pytest.approx(body.joints[Joint.SPINE_MID, 2] * 1000, abs=150)
    assert depth.shape == (360, 640)


def test_endless_synthetic_cell_with_loop_publishes_finite_times(source_session, collect):
    # An endless source asked to loop (the demo's and compose's command line) must still
    # stamp real capture times: 0 passes * an infinite period is NaN, not 0.
    collector = collect("hrc/cell-e/camera/a/frame")
    cell = SyntheticCell(cell="cell-e", cameras=["a"], seed=1, duration_s=None)
    stats = publish(
        source_session, cell, realtime=False, loop=True, count=5, wait_subscribers_s=20,
        t0=T0, block_frames=True,
    )  # fmt: skip
    assert stats.frames == 5
    collector.wait_for_count(5)
    frames = [decode_frame(p) for _, p in collector.samples()]
    np.testing.assert_allclose([f.t - T0 for f in frames], np.arange(5) / 30, atol=1e-6)


class _SlowSource:
    """Three frames due 10 ms apart that each take 0.3 s to make: live pacing falls behind."""

    period = float("inf")

    def __init__(self) -> None:
        from edge.sources.publish import Scheduled
        from tests.edge.support.frames import frame

        self._items = [Scheduled(i * 0.01, "hrc/cell-s/camera/slow/frame", frame(i, i * 0.01))
                       for i in range(3)]  # fmt: skip

    def keys(self) -> list[str]:
        return ["hrc/cell-s/camera/slow/frame"]

    def schedule(self):
        import time as _time

        for item in self._items:
            _time.sleep(0.3)
            yield item


def test_a_live_source_that_falls_behind_stamps_when_it_publishes_not_its_schedule(
    source_session, collect
):
    import time as _time

    got = collect("hrc/cell-s/camera/slow/frame")
    started = _time.time()
    publish(source_session, _SlowSource(), realtime=True, wait_subscribers_s=20, block_frames=True)
    got.wait_for_count(3, "/frame")
    times = [decode_frame(p).t for _, p in got.samples("/frame")]
    # On schedule they would be 10 ms apart; each went out at least 0.3 s after the last.
    assert all(b - a >= 0.25 for a, b in itertools.pairwise(times))
    assert times[-1] >= started + 0.85


def test_the_synthetic_cells_operator_is_placed_against_its_arm_by_the_monitor():
    # The separation monitor gets a distance from the synthetic cell alone: its cameras, its
    # operator and its robot's telemetry and calibration.
    from edge.separation import ArmModel, ProtectiveParams, RobotPose, SeparationMonitor

    cell = SyntheticCell(cell="cell-s", cameras=["a"], robot="panda", seed=3, duration_s=2.0)
    calibration = cell.robot_calibration
    monitor = SeparationMonitor("cell-s", ProtectiveParams())
    pose = RobotPose("panda", calibration.world_from_robot_base_array(), ArmModel.panda())
    monitor.set_robot(pose)
    results = []
    for item in cell.schedule():
        message = item.message
        if hasattr(message, "q"):
            for k in range(len(message.t)):
                monitor.update_robot("panda", float(message.t[k]), message.q[k], message.dq[k])
        elif hasattr(message, "bodies"):
            cam = cell.cameras[0]
            results.append(
                monitor.update_camera("a", message.t, message.t, message.bodies, cam.calibration)
            )
    located = [r for r in results if r.separation_m is not None]
    assert len(located) > 0.8 * len(results)
    assert all(0.0 < r.separation_m < 5.0 for r in located)


def test_black_after_turns_the_named_camera_into_a_failed_one():
    from edge.sources.runner import build_source
    from shared.errors import HrcError

    cell = build_source("synthetic", cell="c", camera="cam", cameras=2, size=(160, 90),
                        black_after_s=1.0, black_cameras=("cam-1",))  # fmt: skip
    before, after = cell.frame(1, 0.5), cell.frame(1, 1.5)
    assert decode_rgb(before.rgb).max() > 0
    assert decode_rgb(after.rgb).max() < 8 and after.bodies == ()  # JPEG noise only
    assert decode_rgb(cell.frame(0, 1.5).rgb).max() > 0  # the other camera still sees
    with pytest.raises(HrcError, match="cam-9"):
        build_source("synthetic", cell="c", camera="cam", cameras=2, black_cameras=("cam-9",))
