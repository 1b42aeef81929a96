"""hrc train under torchrun: two CPU processes on gloo, DistributedDataParallel, one output."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

from edge.datasets.index import DatasetIndex
from edge.inference.manifest import load_manifest
from tests.edge.train.test_trainer import dataset  # noqa: F401  (the module's fixture)


def test_two_gloo_processes_train_one_model_on_their_shares_of_the_samples(dataset, tmp_path):  # noqa: F811
    hrc = Path(sys.executable).with_name("hrc")
    out = tmp_path / "out"
    command = [
        sys.executable,
        "-m",
        "torch.distributed.run",
        "--standalone",
        "--nproc-per-node",
        "2",
        str(hrc),
        "train",
        "--model",
        "contact",
        "--variant",
        "tiny",
        "--data",
        str(dataset),
        "--out",
        str(out),
        "--epochs",
        "2",
        "--threads",
        "1",
        "--no-int8",
        "--quiet",
    ]
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    done = subprocess.run(command, capture_output=True, text=True, timeout=600, env=env)
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    rows = [json.loads(line) for line in (out / "contact/tiny/log.jsonl").open()]
    assert [r["epoch"] for r in rows] == [1, 2]  # one writer: rank 0
    assert all(r["world_size"] == 2 for r in rows)
    index = DatasetIndex.load(dataset)
    train = sum(
        json.loads(p.read_text())["samples"].__len__()
        for e in index.select("train")
        for p in (dataset.parent / "cache" / e.name).glob("contact-*/meta.json")
    )
    # DistributedSampler pads the split to a multiple of the world size.
    assert rows[0]["train_samples"] == 2 * math.ceil(train / 2)
    assert load_manifest(out / "contact/tiny/model.json").training.metrics["test_n"] > 0
