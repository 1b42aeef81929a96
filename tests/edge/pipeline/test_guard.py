"""The guard thread's handoff and publishing, with a stand-in monitor (the geometry is
edge.separation's own tests): every frame published, coalescing counted, interval stops,
seq, robot calibration and telemetry routed, a failing monitor published as a stop."""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass

import numpy as np
import pytest

from edge.errors import ZenohError
from edge.metrics import EdgeMetrics
from edge.pipeline.guard import GuardLoop, to_message
from edge.pipeline.ingest import Ingest
from shared.calibration import IDENTITY_4X4, RobotCalibration
from shared.guard import GuardMessage
from shared.keys import camera_frame_key, robot_calibration_key, robot_joints_key
from shared.wire import JointSamples, encode_frame, encode_joints, encode_robot_calibration
from tests.edge.support.frames import calibration, frame
from tests.polling import wait_until


@dataclass
class Pair:
    human_part: str
    robot_link: str


@dataclass
class Result:
    level: str
    speed_scale: float
    separation_m: float | None
    protective_m: float | None
    closest: Pair | None
    reason: str
    captured_at: float | None = None


class FakeMonitor:
    """Records calls; ``update_camera`` says caution at 0.5, ``evaluate`` no_fresh_view."""

    def __init__(self, cell: str) -> None:
        self.cell = cell
        self.calls: list[tuple] = []
        self.fail = False

    def set_robot(self, pose) -> None:
        self.calls.append(("set_robot", pose))

    def update_robot(self, robot, t, q, dq) -> None:
        self.calls.append(("update_robot", robot, t, np.asarray(q).copy()))

    def update_camera(self, camera, t, captured_at, bodies, calibration):
        self.calls.append(("update_camera", camera, t, captured_at, len(bodies), calibration))
        if self.fail:
            raise RuntimeError("boom")
        return Result("caution", 0.5, 0.8, 0.6, Pair("head", "panda_link5"), "separation",
                      captured_at)  # fmt: skip

    def evaluate(self, now):
        self.calls.append(("evaluate", now))
        return Result("danger", 0.0, None, None, None, "no_fresh_view")

    def camera_verdict(self, camera, captured_at, failed) -> None:
        self.calls.append(("camera_verdict", camera, captured_at, failed))


class Published:
    def __init__(self) -> None:
        self.messages: list[tuple[str, GuardMessage]] = []
        self.lock = threading.Lock()

    def __call__(self, cell: str, payload: bytes) -> None:
        with self.lock:
            self.messages.append((cell, GuardMessage.decode(payload)))


def loop(**kw) -> tuple[GuardLoop, dict[str, FakeMonitor], Published]:
    monitors: dict[str, FakeMonitor] = {}

    def monitor_for(cell: str) -> FakeMonitor:
        monitors[cell] = FakeMonitor(cell)
        return monitors[cell]

    def pose_for(c: RobotCalibration):
        if c.model != "panda":
            raise LookupError(f"no URDF for model {c.model!r}")
        return ("pose", c.robot_id, c.world_from_robot_base)

    published = Published()
    metrics = kw.pop("metrics", EdgeMetrics())
    guard = GuardLoop(monitor_for=monitor_for, pose_for=pose_for, publish=published,
                      metrics=metrics, edge_id="e1", cells=kw.pop("cells", ["cell-1"]),
                      **kw)  # fmt: skip
    return guard, monitors, published


def metric(guard: GuardLoop, name: str, **labels) -> float:
    return guard.metrics.registry.get_sample_value(name, labels) or 0.0


def robot_cal(robot: str = "panda", model: str = "panda") -> RobotCalibration:
    return RobotCalibration(robot_id=robot, model=model, world_from_robot_base=IDENTITY_4X4,
                            calibration_id="base-1")  # fmt: skip


def samples(t: float, q: float = 0.1) -> JointSamples:
    z = np.zeros((2, 7))
    return JointSamples(0, np.array([t - 0.005, t]), z, z, np.full((2, 7), q), z)


