"""hrc train on a small synthetic dataset: a tiny model learns, exports its training record,
repeats itself for a seed, resumes, and stops early."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from edge.datasets.synthetic import write_synthetic_dataset
from edge.inference.manifest import load_manifest
from edge.inference.models import OnnxModel
from edge.nets.checkpoint import load_checkpoint
from edge.nets.registry import net_spec
from edge.train.trainer import TrainConfig, train
from hrc.cli import main


@pytest.fixture(scope="module")
def dataset(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_synthetic_dataset(
        tmp_path_factory.mktemp("data"), list(range(7)), duration_s=6.0, cameras=1
    )


def _config(dataset: Path, out: Path, **kw) -> TrainConfig:
    base = dict(
        model="contact",
        variant="tiny",
        data=dataset,
        out=out,
        epochs=4,
        threads=1,
        command="hrc train --model contact --variant tiny (test)",
    )
    return TrainConfig(**{**base, **kw})


def test_a_tiny_contact_model_learns_and_exports_its_training_record(dataset, tmp_path):
    result = train(_config(dataset, tmp_path, epochs=6, lr=3e-3))
    losses = [h["train_loss"] for h in result.history]
    assert losses[-1] < losses[0]
    assert [json.loads(line)["epoch"] for line in (tmp_path / "contact/tiny/log.jsonl").open()] == [
        1,
        2,
        3,
        4,
        5,
        6,
    ]
    manifest = load_manifest(tmp_path / "contact/tiny/model.json")
    training = manifest.training
    assert training is not None and training.epochs == 6
    assert (
        training.dataset["index_sha256"]
        == __import__("hashlib").sha256(dataset.read_bytes()).hexdigest()
    )
    assert training.dataset["seeds"] == {"train": "0-4", "validation": "5", "test": "6"}
    assert training.command.startswith("hrc train") and training.seed == 0
    assert 0.0 <= training.metrics["test_accuracy"] <= 1.0 and training.metrics["test_n"] > 0
    # The trained statistics are the manifest's and the network's: the edge feeds with them.
    mean = np.asarray(manifest.preprocessing["mean"])
    assert mean.shape == (28,) and np.abs(mean).max() > 0.1
    spec = net_spec("contact", "tiny")
    checkpoint = load_checkpoint((tmp_path / "contact/tiny/model.pt"), spec.build(), spec)
    assert checkpoint.training["metrics"] == training.metrics
    model = OnnxModel(manifest, (tmp_path / "contact/tiny/model.onnx"), threads=1)
    assert model.run(window=np.zeros((2, 200, 28), np.float32)).shape == (2, 5)
    int8 = load_manifest(tmp_path / "contact/tiny/model.int8.json")
    assert int8.training == training and "validation" in int8.quantization["held_out"]["source"]


def test_the_same_seed_gives_the_same_run(dataset, tmp_path):
    a = train(_config(dataset, tmp_path / "a", epochs=2, export=False))
    b = train(_config(dataset, tmp_path / "b", epochs=2, export=False))
    c = train(_config(dataset, tmp_path / "c", epochs=2, export=False, seed=1))
    keys = ("train_loss", "train_accuracy", "val_loss", "val_accuracy")
    rows = [[tuple(h[k] for k in keys) for h in r.history] for r in (a, b, c)]
    assert rows[0] == rows[1] != rows[2]


def test_resume_continues_from_the_last_epoch(dataset, tmp_path):
    first = train(_config(dataset, tmp_path, epochs=2, export=False))
    resumed = train(_config(dataset, tmp_path, epochs=3, export=False, resume=True))
    assert resumed.history[:2] == first.history
    assert [h["epoch"] for h in resumed.history] == [1, 2, 3]
    lines = (tmp_path / "contact/tiny/log.jsonl").read_text().splitlines()
    assert [json.loads(line)["epoch"] for line in lines] == [1, 2, 3]


def test_training_stops_when_validation_stops_improving(dataset, tmp_path):
    result = train(_config(dataset, tmp_path, epochs=10, lr=1e-12, patience=2, export=False))
    assert result.epochs == 3 and result.best_epoch == 1


def test_fusion_and_safety_tiny_take_training_steps_on_images(dataset, tmp_path):
    for model in ("fusion", "safety"):
        result = train(_config(dataset, tmp_path, model=model, epochs=1, max_steps=3, export=False))
        assert result.history[0]["train_samples"] == 3 * 8
        assert (tmp_path / model / "tiny/model.pt").is_file()


def test_hrc_train_reports_a_missing_dataset_in_one_line(tmp_path, capsys):
    code = main(
        [
            "train",
            "--model",
            "contact",
            "--data",
            str(tmp_path / "none"),
            "--out",
            str(tmp_path / "out"),
        ]
    )
    err = capsys.readouterr().err
    assert code == 1 and err.count("\n") == 1 and "cannot read the dataset index" in err


def test_balanced_batches_draw_every_class_about_equally_and_macro_f1_picks_the_epoch(
    dataset, tmp_path
):
    from edge.train.distributed import World
    from edge.train.trainer import loader, prepare

    cfg = _config(dataset, tmp_path, balance=True, select="macro_f1", epochs=2)
    data = prepare(cfg)
    targets = data.train.targets()
    counts = np.bincount(targets)
    assert counts.max() >= 2 * counts[counts > 0].min()  # skewed: no_contact dominates
    drawn = np.concatenate(
        [
            y.numpy()
            for epoch in range(3)
            for _, y in loader(data.train, cfg, World(), train=True, epoch=epoch)
        ]
    )
    share = np.bincount(drawn, minlength=len(counts))[counts > 0] / len(drawn)
    assert np.all(np.abs(share - 1 / len(share)) < 0.1), share
    result = train(cfg)
    rows = result.history
    assert all(0.0 <= r["val_macro_f1"] <= 1.0 for r in rows)
    best = max(range(len(rows)), key=lambda i: (rows[i]["val_macro_f1"], -rows[i]["val_loss"]))
    assert result.best_epoch == best + 1


def test_a_run_into_the_old_flat_layout_is_refused_with_the_conversion(tmp_path):
    from edge.errors import ConfigError

    (tmp_path / "contact.pt").write_bytes(b"an old run")
    with pytest.raises(ConfigError, match=f"hrc models convert {tmp_path}"):
        train(_config(tmp_path / "no-data", tmp_path))
