"""hrc eval on exported models and a small synthetic set: reports per set and model, the
safety engineer's rates, the early-prediction curve, int8 agreement, figures and --json."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from edge.datasets.index import DatasetIndex
from edge.datasets.synthetic import write_synthetic_dataset, write_synthetic_recording
from edge.errors import ConfigError
from edge.evaluation.run import data_sets, evaluate_directory
from hrc.cli import main


@pytest.fixture(scope="module")
def dataset(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_synthetic_dataset(
        tmp_path_factory.mktemp("data"), list(range(6)), duration_s=4.0, cameras=1
    )


def test_every_model_is_reported_on_the_test_split_with_its_safety_numbers(
    exported_models, dataset, tmp_path
):
    result = evaluate_directory(exported_models["tiny"], [dataset], tmp_path)
    assert list(result["sets"]) == ["cross_subject"]  # one view: no cross-view test split
    models = result["sets"]["cross_subject"]
    assert set(models) == {"fusion", "safety", "contact"}
    test = DatasetIndex.load(dataset).select("test")
    assert [e.seed for e in test] == [5]
    for r in models.values():
        assert r["n"] == sum(map(sum, r["confusion"])) > 0
        assert (tmp_path / r["confusion_png"]).stat().st_size > 1000
        assert 0.0 <= r["int8"]["top1_agreement"]["rate"] <= 1.0 and r["int8"]["n"] == r["n"]
    questions = models["safety"]["safety_engineer"] | models["contact"]["safety_engineer"]
    assert "dangerous_observation read as safe (passing, observation, interaction)" in questions
    interaction = models["safety"]["safety_engineer"]["recall interaction"]
    assert interaction["n"] == models["safety"]["per_class"]["interaction"]["support"]
    for answer in questions.values():
        low, high = answer["ci95"]
        if answer["n"]:
            assert 0.0 <= low <= answer["rate"] <= high <= 1.0
        else:
            assert low != low and high != high  # NaN: nothing to estimate from
    curve = models["fusion"]["early_prediction"]
    assert [p["observed"] for p in curve] == [k / 10 for k in range(1, 11)]
    assert sum(p["n"] for p in curve) == models["fusion"]["n"]
    assert (tmp_path / "fusion-early-prediction.png").is_file()
    assert result["summary"]["contact"]["n"] == models["contact"]["n"]


def test_recordings_given_as_files_are_one_set(tmp_path):
    path = write_synthetic_recording(tmp_path / "a.mcap", seed=90001, duration_s=2.0, cameras=1)
    (only,) = data_sets([path])
    assert only.name == "files" and only.entries[0].path == path
    with pytest.raises(ConfigError, match="not found"):
        data_sets([tmp_path / "missing.mcap"])


def test_hrc_eval_json_prints_the_summary_and_writes_the_tables(
    exported_models, dataset, tmp_path, capsys
):
    code = main(
        [
            "eval",
            "--models",
            str(exported_models["tiny"]),
            "--data",
            str(dataset),
            "--out",
            str(tmp_path),
            "--json",
        ]
    )
    assert code == 0
    summary = json.loads(capsys.readouterr().out)
    assert set(summary) == {"fusion", "safety", "contact", "separation"}
    assert {"accuracy", "macro_f1", "n"} <= set(summary["fusion"])
    table = (tmp_path / "results.md").read_text()
    assert table.startswith("Made by: `hrc eval") and "## cross_subject" in table
    assert json.loads((tmp_path / "results.json").read_text())["summary"] == summary
