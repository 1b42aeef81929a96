"""SeparationMonitor: the unknown rules, the most severe camera, the speed band, a lean-in."""

from __future__ import annotations

import math
import threading

import numpy as np
import pytest

from edge.separation import ProtectiveParams, SeparationMonitor
from edge.separation.protective import protective_distance
from shared.skeleton import Joint
from shared.vocab import SafetyLevel
from tests.edge.separation.scene import HOME, body, calibration, panda_pose, standing

FACING_ROBOT = math.pi / 2  # the person faces +y, the robot's side
ZERO = np.zeros(7)


def _ready(params: ProtectiveParams | None = None, **kwargs) -> SeparationMonitor:
    mon = SeparationMonitor("cell", params or ProtectiveParams(), **kwargs)
    mon.set_robot(panda_pose())
    mon.update_robot("panda", 0.0, HOME, ZERO)
    return mon


def _frame(mon, t, y, camera="cam0", cal=None, lean=0.0, bid="b0", tracked=None):
    cal = cal or calibration()
    mon.update_robot("panda", t, HOME, ZERO)
    joints = standing(0.0, y, FACING_ROBOT, lean)
    return mon.update_camera(camera, t, 1_000.0 + t, [body(joints, cal, bid, tracked)], cal)


def _empty(mon, t, camera="cam0"):
    mon.update_robot("panda", t, HOME, ZERO)
    cal = calibration()
    return mon.update_camera(camera, t, 1_000.0 + t, [], cal)


def test_no_robot_calibration_is_danger() -> None:
    mon = SeparationMonitor("cell", ProtectiveParams())
    result = mon.evaluate(0.0)
    assert (result.level, result.speed_scale, result.reason) == (
        SafetyLevel.DANGER,
        0.0,
        "no_robot_calibration",
    )
    # Telemetry from a robot with no pose is no calibration either.
    mon.update_robot("panda", 0.0, HOME, ZERO)
    assert mon.evaluate(0.0).reason == "no_robot_calibration"


def test_missing_or_stale_telemetry_is_danger() -> None:
    mon = SeparationMonitor("cell", ProtectiveParams(), telemetry_stale_s=0.1)
    mon.set_robot(panda_pose())
    assert mon.evaluate(0.0).reason == "telemetry_stale"
    mon.update_robot("panda", 0.0, HOME, ZERO)
    _empty(mon, 0.05)  # telemetry at 0.05 too
    assert mon.evaluate(0.14).reason == "nobody_seen"
    stale = mon.evaluate(0.16)
    assert (stale.level, stale.speed_scale, stale.reason) == (
        SafetyLevel.DANGER,
        0.0,
        "telemetry_stale",
    )


def test_non_finite_telemetry_is_dropped_and_goes_stale() -> None:
    mon = _ready()
    mon.update_robot("panda", 0.05, np.full(7, np.nan), ZERO)
    _empty(mon, 0.06)  # _empty sends good telemetry at 0.06
    mon.update_robot("panda", 0.1, np.full(7, np.nan), ZERO)
    assert mon.evaluate(0.15).reason == "nobody_seen"
    assert mon.evaluate(0.17).reason == "telemetry_stale"


def test_wrong_joint_count_is_a_configuration_error() -> None:
    mon = _ready()
    with pytest.raises(ValueError, match="7 joints"):
        mon.update_robot("panda", 0.0, np.zeros(6), np.zeros(6))


def test_no_camera_at_all_is_no_fresh_view() -> None:
    assert _ready().evaluate(0.05).reason == "no_fresh_view"


def test_nobody_seen_is_safe() -> None:
    mon = _ready()
    result = _empty(mon, 0.0)
    assert (result.level, result.speed_scale, result.reason) == (
        SafetyLevel.SAFE,
        1.0,
        "nobody_seen",
    )
    assert result.separation_m is None and result.captured_at == pytest.approx(1_000.0)


def test_far_person_is_clear_with_a_distance() -> None:
    result = _frame(_ready(), 0.0, -3.5)
    assert result.level == SafetyLevel.SAFE and result.speed_scale == 1.0
    assert result.reason == "clear"
    assert result.separation_m is not None and result.separation_m > 2.5
    assert result.protective_m == pytest.approx(protective_distance(ProtectiveParams(), None, 0.0))
    assert result.closest is not None and result.closest.robot_link.startswith("panda_")


