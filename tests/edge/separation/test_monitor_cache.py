"""SeparationMonitor's cached opinions give exactly what recomputing every view gives."""

from __future__ import annotations

import math
from collections import Counter

import numpy as np
import pytest

from edge.separation import ProtectiveParams, SeparationMonitor
from tests.edge.separation.scene import (
    HOME,
    body,
    calibration,
    camera_pose,
    panda_pose,
    standing,
    yaw_transform,
)

CAMERAS = 4


def _calibrations():
    """Four cameras around the robot, 90 degrees apart."""
    out = {}
    for k in range(CAMERAS):
        cid = f"cam{k}"
        out[cid] = calibration(yaw_transform((0.0, 0.0, 0.0), k * math.pi / 2) @ camera_pose(), cid)
    return out


def _pair(**kwargs) -> tuple[SeparationMonitor, SeparationMonitor]:
    cached = SeparationMonitor("cell", ProtectiveParams(), **kwargs)
    fresh = SeparationMonitor("cell", ProtectiveParams(), cache=False, **kwargs)
    return cached, fresh


def _fields(result):
    return (
        result.level,
        result.speed_scale,
        result.separation_m,
        result.protective_m,
        result.closest,
        result.reason,
        result.v_human,
        result.v_robot,
        result.captured_at,
    )


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_cached_opinions_equal_recomputed_over_a_random_sequence(seed: int) -> None:
    rng = np.random.default_rng(seed)
    cals = _calibrations()
    cached, fresh = _pair()
    calls = {"n": 0}
    compute = cached._separation

    def counted(view, robot):
        calls["n"] += 1
        return compute(view, robot)

    cached._separation = counted
    for mon in (cached, fresh):
        mon.set_robot(panda_pose())
    people = {c: np.array([rng.uniform(-1.5, 1.5), rng.uniform(-2.5, -0.4)]) for c in cals}
    q, dq = HOME.copy(), np.zeros(7)
    t = 0.0
    last_capture = dict.fromkeys(cals, 0.0)
    evaluations = 0
    seen = Counter()
    for step in range(600):
        gaps = [1 / 120, 1 / 240, 0.0, 0.03, 0.15, 0.4]
        t += rng.choice(gaps, p=[0.6, 0.2, 0.05, 0.1, 0.04, 0.01])
        # Telemetry: a moving arm, a stationary one (same values, a new sample time), none.
        kind = rng.choice(["move", "still", "none", "late"], p=[0.3, 0.35, 0.3, 0.05])
        if kind == "move":
            dq = rng.normal(0.0, 0.5, 7) if rng.random() < 0.7 else np.zeros(7)
            q = q + dq / 120.0
        if kind != "none":
            sample_t = t - (0.2 if kind == "late" else 0.0)  # late: out of order, ignored
            for mon in (cached, fresh):
                mon.update_robot("panda", sample_t, q, dq)
        if rng.random() < 0.01:  # a new calibration (a new pose object) for the same robot
            pose = panda_pose()
            for mon in (cached, fresh):
                mon.set_robot(pose)
        if rng.random() < 0.15:  # a tick between frames
            now = t + rng.uniform(0.0, 0.05)
            a, b = cached.evaluate(now), fresh.evaluate(now)
            assert _fields(a) == _fields(b), step
            seen[a.reason] += 1
            evaluations += 1
            continue
        camera = f"cam{int(rng.integers(CAMERAS))}"
        cal = cals[camera]
        people[camera] += rng.normal(0.0, 0.03, 2)
        people[camera] = np.clip(people[camera], [-2.0, -3.0], [2.0, -0.2])
        kinds = ["one", "two", "empty", "giant", "uncalibrated", "old"]
        what = rng.choice(kinds, p=[0.6, 0.15, 0.1, 0.05, 0.05, 0.05])
        bodies = []
        if what in ("one", "two", "giant", "uncalibrated"):
            x, y = people[camera]
            joints = standing(x, y, math.pi / 2, lean=rng.uniform(0.0, 0.4))
            if what == "giant":
                joints = joints * 3.0
            bodies.append(body(joints, cal, "b0"))
        if what == "two":
            bodies.append(body(standing(-1.0, -1.8, math.pi / 2), cal, "b1"))
        captured = 1_000.0 + t
        if what == "old":
            captured = last_capture[camera] - 0.01  # captured before the latest: ignored
        last_capture[camera] = max(last_capture[camera], captured)
        use_cal = None if what == "uncalibrated" else cal
        a = cached.update_camera(camera, t, captured, bodies, use_cal)
        b = fresh.update_camera(camera, t, captured, bodies, use_cal)
        assert _fields(a) == _fields(b), step
        seen[a.reason] += 1
        assert cached._last_inside == fresh._last_inside, step
        evaluations += 1
    # The sequence went through the rules: distances and the unknowns.
    wanted = {"separation", "clear", "telemetry_stale", "implausible_skeleton", "no_fresh_view"}
    assert wanted <= set(seen), seen
    # The cache did its work: far fewer separations than opinions the evaluations used.
    assert 0 < calls["n"] < evaluations * 2


