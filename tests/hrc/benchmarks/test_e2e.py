"""``hrc bench e2e`` with the real processes: one camera, tiny models, a few seconds."""

from __future__ import annotations

import json

import pytest

from hrc.benchmarks.common import machine
from hrc.benchmarks.e2e import main

RUN_KEYS = {"cameras", "rate", "pipeline_depth", "models", "backend", "vps", "model_only_vps",
            "ratio", "latency_ms", "cpu", "rss_mb", "drops", "load", "verdict",
            "verdict_reason"}  # fmt: skip


@pytest.mark.timeout(300)
def test_e2e_json_has_the_issue_shape_and_videos_reach_the_cloud(
    exported_models, capsys: pytest.CaptureFixture[str]
) -> None:
    argv = ["--models", str(exported_models["tiny"]), "--cameras", "1", "--rate", "30",
            "--duration", "4", "--warmup", "5", "--model-repeat", "3", "--json",
            "--pipeline-depth", "0,1"]  # fmt: skip
    assert main(argv) == 0
    report = json.loads(capsys.readouterr().out)
    serial, run = report["runs"]  # one run per depth, in the order given
    assert len(report["machine"]["load"]) == len(report["load_after"]) == 3
    assert [serial["pipeline_depth"], run["pipeline_depth"]] == [0, 1]
    assert serial["vps"] > 0
    assert set(run) == RUN_KEYS
    assert run["cameras"] == 1 and run["rate"] == "30"
    # its edge ran the untrained exports (--allow-untrained), and the row says they are
    assert (
        run["models"] == "fusion tiny, safety tiny, contact tiny (fp32, untrained: fusion, "
        "safety, contact)"
    )
    assert run["vps"] > 0 and run["model_only_vps"] > 0
    assert run["ratio"] == pytest.approx(run["vps"] / run["model_only_vps"], rel=0.01)
    assert set(run["latency_ms"]) == {"p50", "p99"}
    assert 0 < run["latency_ms"]["p50"] <= run["latency_ms"]["p99"]
    assert {"edge", "cloud", "robot", "sources"} <= set(run["cpu"])
    assert run["cpu"]["edge"] > 0 and run["rss_mb"] > 0
    assert all(isinstance(v, int) and v > 0 for v in run["drops"].values())
    assert set(run["load"]) == {"before", "after", "own", "cores"}
    assert run["verdict"] in ("pass", "fail", None) and run["verdict_reason"]
    assert (run["verdict"] is None) == run["verdict_reason"].startswith("loaded box")
    assert report["machine"]["vector"] == machine()["vector"]
    _, detail = report["detail"]
    assert detail["capture_to_robot_ms"]["n"] > 0
    assert detail["reaction_ms"]["max"] >= detail["reaction_ms"]["p99"] > 0


@pytest.mark.timeout(300)
def test_e2e_on_a_twin_recording_polls_its_cell_once_and_predictions_reach_the_robot(
    exported_models, tmp_path, capsys: pytest.CaptureFixture[str]
) -> None:
    """With --recording the robot must poll the recording's cell (before, it polled
    bench-cell: not one prediction reached it), and the recording's cameras are one run."""
    pytest.importorskip("mujoco")
    import edge.twin  # noqa: F401  (headless GL before mujoco)
    from edge.twin.run import TwinConfig, record

    path = tmp_path / "cell.mcap"
    record(TwinConfig(seed=90103, duration=16.0, cameras=1, width=320, height=180,
                      depth=False, scenario="production"), path)  # fmt: skip
    argv = ["--models", str(exported_models["tiny"]), "--recording", str(path),
            "--cameras", "1,2", "--rate", "30", "--duration", "5", "--warmup", "5",
            "--model-repeat", "3", "--json"]  # fmt: skip
    assert main(argv) == 0
    report = json.loads(capsys.readouterr().out)
    (run,) = report["runs"]
    (detail,) = report["detail"]
    assert run["cameras"] == 1
    assert detail["predictions"] > 0
    assert detail["capture_to_robot_ms"]["n"] > 0
    assert detail["not_at_robot"] < detail["predictions"]