def test_a_stale_view_of_someone_near_is_danger() -> None:
    mon = _ready(view_stale_s=0.2)
    assert _frame(mon, 0.0, -1.0).level == SafetyLevel.DANGER
    mon.update_robot("panda", 0.25, HOME, ZERO)
    result = mon.evaluate(0.25)
    assert (result.level, result.reason) == (SafetyLevel.DANGER, "no_fresh_view")
    assert result.captured_at is None


def test_someone_near_who_vanishes_keeps_danger_for_presence_s() -> None:
    mon = _ready(presence_s=1.0)
    assert _frame(mon, 0.0, -1.7).level == SafetyLevel.CAUTION  # inside S_p + margin
    assert _empty(mon, 0.1).reason == "no_fresh_view"
    assert _empty(mon, 0.9).reason == "no_fresh_view"
    assert _empty(mon, 1.2).reason == "nobody_seen"


def test_someone_far_who_leaves_the_view_is_nobody_seen() -> None:
    mon = _ready()
    assert _frame(mon, 0.0, -3.5).reason == "clear"
    assert _empty(mon, 0.1).reason == "nobody_seen"


def test_a_frame_without_calibration_cannot_judge_its_people() -> None:
    mon = _ready()
    joints = standing(0.0, -3.5, FACING_ROBOT)
    b = body(joints, calibration())
    result = mon.update_camera("cam0", 0.0, 1_000.0, [b], None)
    assert (result.level, result.reason) == (SafetyLevel.DANGER, "no_camera_calibration")
    # Someone unplaced who vanishes is held like someone near (presence_s).
    assert mon.update_camera("cam0", 0.05, 1_000.05, [], None).reason == "no_fresh_view"
    # Without people it has nothing to judge: nobody seen.
    other = _ready()
    assert other.update_camera("cam0", 0.0, 1_000.0, [], None).reason == "nobody_seen"


def test_an_implausible_skeleton_fails_its_camera_and_gives_no_distance() -> None:
    mon = _ready()
    joints = standing(0.0, -3.5, FACING_ROBOT)
    joints[Joint.HAND_LEFT] += (0.0, 0.0, -1.5)  # a 1.5 m hand
    cal = calibration()
    result = mon.update_camera("cam0", 0.0, 1_000.0, [body(joints, cal)], cal)
    assert (result.level, result.speed_scale, result.reason) == (
        SafetyLevel.DANGER,
        0.0,
        "implausible_skeleton",
    )
    assert result.separation_m is None and result.closest is None


def test_outside_the_cell_bounds_is_implausible() -> None:
    mon = _ready(bounds=((-5.0, -5.0, -0.5), (5.0, 5.0, 3.0)))
    assert _frame(mon, 0.0, -3.5).reason == "clear"
    assert _frame(mon, 0.05, -6.0).reason == "implausible_skeleton"


def test_the_most_severe_fresh_camera_wins() -> None:
    mon = _ready()
    near, far = calibration(cid="near"), calibration(cid="far")
    mon.update_robot("panda", 0.0, HOME, ZERO)
    far_body = body(standing(2.5, -3.0, FACING_ROBOT), far, "f")
    near_body = body(standing(0.0, -1.7, FACING_ROBOT), near, "n")
    assert mon.update_camera("far", 0.0, 1_000.0, [far_body], far).reason == "clear"
    both = mon.update_camera("near", 0.01, 1_000.01, [near_body], near)
    assert both.level == SafetyLevel.CAUTION
    assert mon.update_camera("far", 0.02, 1_000.02, [far_body], far).level == SafetyLevel.CAUTION
    # The near camera's frame goes stale: only the far camera is fresh.
    mon.update_robot("panda", 0.25, HOME, ZERO)
    assert mon.update_camera("far", 0.25, 1_000.25, [far_body], far).reason == "clear"


def test_speed_scale_falls_linearly_across_the_band() -> None:
    params = ProtectiveParams()
    mon = _ready(params)
    results = [_frame(mon, 0.1 * k, y) for k, y in enumerate(np.linspace(-2.2, -1.2, 11))]
    for r in results:
        expected = np.clip((r.separation_m - r.protective_m) / params.margin, 0.0, 1.0)
        assert r.speed_scale == pytest.approx(expected)
        level = {1.0: SafetyLevel.SAFE, 0.0: SafetyLevel.DANGER}.get(r.speed_scale)
        assert r.level == (level or SafetyLevel.CAUTION)
    assert {r.level for r in results} == set(SafetyLevel)