def test_same_telemetry_values_reuse_and_any_change_recomputes() -> None:
    cal = calibration()
    mon = SeparationMonitor("cell", ProtectiveParams())
    mon.set_robot(panda_pose())
    mon.update_robot("panda", 0.0, HOME, np.zeros(7))
    calls = {"n": 0}
    compute = mon._separation

    def counted(view, robot):
        calls["n"] += 1
        return compute(view, robot)

    mon._separation = counted
    person = [body(standing(0.0, -1.0, math.pi / 2), cal)]
    first = mon.update_camera("cam0", 0.0, 1_000.0, person, cal)
    assert calls["n"] == 1 and first.reason in ("separation", "clear")
    assert mon.evaluate(0.01) == first  # same view, same sample
    mon.update_robot("panda", 0.02, HOME, np.zeros(7))  # a new sample, the arm still
    assert mon.evaluate(0.03) == first and calls["n"] == 1
    moved = HOME.copy()
    moved[0] += 1e-9
    mon.update_robot("panda", 0.04, moved, np.zeros(7))
    mon.evaluate(0.05)
    assert calls["n"] == 2
    mon.update_robot("panda", 0.06, moved, np.full(7, 1e-9))  # only dq changed
    mon.evaluate(0.07)
    assert calls["n"] == 3
    mon.set_robot(panda_pose())  # a new calibration
    mon.evaluate(0.08)
    assert calls["n"] == 4
    mon.update_camera("cam0", 0.09, 1_000.09, person, cal)  # a new frame
    assert calls["n"] == 5
    # Stale telemetry is judged every time, whatever is cached.
    assert mon.evaluate(0.2).reason == "telemetry_stale"


_PAIRED = Counter()


class _Paired:
    """A cached and an uncached monitor fed the same calls; each result must be the same."""

    def __init__(self, cell, params, **kwargs) -> None:
        self.cached = SeparationMonitor(cell, params, **kwargs)
        self.fresh = SeparationMonitor(cell, params, cache=False, **kwargs)

    def set_robot(self, pose) -> None:
        self.cached.set_robot(pose)
        self.fresh.set_robot(pose)

    def update_robot(self, robot, t, q, dq) -> None:
        self.cached.update_robot(robot, t, q, dq)
        self.fresh.update_robot(robot, t, q, dq)
        if robot in self.cached._poses:  # a tick after every sample: the view is unchanged
            self._same(self.cached.evaluate(t), self.fresh.evaluate(t))

    def update_camera(self, *args):
        return self._same(self.cached.update_camera(*args), self.fresh.update_camera(*args))

    def _same(self, a, b):
        assert _fields(a) == _fields(b)
        assert self.cached._last_inside == self.fresh._last_inside
        _PAIRED["calls"] += 1
        return a


def test_cached_opinions_equal_recomputed_on_a_twin_recording(safety_recording, monkeypatch):
    import edge.evaluation.separation as evaluation

    monkeypatch.setattr(evaluation, "SeparationMonitor", _Paired)
    tally = evaluation.replay_separation(safety_recording.path)
    assert tally.frames > 0 and _PAIRED["calls"] > tally.frames
    assert tally.reasons["separation"] + tally.reasons["clear"] > 0
