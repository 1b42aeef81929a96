"""``hrc bench reaction`` with the real processes: one camera, tiny models, two losses."""

from __future__ import annotations

import json

import pytest

from hrc.benchmarks.reaction import main


@pytest.mark.timeout(300)
def test_every_frame_has_a_reaction_and_each_perception_loss_stops_the_robot(
    exported_models, capsys: pytest.CaptureFixture[str]
) -> None:
    argv = ["--models", str(exported_models["tiny"]), "--cameras", "1", "--duration", "3",
            "--warmup", "4", "--darks", "2", "--dark-for", "2.8", "--dark-every", "4.8",
            "--model-repeat", "2", "--json"]  # fmt: skip
    assert main(argv) == 0
    report = json.loads(capsys.readouterr().out)
    assert len(report["loadavg_before"]) == len(report["loadavg_after"]) == 3
    assert report["machine"]["load"] == report["loadavg_before"]
    (run,) = report["runs"]
    assert run["cameras"] == 1 and run["stride"] >= 1
    frames = run["frame_reaction_ms"]
    # every frame of the window (30 fps for 3 s, about 90), each reaching the robot
    assert run["frames"] == frames["n"] + run["frames_not_at_robot"] and frames["n"] > 30
    assert 0 <= frames["p50"] <= frames["p99"] <= frames["max"]
    # a frame waits for a tick at or after it, so it reacts no sooner than a tick's newest
    assert frames["max"] >= run["tick_latency_ms"]["max"]
    loss = run["loss_stop"]
    assert loss["silences"] == 2 and loss["stopped"] == 2  # each loss: a stop at the robot
    assert 0 <= loss["by_client"] <= 2
    assert 0 < loss["reaction_ms"]["p50"] <= loss["reaction_ms"]["max"]
    # the newest judged capture is no later than the newest published one
    assert loss["from_last_tick_ms"]["n"] == 2
    assert loss["from_last_tick_ms"]["max"] >= loss["reaction_ms"]["max"]