def test_every_frame_is_evaluated_and_published_with_its_capture_time() -> None:
    guard, monitors, published = loop(interval_s=10.0)
    now = time.time()
    guard.step()  # the configured cell's first interval message
    published.messages.clear()
    guard.on_frame("cell-1", "cam0", now - 0.05, (), None)
    guard.on_frame("cell-1", "cam1", now - 0.04, (), None)
    assert guard.step() == 2
    cells = [c for c, _ in published.messages]
    assert cells == ["cell-1", "cell-1"]
    first, second = (m for _, m in published.messages)
    assert (first.level, first.speed_scale, first.reason) == ("caution", 0.5, "separation")
    assert first.captured_at == pytest.approx(now - 0.05)
    assert first.closest.human_part == "head" and first.valid_for_s == 0.2
    assert second.seq > first.seq
    # the monitor's clock: the capture mapped onto the edge's monotonic clock, 50 ms back
    call = monitors["cell-1"].calls[-2]
    assert call[0] == "update_camera" and call[1] == "cam0"
    assert time.monotonic() - call[2] == pytest.approx(0.05, abs=0.03)
    assert metric(guard, "hrc_edge_guard_published_total", cell="cell-1", why="frame") == 2
    assert metric(guard, "hrc_edge_guard_level", cell="cell-1") == 1
    assert metric(guard, "hrc_edge_guard_seconds_count") == 3


def test_a_newer_frame_of_a_camera_replaces_a_pending_one_and_is_counted() -> None:
    guard, monitors, _ = loop(interval_s=10.0)
    now = time.time()
    for i in range(5):
        guard.on_frame("cell-1", "cam0", now + i / 30, (), None)
    guard.step()
    frames = [c for c in monitors["cell-1"].calls if c[0] == "update_camera"]
    assert len(frames) == 1 and frames[0][3] == pytest.approx(now + 4 / 30)
    assert metric(guard, "hrc_edge_guard_frames_skipped_total", reason="coalesced") == 4


def test_cameras_beyond_the_bound_are_counted_not_held() -> None:
    guard, _, _ = loop(max_cameras=2, interval_s=10.0)
    for camera in ("a", "b", "c"):
        guard.on_frame("cell-1", camera, time.time(), (), None)
    assert metric(guard, "hrc_edge_guard_frames_skipped_total", reason="too_many_cameras") == 1


def test_without_frames_each_cell_gets_the_monitors_verdict_every_interval() -> None:
    guard, monitors, published = loop(interval_s=0.05)
    guard.start()
    try:
        wait_until(lambda: len(published.messages) >= 3, timeout=5, what="interval messages")
    finally:
        guard.stop()
    assert guard.alive is False
    m = published.messages[0][1]
    assert (m.level, m.speed_scale, m.reason, m.captured_at) == (
        "danger", 0.0, "no_fresh_view", None,
    )  # fmt: skip
    seqs = [m.seq for _, m in published.messages]
    assert seqs == sorted(set(seqs))
    assert any(c[0] == "evaluate" for c in monitors["cell-1"].calls)


def test_seq_starts_from_the_boot_time_in_microseconds_and_only_grows() -> None:
    guard, _, published = loop(interval_s=0.0)
    before = int(time.time() * 1e6)
    guard.step()
    guard.step()
    first, second = (m.seq for _, m in published.messages)
    assert first >= before - 1 and second > first
    # a restarted edge (a new loop) continues above the old one's seqs
    again, _, republished = loop(interval_s=0.0)
    again.step()
    assert republished.messages[0][1].seq > second


def test_robot_calibration_and_telemetry_reach_the_cells_monitor() -> None:
    guard, monitors, _ = loop(interval_s=10.0)
    guard.on_robot_calibration("cell-1", "panda", robot_cal())
    guard.on_joints("cell-1", "panda", samples(time.time(), q=0.3))
    guard.on_joints("cell-1", "panda", samples(time.time() - 1.0, q=0.9))  # late: ignored
    guard.step()
    calls = monitors["cell-1"].calls
    assert calls[0] == ("set_robot", ("pose", "panda", IDENTITY_4X4))
    robot = [c for c in calls if c[0] == "update_robot"]
    assert len(robot) == 1 and robot[0][1] == "panda"
    np.testing.assert_allclose(robot[0][3], 0.3)


