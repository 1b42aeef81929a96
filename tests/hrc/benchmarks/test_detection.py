"""``hrc bench detection`` on a short twin contact recording, through the edge's contact path."""

from __future__ import annotations

import json

import pytest

import edge.twin  # noqa: F401  (the headless GL default, before mujoco loads)
from edge.twin.run import TwinConfig, record
from hrc.benchmarks.detection import main


@pytest.mark.timeout(300)
def test_every_incidental_contact_is_counted_and_delays_are_after_the_onset(
    exported_models, tmp_path, capsys: pytest.CaptureFixture[str]
) -> None:
    record(TwinConfig(seed=5, duration=32.0, cameras=0, scenario="contact"),
           tmp_path / "contact.mcap")  # fmt: skip
    index = {"recordings": [{"file": "contact.mcap", "scenario": "contact"},
                            {"file": "absent.mcap", "scenario": "daily"}]}  # fmt: skip
    (tmp_path / "index.json").write_text(json.dumps(index))
    argv = ["--models", str(exported_models["tiny"]), "--index", str(tmp_path / "index.json"),
            "--json"]  # fmt: skip
    assert main(argv) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["recordings"] == 1 and report["model"] == "contact tiny (untrained)"
    assert set(report["machine"]) >= {"cpu", "cores", "isa", "load"}
    assert report["incidental_contacts"] >= 1  # seed 5's first round has every class
    # untrained weights: any number detected, but each delay runs from the onset forward
    assert 0 <= report["detected"] <= report["incidental_contacts"]
    assert report["model_delay_ms"]["n"] == report["detected"]
    if report["detected"]:
        assert 0 <= report["model_delay_ms"]["p50"] <= report["model_delay_ms"]["max"]
    # 32 s at 200 Hz, a run every 10 samples once W samples exist
    assert 0 < report["windows"] <= 32 * 200 // 10
    assert 0 <= report["incidental_outside_contacts"] <= report["windows"]