def test_lean_in_goes_from_full_speed_to_caution_to_stop() -> None:
    """A person walks up and leans their head toward the arm: scale 1 -> (0, 1) -> 0."""
    mon = _ready()
    results = []
    t = 0.0
    for y in np.linspace(-2.6, -1.1, 46):  # walking at ~1 m/s
        results.append(_frame(mon, t, y))
        t += 1 / 30
    for lean in np.linspace(0.0, 0.9, 20):
        results.append(_frame(mon, t, -1.1, lean=lean))
        t += 1 / 30
    scales = [r.speed_scale for r in results]
    assert scales[0] == 1.0 and scales[-1] == 0.0
    assert any(0.0 < s < 1.0 for s in scales)
    first_caution = next(i for i, s in enumerate(scales) if s < 1.0)
    first_stop = next(i for i, s in enumerate(scales) if s == 0.0)
    assert first_caution < first_stop
    assert all(s == 0.0 for s in scales[first_stop:])
    last = results[-1]
    assert last.closest is not None and last.closest.human_part in {"head", "neck", "torso"}
    assert last.separation_m is not None and last.separation_m < 0.5


def test_it_is_safe_to_call_from_several_threads() -> None:
    mon = _ready()
    errors: list[BaseException] = []

    def frames() -> None:
        try:
            for k in range(50):
                _frame(mon, k * 0.01, -2.0)
        except BaseException as exc:  # pragma: no cover - reported below
            errors.append(exc)

    def ticks() -> None:
        try:
            for k in range(200):
                mon.evaluate(k * 0.0025)
        except BaseException as exc:  # pragma: no cover
            errors.append(exc)

    threads = [threading.Thread(target=frames), threading.Thread(target=ticks)]
    for th in threads:
        th.start()
    for th in threads:
        th.join()
    assert errors == []


def test_the_human_speed_is_measured_along_the_closest_pair() -> None:
    mon = _ready()
    results = [_frame(mon, k / 30, -2.8 + k / 30) for k in range(10)]  # 1 m/s toward the arm
    assert results[0].v_human is None  # one frame: unknown (S_p takes it as approaching)
    assert results[-1].v_human == pytest.approx(1.0, abs=0.1)
    # Walking away: negative; with the conservative floor S_p still uses 1.6 m/s.
    always = ProtectiveParams(v_h_floor="always")
    away = _ready(always)
    last = [_frame(away, k / 30, -2.0 - k / 30) for k in range(10)][-1]
    assert last.v_human == pytest.approx(-1.0, abs=0.1)
    assert last.protective_m == pytest.approx(protective_distance(always, None, 0.0))
    # With the floor only when approaching (the default), walking away gives v_h = 0.
    params = ProtectiveParams()
    assert params.v_h_floor == "approaching"
    away = _ready(params)
    last = [_frame(away, k / 30, -2.0 - k / 30) for k in range(10)][-1]
    assert last.protective_m == pytest.approx(protective_distance(params, -1.0, 0.0))


def test_the_robot_moving_toward_the_person_widens_s_p() -> None:
    params = ProtectiveParams()
    mon = _ready(params)
    still = _frame(mon, 0.0, -1.9)
    # Joint 1 turns the arm about the vertical; joint 2 pitches it forward, toward the person.
    mon.update_robot("panda", 0.01, HOME, [0, 1.0, 0, 0, 0, 0, 0])
    moving = mon.evaluate(0.01)
    assert moving.v_robot is not None and moving.v_robot > 0.3
    assert moving.protective_m == pytest.approx(
        protective_distance(params, None, moving.v_robot), abs=1e-9
    )
    assert moving.protective_m > still.protective_m
    # The other way: moving away does not shrink S_p.
    mon.update_robot("panda", 0.02, HOME, [0, -1.0, 0, 0, 0, 0, 0])
    assert mon.evaluate(0.02).protective_m == pytest.approx(still.protective_m)


def test_the_robot_pose_at_evaluation_is_the_newest_telemetry() -> None:
    mon = _ready()
    first = _frame(mon, 0.0, -1.6)
    bent = HOME + np.array([0, 0.6, 0, 0, 0, 0, 0])  # leaning toward the person
    mon.update_robot("panda", 0.05, bent, ZERO)
    later = mon.evaluate(0.05)
    assert later.separation_m < first.separation_m - 0.1


