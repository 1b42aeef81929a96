"""The benchmark's pre-rendered synthetic cameras: one loop of the cell, held in memory."""

from __future__ import annotations

from edge.sources.synthetic import SyntheticCell
from hrc.benchmarks.e2e_cameras import Dark, Prerendered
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


def test_dark_spans_silence_every_key_and_count_across_passes() -> None:
    cell = SyntheticCell(cell="c", cameras=["cam-0"], robot="r", duration_s=None, size=(160, 90))
    loop = Prerendered(cell, 0.5)
    dark = Dark(loop, after=0.2, every=0.5, length=0.2, count=2)  # [0.2, 0.4), [0.7, 0.9)
    first, second, third = (list(dark.schedule()) for _ in range(3))
    assert dark.period == 0.5 and dark.keys() == loop.keys()
    assert not [i for i in first if 0.2 <= i.at < 0.4]
    assert not [i for i in second if 0.2 <= i.at < 0.4]  # stream 0.7..0.9
    assert [i for i in second if i.at < 0.2] and [i for i in second if i.at >= 0.4]
    assert len(third) == len(list(loop.schedule()))  # after the last span: everything
