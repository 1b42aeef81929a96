"""The benchmark's pre-rendered synthetic cameras: one loop of the cell, held in memory."""

from __future__ import annotations

from edge.sources.synthetic import SyntheticCell
from hrc.benchmarks.cameras import Prerendered
from shared.wire import Frame, JointSamples


def test_one_loop_of_every_camera_and_the_robot_is_rendered_once_and_replayed() -> None:
    cell = SyntheticCell(cell="c", cameras=["cam-0", "cam-1"], robot="r", duration_s=None,
                         size=(160, 90))  # fmt: skip
    loop = Prerendered(cell, 0.5)
    first, again = list(loop.schedule()), list(loop.schedule())
    assert loop.period == 0.5 and loop.keys() == cell.keys()
    assert [id(i) for i in first] == [id(i) for i in again]  # not rendered twice
    assert all(0 <= item.at < 0.5 for item in first)
    frames = [i for i in first if isinstance(i.message, Frame)]
    assert len(frames) == 2 * 15  # two cameras, 30 fps, half a second
    assert any(isinstance(i.message, JointSamples) for i in first)
