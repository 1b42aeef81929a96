"""P1's transfer stages and P2's window study run end to end on a small set."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from edge.errors import ConfigError
from edge.train import contact_study, transfer
from edge.train.trainer import TrainConfig
from tests.edge.train.test_trainer import dataset  # noqa: F401  (the module's fixture)


def test_the_three_stages_and_fine_tune_only_give_a_table_iv_per_mu(dataset, tmp_path):  # noqa: F811
    cfg = transfer.TransferConfig(
        source=dataset,
        target=dataset,
        out=tmp_path,
        variant="tiny",
        mus=(0.2,),
        pretrain_epochs=1,
        stage_epochs=(1, 1, 1),
        threads=1,
        max_steps=2,
        batch=4,
        source_labels="fusion",
    )
    result = transfer.study(cfg)
    (row,) = result["rows"]
    for procedure in ("transfer", "fine_tune"):
        scores = row[procedure]
        assert set(scores["ap"]) == {"A1", "A2", "A3", "A4", "A5"}
        assert 0.0 <= scores["accuracy"] <= 1.0 and scores["n"] > 0
    table = (tmp_path / "transfer.md").read_text()
    assert "3 stages + MMD" in table and "fine-tune only" in table and "mAP" in table
    for stage in ("stage1", "stage2", "stage3", "finetune"):
        assert (tmp_path / f"mu0.2-{stage}.pt").is_file()
    # Stage 3 trained only the classifier: the extractor is stage 2's.
    s2 = torch.load(tmp_path / "mu0.2-stage2.pt", weights_only=True)
    s3 = torch.load(tmp_path / "mu0.2-stage3.pt", weights_only=True)
    heads = [k for k in s3 if k.startswith(("visual.fc", "skeleton.fc"))]
    assert heads and any(not torch.equal(s2[k], s3[k]) for k in heads)
    conv = "visual.stem.conv.weight"
    assert torch.equal(s2[conv], s3[conv])
    # The labelled share is mu of the target training samples.
    full = transfer.prepare(transfer._train_config(cfg, dataset, 1)).train
    assert row["labelled"] == round(0.2 * len(full))
    # hrc eval --source-model reads the source's own variant (it ran tiny beside edge models)
    assert transfer.source_variant(tmp_path / "source.pt") == "tiny"
    (tmp_path / "junk.pt").write_bytes(b"not a checkpoint")
    with pytest.raises(ConfigError, match="not a source checkpoint"):
        transfer.source_variant(tmp_path / "junk.pt")


def test_the_window_study_trains_each_w_and_writes_table_3(dataset, tmp_path):  # noqa: F811
    base = TrainConfig(
        model="contact", data=dataset, out=tmp_path, epochs=1, threads=1, max_steps=2, export=False
    )
    result = contact_study.study(base, tmp_path)
    assert result["windows"] == [100, 200, 300]
    for w in (100, 200, 300):
        report = result["reports"][str(w)]
        assert report["n"] > 0 and np.isfinite(report["accuracy"])
        assert (tmp_path / f"w{w}/contact/{contact_study.WINDOWS[w]}/model.pt").is_file()
    table = (tmp_path / "contact_window.md").read_text()
    assert "precision W=100" in table and "recall W=300" in table and "incidental_link6" in table