def test_a_model_the_edge_cannot_resolve_or_a_wrong_robot_id_is_counted() -> None:
    guard, monitors, _ = loop(interval_s=10.0)
    guard.on_robot_calibration("cell-1", "arm2", robot_cal("arm2", model="kuka_iiwa"))
    guard.on_robot_calibration("cell-1", "panda", robot_cal("other"))
    guard.step()
    assert not [c for c in monitors["cell-1"].calls if c[0] == "set_robot"]
    assert metric(guard, "hrc_edge_guard_errors_total", reason="robot_model") == 1
    assert metric(guard, "hrc_edge_guard_errors_total", reason="robot_id") == 1


def test_a_failing_monitor_is_published_as_a_stop_and_the_loop_goes_on() -> None:
    guard, monitors, published = loop(interval_s=10.0)
    guard.step()
    monitors["cell-1"].fail = True
    guard.on_frame("cell-1", "cam0", time.time(), (), None)
    guard.step()
    m = published.messages[-1][1]
    assert (m.level, m.speed_scale, m.reason) == ("danger", 0.0, "guard_error")
    assert metric(guard, "hrc_edge_guard_errors_total", reason="monitor") == 1
    monitors["cell-1"].fail = False
    guard.on_frame("cell-1", "cam0", time.time(), (), None)
    guard.step()
    assert published.messages[-1][1].reason == "separation"


def test_a_publish_failure_is_counted_and_does_not_spin() -> None:
    guard, _, _ = loop(interval_s=10.0)

    def broken(cell, payload):
        raise ZenohError("zenoh put on 'hrc/cell-1/guard' failed: session closed")

    guard.publish = broken
    assert guard.step() == 0
    assert guard.step() == 0  # the interval message is not retried at once
    assert metric(guard, "hrc_edge_guard_errors_total", reason="publish") == 1


def test_a_result_that_is_not_a_clean_verdict_becomes_a_stop() -> None:
    bad = Result("caution", float("nan"), 0.5, 0.4, None, "Odd Reason!")
    m = to_message(bad, cell="c", edge_id="e", seq=1, sent_at=1.0, valid_for_s=0.2)
    assert (m.level, m.speed_scale, m.reason) == ("danger", 0.0, "odd_reason")
    danger = Result("danger", 0.7, 0.1, 0.4, None, "separation")
    assert to_message(danger, cell="c", edge_id="e", seq=1, sent_at=1.0,
                      valid_for_s=0.2).speed_scale == 0.0  # fmt: skip


def test_the_ingest_callbacks_feed_the_guard_without_waiting() -> None:
    guard, monitors, published = loop(interval_s=10.0, cells=["*"])
    ingest = Ingest(metrics=guard.metrics, contact=None, cells=["*"], rgb_history=60,
                    skeleton_history=300, stride=15, guard=guard)  # fmt: skip
    from shared.keys import camera_calibration_key
    from shared.wire import encode_calibration

    ingest.on_calibration(camera_calibration_key("cell-1", "cam-1"),
                          encode_calibration(calibration()))  # fmt: skip
    ingest.on_calibration(robot_calibration_key("cell-1", "panda"),
                          encode_robot_calibration(robot_cal()))  # fmt: skip
    ingest.on_joints(robot_joints_key("cell-1", "panda"), encode_joints(samples(time.time())))
    ingest.on_frame(camera_frame_key("cell-1", "cam-1"), encode_frame(frame(0, time.time())))
    # a robot calibration on another robot's key is refused at the ingest
    ingest.on_calibration(robot_calibration_key("cell-1", "arm2"),
                          encode_robot_calibration(robot_cal()))  # fmt: skip
    assert metric(guard, "hrc_edge_frames_dropped_total", reason="bad_robot_calibration") == 1
    guard.step()
    kinds = [c[0] for c in monitors["cell-1"].calls]
    assert kinds[:3] == ["set_robot", "update_robot", "update_camera"]
    camera_call = monitors["cell-1"].calls[2]
    assert camera_call[1] == "cam-1" and camera_call[4] == 1  # one body
    assert camera_call[5] is not None and camera_call[5].id == "cal-1"
    assert [m.reason for _, m in published.messages] == ["separation"]