def test_an_inferred_closest_joint_carries_the_larger_uncertainty() -> None:
    params = ProtectiveParams()
    states = np.full(25, 2, dtype=np.uint8)
    states[[Joint.HEAD, Joint.NECK, Joint.SPINE_SHOULDER, Joint.SPINE_MID]] = 1
    tracked = _frame(_ready(params), 0.0, -1.3, lean=0.6)
    inferred = _frame(_ready(params), 0.0, -1.3, lean=0.6, tracked=states)
    assert tracked.closest.human_part in {"head", "neck", "torso"}
    assert inferred.protective_m - tracked.protective_m == pytest.approx(
        params.z_d_inferred - params.z_d
    )


def test_a_missing_joint_is_covered_by_its_reach_sphere() -> None:
    states = np.full(25, 2, dtype=np.uint8)
    arm = [Joint.WRIST_RIGHT, Joint.HAND_RIGHT, Joint.HAND_TIP_RIGHT, Joint.THUMB_RIGHT]
    states[arm] = 0
    seen = _frame(_ready(), 0.0, -1.9)
    unseen = _frame(_ready(), 0.0, -1.9, tracked=states)
    assert unseen.separation_m < seen.separation_m
    assert unseen.closest.human_part.endswith("_unseen")


def test_frames_out_of_order_are_ignored() -> None:
    mon = _ready()
    cal = calibration()
    near = body(standing(0.0, -1.0, FACING_ROBOT), cal)
    far = body(standing(0.0, -3.5, FACING_ROBOT), cal)
    assert mon.update_camera("cam0", 0.0, 1_000.0, [near], cal).level == SafetyLevel.DANGER
    late = mon.update_camera("cam0", 0.01, 999.9, [far], cal)  # captured before the last
    assert late.level == SafetyLevel.DANGER and late.captured_at == 1_000.0


def test_several_bodies_the_nearest_decides() -> None:
    mon = _ready()
    cal = calibration()
    bodies = [
        body(standing(2.0, -3.0, FACING_ROBOT), cal, "far"),
        body(standing(0.0, -1.7, FACING_ROBOT), cal, "near"),
    ]
    result = mon.update_camera("cam0", 0.0, 1_000.0, bodies, cal)
    alone = _frame(_ready(), 0.0, -1.7)
    assert result.separation_m == pytest.approx(alone.separation_m)


def test_world_from_camera_places_the_joints() -> None:
    """The same world skeleton through two different camera poses gives the same result."""
    from tests.edge.separation.scene import yaw_transform

    other = yaw_transform((2.0, -2.0, 1.5), 2.0)
    a = _frame(_ready(), 0.0, -1.7)
    b = _frame(_ready(), 0.0, -1.7, cal=calibration(other))
    assert b.separation_m == pytest.approx(a.separation_m, abs=1e-5)


def test_bounds_come_from_the_argument_or_the_human_params() -> None:
    from edge.separation import HumanParams

    box = ((-5.0, -5.0, -0.5), (5.0, 5.0, 3.0))
    assert SeparationMonitor("c", ProtectiveParams(), bounds=box).human.bounds == box
    human = HumanParams(bounds=box)
    assert SeparationMonitor("c", ProtectiveParams(), human=human).human.bounds == box
    with pytest.raises(ValueError, match="bounds"):
        SeparationMonitor("c", ProtectiveParams(), bounds=((1, 1, 1), (0, 0, 0)))


def test_someone_seen_while_the_robot_was_unknown_is_held_as_near() -> None:
    mon = SeparationMonitor("cell", ProtectiveParams(), presence_s=1.0)
    mon.set_robot(panda_pose())
    cal = calibration()
    far = body(standing(0.0, -3.5, FACING_ROBOT), cal)
    assert mon.update_camera("cam0", 0.0, 1_000.0, [far], cal).reason == "telemetry_stale"
    # Telemetry resumes, the person has vanished: they may be anywhere near the robot.
    assert _empty(mon, 0.1).reason == "no_fresh_view"
    assert _empty(mon, 1.1).reason == "nobody_seen"


