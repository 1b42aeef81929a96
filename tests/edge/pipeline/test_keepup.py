"""Whether the models keep up with the cameras, and the stride rule, on a fake clock with
fake model timings."""

from __future__ import annotations

import logging

import pytest

from edge.pipeline.keepup import KeepUp, StrideChange


class Cell:
    """Cameras at ``fps`` each on a fake clock; ``models_vps`` the models' own rate."""

    def __init__(self, cameras: list[str], fps: float = 30.0, **options) -> None:
        self.now = 0.0
        self.fps = fps
        self.frames = {("c", cam): 0 for cam in cameras}
        self.keep = KeepUp(stride=15, clock=lambda: self.now, **options)
        self.changes: list[StrideChange] = []

    def run(self, seconds: float, models_vps: float, step: float = 0.2) -> None:
        for _ in range(round(seconds / step)):
            self.now += step
            for key in self.frames:
                self.frames[key] += round(self.fps * step)
            self.keep.observe_models(2, 2 / models_vps)  # a batch of two at that rate
            self.changes += self.keep.update(dict(self.frames))

    def strides(self) -> dict[str, int]:
        return self.keep.snapshot()["strides"]


def test_it_says_whether_the_models_keep_up_with_what_the_cameras_offer() -> None:
    cell = Cell(["a", "b", "d", "e"], degrade=False)  # 4 x 30 fps / 15 = 8 videos/s offered
    assert cell.keep.snapshot()["keeping_up"] is None  # nothing measured yet
    cell.run(6, models_vps=10.0)
    state = cell.keep.snapshot()
    assert state["keeping_up"] is True
    assert state["offered_vps"] == pytest.approx(8.0)
    assert state["served_vps"] == pytest.approx(10.0)
    assert cell.keep.ratio() == pytest.approx(1.25)
    cell.run(6, models_vps=6.0)
    assert cell.keep.snapshot()["keeping_up"] is False
    assert cell.keep.ratio() == pytest.approx(0.75, rel=0.01)
    assert cell.changes == []  # degrading is off: only reported


def test_the_lowest_priority_camera_slows_first_and_comes_back_when_load_falls() -> None:
    cell = Cell(["a", "b", "d", "e"], priority=["e"], interval_s=2.0, max_tick_s=1.0)
    cell.run(6, models_vps=10.0)
    assert cell.changes == []
    cell.run(4, models_vps=7.0)  # 8 offered: one camera at stride 30 asks for 7 in all
    # "e" is first by priority; of the rest the last heard, "d", slows first
    assert cell.changes == [StrideChange("c", "d", 30)]
    assert cell.strides() == {"c/a": 15, "c/b": 15, "c/d": 30, "c/e": 15}
    assert cell.keep.snapshot()["demand_vps"] == pytest.approx(7.0)
    cell.run(10, models_vps=7.0)
    assert len(cell.changes) == 1  # served == demand: it holds
    cell.run(10, models_vps=5.5)  # behind again: the next one, never past 1 s per tick
    assert cell.changes[1:] == [StrideChange("c", "b", 30), StrideChange("c", "a", 30)]
    cell.run(10, models_vps=3.0)  # the first in priority last; then all at their 1 s limit
    assert cell.changes[3:] == [StrideChange("c", "e", 30)]
    assert set(cell.strides().values()) == {30}
    cell.run(30, models_vps=20.0)  # room again: the highest-priority slowed comes back first
    assert [c.camera for c in cell.changes[4:]] == ["e", "a", "b", "d"]
    assert set(cell.strides().values()) == {15}


def test_steps_are_apart_and_a_small_margin_does_not_restore() -> None:
    cell = Cell(["a", "b"], interval_s=3.0)  # 4 videos/s offered
    cell.run(6, models_vps=3.5)
    assert len(cell.changes) == 1  # one step
    cell.run(1, models_vps=2.0)
    assert len(cell.changes) == 1  # not yet interval_s after it
    cell.run(3, models_vps=2.0)
    assert len(cell.changes) == 2
    cell.run(10, models_vps=3.6)  # 3.6 < 1.25 x 3 asked after a step back: stays
    assert len(cell.changes) == 2


def test_the_log_says_so_once_per_change_not_per_frame(caplog) -> None:
    cell = Cell(["a", "b"], degrade=False)
    with caplog.at_level(logging.INFO, logger="edge.pipeline.keepup"):
        cell.run(10, models_vps=3.0)
        cell.run(10, models_vps=8.0)
        cell.run(10, models_vps=3.0)
    said = [r.getMessage() for r in caplog.records]
    assert len(said) == 3
    assert said[0].startswith("models cannot keep up: 3.0 videos/s served")
    assert "4.0 offered" in said[0]
    assert said[1].startswith("models keep up again")


def test_an_expired_camera_leaves_the_rule() -> None:
    cell = Cell(["a", "b"])
    cell.run(6, models_vps=3.5)
    assert cell.strides()["c/b"] == 30
    del cell.frames[("c", "b")]
    cell.run(6, models_vps=3.5)
    assert cell.strides() == {"c/a": 15}
    assert cell.keep.factors == {}