def test_the_tick_reads_the_monitors_verdict_as_the_predictions_separation() -> None:
    from edge.pipeline.guard import to_separation

    guard, _, _ = loop(interval_s=10.0)
    assert guard.evaluate("cell-1") is None  # no monitor yet for that cell
    guard.step()
    verdict = guard.evaluate("cell-1")
    assert (verdict.level, verdict.reason) == ("danger", "no_fresh_view")
    separation = to_separation(verdict)
    assert (separation.level.value, separation.speed_scale, separation.closest) == (
        "danger", 0.0, None,
    )  # fmt: skip
    near = Result("caution", 0.5, 0.8, 0.6, Pair("head", "panda_link5"), "separation")
    message = to_message(near, cell="cell-1", edge_id="e1", seq=1, sent_at=1.0, valid_for_s=0.2)
    assert to_separation(message).closest.robot_link == "panda_link5"


def test_a_cell_whose_monitor_cannot_be_made_is_published_as_a_stop() -> None:
    published = Published()

    def refuse(cell):
        raise ValueError("bad cell bounds")

    guard = GuardLoop(monitor_for=refuse, pose_for=lambda c: None, publish=published,
                      metrics=EdgeMetrics(), edge_id="e1", cells=["cell-1"],
                      interval_s=10.0)  # fmt: skip
    guard.step()
    guard.on_frame("cell-1", "cam0", time.time(), (), None)
    guard.step()
    assert [m.reason for _, m in published.messages] == ["guard_error", "guard_error"]
    assert all(m.speed_scale == 0.0 for _, m in published.messages)
    assert metric(guard, "hrc_edge_guard_errors_total", reason="monitor") == 1


def test_every_reason_the_monitor_gives_is_a_guard_reason_as_it_is() -> None:
    from edge.separation.monitor import REASONS

    for reason in REASONS:
        m = to_message(Result("danger", 0.0, None, None, None, reason), cell="c", edge_id="e",
                       seq=1, sent_at=1.0, valid_for_s=0.2)  # fmt: skip
        assert m.reason == reason


def test_the_last_result_is_kept_by_reference_for_viewers_and_capsules_asked_of_the_monitor():
    guard, monitors, _ = loop(interval_s=10.0)
    assert guard.latest("cell-1") is None and guard.robot_capsules("cell-1") == []
    guard.on_frame("cell-1", "cam0", time.time(), (), None)
    assert guard.step() == 1
    at, result = guard.latest("cell-1")
    assert result.closest == Pair("head", "panda_link5") and at <= time.monotonic()
    assert guard.latest_cells() == ["cell-1"]
    # the fake monitor cannot say (no robot_capsules): nothing, and no error
    assert guard.robot_capsules("cell-1") == []
    monitors["cell-1"].robot_capsules = lambda: [("panda", "ends", "radii", ("link",))]
    assert guard.robot_capsules("cell-1") == [("panda", "ends", "radii", ("link",))]

    def broken():
        raise RuntimeError("boom")

    monitors["cell-1"].robot_capsules = broken
    assert guard.robot_capsules("cell-1") == []  # a viewer's question never fails the guard


def test_the_predictors_camera_verdicts_reach_the_monitor_before_the_frames() -> None:
    guard, monitors, _ = loop(interval_s=10.0)
    guard.camera_verdict("cell-1", "cam0", 100.0, True)
    guard.camera_verdict("cell-1", "cam0", 99.0, False)  # an older tick: the newer stays
    guard.on_frame("cell-1", "cam0", time.time(), (), None)
    guard.step()
    calls = [c[0] for c in monitors["cell-1"].calls]
    assert monitors["cell-1"].calls[0] == ("camera_verdict", "cam0", 100.0, True)
    assert calls.count("camera_verdict") == 1 and calls.index("update_camera") > 0