def test_a_gesture_is_not_an_approach_but_its_speed_counts() -> None:
    """With the floor only when approaching, a hand moving toward the robot while the torso
    stands still gives its measured speed, not the 1.6 m/s floor."""
    params = ProtectiveParams(v_h_floor="approaching")
    mon = _ready(params)
    cal = calibration()
    result = None
    for k in range(8):
        joints = standing(0.0, -1.9, FACING_ROBOT)
        hand = [Joint.WRIST_RIGHT, Joint.HAND_RIGHT, Joint.HAND_TIP_RIGHT, Joint.THUMB_RIGHT]
        joints[hand] += (0.0, 0.6 * k / 30, 0.5)  # raised and pushed toward +y at 0.6 m/s
        mon.update_robot("panda", k / 30, HOME, ZERO)
        result = mon.update_camera("cam0", k / 30, 1_000.0 + k / 30, [body(joints, cal)], cal)
    assert result.closest.human_part == "hand_right"
    assert 0.4 < result.v_human < 0.8
    assert result.protective_m == pytest.approx(
        protective_distance(params, result.v_human, result.v_robot, approach=0.0)
    )
    assert result.protective_m < protective_distance(params, 1.6, result.v_robot)


def test_every_reason_is_listed_and_each_unknown_is_a_stop() -> None:
    from edge.separation.monitor import REASONS

    seen = {}
    mon = SeparationMonitor("cell", ProtectiveParams())
    seen["no_robot_calibration"] = mon.evaluate(0.0)
    mon.set_robot(panda_pose())
    seen["telemetry_stale"] = mon.evaluate(0.0)
    mon.update_robot("panda", 0.0, HOME, ZERO)
    seen["no_fresh_view"] = mon.evaluate(0.0)
    seen["nobody_seen"] = _empty(mon, 0.0)
    seen["clear"] = _frame(mon, 0.05, -3.5)
    seen["separation"] = _frame(mon, 0.1, -1.7)
    b = body(standing(0.0, -1.7, FACING_ROBOT), calibration())
    mon.update_robot("panda", 0.15, HOME, ZERO)
    seen["no_camera_calibration"] = mon.update_camera("other", 0.15, 1_000.15, [b], None)
    broken = standing(0.0, -1.7, FACING_ROBOT)
    broken[Joint.KNEE_LEFT] += (0.0, 0.0, 0.6)
    cal = calibration()
    seen["implausible_skeleton"] = _ready().update_camera(
        "cam0", 0.0, 1_000.0, [body(broken, cal)], cal
    )
    faulted = _ready()
    faulted.camera_verdict("cam0", 1_000.0, failed=True)
    seen["camera_fault"] = _empty(faulted, 0.0)
    assert set(seen) == set(REASONS)
    for reason, result in seen.items():
        assert result.reason == reason
        if reason not in ("clear", "separation", "nobody_seen"):
            assert (result.level, result.speed_scale) == (SafetyLevel.DANGER, 0.0)


def test_a_robot_pose_must_be_rigid() -> None:
    from edge.separation import ArmModel, RobotPose

    scaled = np.diag([2.0, 2.0, 2.0, 1.0])
    with pytest.raises(ValueError, match="world_from_base"):
        RobotPose("panda", scaled, ArmModel.panda())
    with pytest.raises(ValueError, match="world_from_base"):
        RobotPose("panda", np.eye(3), ArmModel.panda())


def test_the_reported_separation_is_the_minimum_distance_whichever_pair_decides() -> None:
    # Inferred limbs carry a larger Z_d, so a limb a little farther than the torso decides the
    # speed; the separation reported stays the minimum distance and its pair, and the
    # protective distance is the one that gives the same verdict at that distance.
    tracked = np.ones(25, dtype=np.int64)
    torso = [
        Joint.SPINE_BASE,
        Joint.SPINE_MID,
        Joint.SPINE_SHOULDER,
        Joint.NECK,
        Joint.HIP_LEFT,
        Joint.HIP_RIGHT,
        Joint.SHOULDER_LEFT,
        Joint.SHOULDER_RIGHT,
    ]
    tracked[torso] = 2
    exact = _frame(_ready(), 0.0, -1.7)
    mixed = _frame(_ready(), 0.0, -1.7, tracked=tracked)
    assert exact.closest.human_part == mixed.closest.human_part == "torso"
    assert mixed.separation_m == pytest.approx(exact.separation_m)
    assert 0.0 < mixed.speed_scale < exact.speed_scale < 1.0
    assert mixed.protective_m > exact.protective_m
    margin = ProtectiveParams().margin
    for r in (exact, mixed):
        assert r.speed_scale == pytest.approx((r.separation_m - r.protective_m) / margin)


def test_robot_capsules_for_viewers_are_the_models_at_the_newest_q_in_the_world() -> None:
    mon = SeparationMonitor("cell-1", ProtectiveParams())
    assert mon.robot_capsules() == []
    pose = panda_pose()
    mon.set_robot(pose)
    assert mon.robot_capsules() == []  # placed, but no telemetry yet
    mon.update_robot("panda", 0.0, HOME, ZERO)
    ((robot, ends, radii, links),) = mon.robot_capsules()
    want_ends, want_radii, want_links = pose.model.capsules(HOME, pose.world_from_base)
    assert robot == "panda" and np.allclose(ends, want_ends) and np.allclose(radii, want_radii)
    assert links == tuple(pose.model.link_names[int(k)] for k in want_links)


def test_the_verdict_carries_the_newest_fresh_capture() -> None:
    # cam0 saw someone near (it decides), cam1's newer frame is clear: the verdict rests on
    # both views, so its captured_at is cam1's (the guard's captured_at, docs/wire.md).
    mon = _ready()
    cal = calibration()
    near = body(standing(0.0, -1.0, FACING_ROBOT), cal)
    far = body(standing(0.0, -3.5, FACING_ROBOT), cal)
    assert mon.update_camera("cam0", 0.0, 1_000.0, [near], cal).level == SafetyLevel.DANGER
    both = mon.update_camera("cam1", 0.01, 1_000.01, [far], cal)
    assert both.level == SafetyLevel.DANGER and both.captured_at == 1_000.01


# --- the predictor's camera verdicts: a failing camera's empty view is unknown ---------------


def test_a_camera_the_predictor_says_fail_and_that_shows_nobody_is_a_camera_fault() -> None:
    # A black or frozen camera whose tracker reports nobody used to read as nobody_seen.
    mon = _ready()
    assert _empty(mon, 0.0).reason == "nobody_seen"
    mon.camera_verdict("cam0", 1_000.0, failed=True)
    result = _empty(mon, 0.05)
    assert (result.level, result.speed_scale, result.reason) == (
        SafetyLevel.DANGER,
        0.0,
        "camera_fault",
    )
    mon.camera_verdict("cam0", 999.0, failed=False)  # older than the fail: ignored
    assert mon.evaluate(0.06).reason == "camera_fault"
    mon.camera_verdict("cam0", 1_000.1, failed=False)  # the next tick sees the cell again
    assert _empty(mon, 0.1).reason == "nobody_seen"


def test_a_faulted_camera_that_shows_someone_is_judged_on_its_skeletons() -> None:
    mon = _ready()
    mon.camera_verdict("cam0", 1_000.0, failed=True)
    assert _frame(mon, 0.0, -3.5).reason == "clear"


def test_another_working_camera_takes_over_for_a_faulted_one() -> None:
    mon = _ready()
    mon.camera_verdict("cam0", 1_000.0, failed=True)
    _empty(mon, 0.0, camera="cam0")
    assert _empty(mon, 0.01, camera="cam1").reason == "nobody_seen"  # cam1 covers cam0
    assert _frame(mon, 0.02, -3.5, camera="cam1").reason == "clear"
    mon.camera_verdict("cam1", 1_000.03, failed=True)
    assert _empty(mon, 0.03, camera="cam1").reason == "camera_fault"  # both down


def test_only_a_camera_allowed_to_take_over_covers_a_faulted_one() -> None:
    mon = _ready(takeover={"cam0": ["cam1"]})
    mon.camera_verdict("cam0", 1_000.0, failed=True)
    _empty(mon, 0.0, camera="cam0")
    assert _frame(mon, 0.01, -3.5, camera="cam2").reason == "camera_fault"  # not allowed
    assert _empty(mon, 0.02, camera="cam1").reason == "clear"  # covered: cam2's view decides


def test_a_danger_seen_by_another_camera_keeps_its_reason_beside_a_camera_fault() -> None:
    mon = _ready(takeover={})
    mon.camera_verdict("cam0", 1_000.0, failed=True)
    _empty(mon, 0.0, camera="cam0")
    result = _frame(mon, 0.01, -0.5, camera="cam1")
    assert (result.level, result.reason) == (SafetyLevel.DANGER, "separation")
