"""``hrc train``: one network trained on a twin dataset, then exported with its training record.

The torchvision reference's shape: a plain loop of ``train_one_epoch`` / ``evaluate``
(``edge.train.loop``), a checkpoint every epoch (``model.last.pt``: model, optimizer,
scheduler, epoch, early-stopping state, history; ``--resume`` continues from it), early
stopping on validation accuracy (``patience`` epochs without a better one), deterministic by
``seed`` (torch, numpy, samplers and augmentation are seeded; DataLoader workers draw from
per-sample generators). ``out`` is a model repository (``edge.inference.repository``; several
models and variants may share one); the run's files are in ``out/NAME/VARIANT/``::

    model.pt           the best epoch's weights (edge.nets.checkpoint: architecture header,
                       config with the trained feeder statistics, training record)
    model.last.pt      the resumable state of the last epoch (not shipped)
    log.jsonl          one JSON line per epoch: losses, accuracies, lr, samples/s
    metrics.json       the test split's metrics (and its full report), read once at the end
    model.onnx/.json   the export (edge.train.export) with ``training`` filled in, and
    model.int8.*       the int8 copy, calibrated on validation samples

and ``out/repository.json`` names the variant the default of NAME when it has none yet.

Validation picks the epoch; the test split is read once, after training, and only its
numbers go into the manifest. Seeds >= 90000 are refused in every split
(``edge.datasets.index``).
"""

from __future__ import annotations

import dataclasses
import json
import logging
import os
import random
import shlex
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, Literal

import numpy as np
import torch
from pydantic import BaseModel, ConfigDict, Field
from torch import nn
from torch.utils.data import DataLoader, DistributedSampler, RandomSampler, WeightedRandomSampler

from edge.datasets.cache import ensure_all
from edge.datasets.index import DatasetIndex, IndexEntry
from edge.errors import ConfigError
from edge.evaluation.metrics import classification_report
from edge.inference.manifest import TrainingInfo
from edge.inference.repository import (
    CHECKPOINT,
    LAST_CHECKPOINT,
    LOG,
    METRICS,
    flat_files,
    variant_dir,
)
from edge.nets.checkpoint import save_checkpoint
from edge.nets.registry import NetSpec, net_spec
from edge.train import distributed
from edge.train.data import Augment, SampleSet, contact_statistics, model_shapes
from edge.train.loop import LogitsView, evaluate, pick_precision, train_one_epoch
from edge.train.progress import Progress
from shared.model_specs import MODEL_SPECS, model_spec
from shared.vocab import DailyAction, labels_of

__all__ = ["Prepared", "TrainConfig", "TrainResult", "prepare", "train"]

log = logging.getLogger(__name__)

#: Training batch per model (``hrc train --batch`` overrides it): a training hyper-parameter,
#: so it stays with training rather than in ``shared.model_specs``.
_BATCH = {"fusion": 8, "safety": 8, "contact": 64}
#: Label sets a run may learn: each model's own (``shared.model_specs``) and the twin's daily
#: actions (the transfer's source domain).
VOCABULARIES = {
    **{name.value: spec.labels for name, spec in MODEL_SPECS.items()},
    "daily": labels_of(DailyAction),
}


class TrainConfig(BaseModel):
    """Everything one run depends on (recorded, with the command, in the manifest)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    model: Literal["fusion", "safety", "contact"]
    variant: str = "edge"
    data: Path
    out: Path
    epochs: int = Field(30, ge=1)
    seed: int = 0
    batch: int | None = Field(None, ge=1)
    lr: float = Field(1e-3, gt=0)
    weight_decay: float = Field(1e-4, ge=0)
    patience: int = Field(5, ge=1)
    split_kind: Literal["cross_subject", "cross_view"] = "cross_subject"
    #: Class-balanced batches (each sample drawn with weight 1/count of its class, with
    #: replacement) and an unweighted loss, for heavily skewed labels (safety: ~70 %
    #: ``observation``), where class-weighted loss alone still collapsed to the majority.
    balance: bool = False
    #: The validation figure that picks the epoch (and drives early stopping): accuracy,
    #: or macro-F1 where a majority-class model would win on accuracy.
    select: Literal["accuracy", "macro_f1"] = "accuracy"
    #: Only recordings of these scenarios (empty: all); the fusion net's labels come from
    #: production and safety recordings, so daily ones need not be decoded for it.
    scenarios: tuple[str, ...] = ()
    precision: Literal["auto", "fp32", "bf16"] = "auto"
    workers: int = Field(0, ge=0, description="DataLoader worker processes")
    cache_workers: int = Field(1, ge=1, description="processes extracting recordings")
    stride: int | None = Field(None, ge=1, description="frames between ticks (default N)")
    negative_every: int = Field(4, ge=1, description="keep every k-th no-contact window")
    augment: bool = True
    max_steps: int | None = Field(None, ge=1, description="cap on steps per epoch (smoke runs)")
    resume: bool = False
    int8: bool = True
    export: bool = True
    threads: int | None = Field(None, ge=1, description="torch intra-op threads")
    command: str | None = None

    @property
    def batch_size(self) -> int:
        return self.batch or _BATCH[self.model]


@dataclasses.dataclass
class Prepared:
    """A run's data: the samples of each split and the spec they are shaped for."""

    spec: NetSpec
    index: DatasetIndex
    splits: dict[str, list[IndexEntry]]
    train: SampleSet
    validation: SampleSet
    test: SampleSet


def prepare(
    cfg: TrainConfig,
    *,
    labels: list[str] | None = None,
    scenarios: tuple[str, ...] = (),
    share: float = 1.0,
    progress: Callable[[str], None] = lambda line: None,
) -> Prepared:
    """Load the index, cache every split's samples for ``cfg``'s network, and build the
    three sample sets (``labels``: the vocabulary learned, default the model's own;
    ``share``: a seeded share of the training samples, P1's mu)."""
    spec = net_spec(cfg.model, cfg.variant)
    index = DatasetIndex.load(cfg.data)
    splits = {
        s: index.select(s, kind=cfg.split_kind, scenarios=scenarios)
        for s in ("train", "validation", "test")
    }
    empty = [s for s, es in splits.items() if not es]
    if empty:
        raise ConfigError(f"{index.path}: no recordings in split(s) {empty} ({cfg.split_kind})")
    shapes = model_shapes({cfg.model: spec})
    part = cfg.model
    shards = {
        s: [
            d[part]
            for d in ensure_all(
                es,
                shapes,
                (part,),
                stride=cfg.stride,
                negative_every=cfg.negative_every,
                workers=cfg.cache_workers,
                progress=lambda name, s=s: progress(f"cached {s}: {name}"),
            )
        ]
        for s, es in splits.items()
    }
    mean = std = None
    if cfg.model == "contact":
        mean, std = contact_statistics(shards["train"])
        config = spec.config.model_copy(
            update={"mean": tuple(map(float, mean)), "std": tuple(map(float, std))}
        )
        spec = dataclasses.replace(spec, config=type(spec.config).model_validate(config))
    vocabulary = labels or VOCABULARIES[cfg.model]
    augment = Augment() if cfg.augment else Augment.none()
    common = {"mean": mean, "std": std, "seed": cfg.seed}
    sets = {
        "train": SampleSet(
            shards["train"], part, vocabulary, augment=augment, share=share, **common
        ),
        "validation": SampleSet(shards["validation"], part, vocabulary, **common),
        "test": SampleSet(shards["test"], part, vocabulary, **common),
    }
    for name, samples in sets.items():
        if not len(samples):
            raise ConfigError(
                f"{index.path}: split {name!r} has no {cfg.model} samples labelled in {vocabulary}"
            )
    return Prepared(spec, index, splits, sets["train"], sets["validation"], sets["test"])


def seed_everything(seed: int) -> None:
    random.seed(seed)
    np.random.seed(seed % 2**32)
    torch.manual_seed(seed)
    torch.use_deterministic_algorithms(True, warn_only=True)


def class_weights(targets: np.ndarray, classes: int) -> torch.Tensor:
    """Inverse square-root class frequencies, mean 1 over the classes present (absent: 0)."""
    counts = np.bincount(targets, minlength=classes).astype(np.float64)
    weights = np.where(counts > 0, 1.0 / np.sqrt(np.maximum(counts, 1)), 0.0)
    present = weights > 0
    weights[present] /= weights[present].mean()
    return torch.tensor(weights, dtype=torch.float32)


def loader(samples: SampleSet, cfg: TrainConfig, world, *, train: bool, epoch: int = 0):
    if train:
        if world.distributed:
            sampler = DistributedSampler(
                samples, num_replicas=world.size, rank=world.rank, seed=cfg.seed, shuffle=True
            )
            sampler.set_epoch(epoch)
        elif cfg.balance:
            targets = samples.targets()
            counts = np.bincount(targets, minlength=len(samples.labels)).astype(np.float64)
            sampler = WeightedRandomSampler(
                torch.as_tensor(1.0 / counts[targets], dtype=torch.float64),
                num_samples=len(targets),
                replacement=True,
                generator=torch.Generator().manual_seed(cfg.seed * 1000 + epoch),
            )
        else:
            sampler = RandomSampler(
                samples, generator=torch.Generator().manual_seed(cfg.seed * 1000 + epoch)
            )
    else:
        sampler = None
    return DataLoader(
        samples,
        batch_size=cfg.batch_size,
        sampler=sampler,
        shuffle=False,
        num_workers=cfg.workers,
        drop_last=False,
        persistent_workers=False,
    )


@dataclasses.dataclass(frozen=True)
class TrainResult:
    checkpoint: Path
    epochs: int
    best_epoch: int
    metrics: dict[str, float]
    history: list[dict[str, Any]]
    exported: Path | None


def _state(view, optimizer, scheduler, epoch, best, history) -> dict[str, Any]:
    net = view.module if isinstance(view, nn.parallel.DistributedDataParallel) else view
    return {
        "model": net.net.state_dict(),
        "optimizer": optimizer.state_dict(),
        "scheduler": scheduler.state_dict(),
        "epoch": epoch,
        "best": best,
        "history": history,
    }


def _atomic_save(blob: Any, path: Path) -> None:
    tmp = path.with_name(path.name + ".tmp")
    torch.save(blob, tmp)
    os.replace(tmp, path)


def fit(
    cfg: TrainConfig,
    data: Prepared,
    net: nn.Module,
    *,
    name: str,
    world,
    params: list[nn.Parameter] | None = None,
    extra_loss: Callable[[], torch.Tensor] | None = None,
    progress: Progress | None = None,
    folder: Path | None = None,
) -> tuple[nn.Module, list[dict[str, Any]], int]:
    """Train ``net`` on ``data`` for ``cfg.epochs`` with early stopping; the run's state is
    ``out/{name}.last.pt`` and its log ``out/{name}.log.jsonl``, or ``model.last.pt`` and
    ``log.jsonl`` in ``folder`` (a repository's variant folder), resumed with ``cfg.resume``.
    Returns the net holding the best epoch's weights, the per-epoch history and the best
    epoch (1-based)."""
    out = Path(cfg.out)
    model = cfg.model
    precision = pick_precision(cfg.precision, model)
    view: nn.Module = LogitsView(net, model)
    if world.distributed:
        view = nn.parallel.DistributedDataParallel(view)
    trainable = params if params is not None else [p for p in net.parameters() if p.requires_grad]
    optimizer = torch.optim.AdamW(trainable, lr=cfg.lr, weight_decay=cfg.weight_decay)
    scheduler = torch.optim.lr_scheduler.CosineAnnealingLR(optimizer, T_max=cfg.epochs)
    if cfg.balance and world.distributed:
        raise ConfigError("--balance is not supported under torchrun yet (DistributedSampler)")
    loss_fn = nn.CrossEntropyLoss(
        weight=None if cfg.balance else class_weights(data.train.targets(), len(data.train.labels))
    )
    state_path = folder / LAST_CHECKPOINT if folder else out / f"{name}.last.pt"
    history: list[dict[str, Any]] = []
    best = {"epoch": 0, "accuracy": -1.0, "loss": float("inf"), "state": None, "stale": 0}
    first = 1
    if cfg.resume and state_path.is_file():
        blob = torch.load(state_path, map_location="cpu", weights_only=False)
        net.load_state_dict(blob["model"])
        optimizer.load_state_dict(blob["optimizer"])
        scheduler.load_state_dict(blob["scheduler"])
        best, history, first = blob["best"], blob["history"], blob["epoch"] + 1
        log.info("resumed %s at epoch %d", state_path, first)
    log_path = folder / LOG if folder else out / f"{name}.log.jsonl"
    for epoch in range(first, cfg.epochs + 1):
        if best["stale"] >= cfg.patience:
            break
        data.train.set_epoch(epoch)
        batches = loader(data.train, cfg, world, train=True, epoch=epoch)
        steps = len(batches) if cfg.max_steps is None else min(len(batches), cfg.max_steps)
        task = progress.start(f"{name} epoch {epoch}/{cfg.epochs}", steps) if progress else None
        stats = train_one_epoch(
            view,
            batches,
            optimizer,
            loss_fn,
            precision=precision,
            world=world,
            extra_loss=extra_loss,
            on_step=(lambda n, loss, task=task: progress.advance(task, loss))
            if progress
            else (lambda n, loss: None),
            max_steps=cfg.max_steps,
        )
        if progress:
            progress.stop(task)
        val = evaluate(view, loader(data.validation, cfg, world, train=False), precision=precision)
        lr = scheduler.get_last_lr()[0]
        scheduler.step()
        row = {
            "epoch": epoch,
            "lr": lr,
            "train_loss": round(stats.loss, 6),
            "train_accuracy": round(stats.accuracy, 6),
            "val_loss": round(val.loss, 6),
            "val_accuracy": round(val.accuracy, 6),
            "train_samples": stats.samples,
            "samples_per_s": round(stats.samples_per_s, 2),
            "seconds": round(stats.seconds, 2),
            "precision": precision,
            "world_size": world.size,
        }
        val_f1 = classification_report(val.labels, val.predicted, data.train.labels)["macro_f1"]
        row["val_macro_f1"] = round(float(np.nan_to_num(val_f1)), 6)
        history.append(row)
        score = row["val_macro_f1"] if cfg.select == "macro_f1" else val.accuracy
        better = score > best["accuracy"] or (score == best["accuracy"] and val.loss < best["loss"])
        if better:
            best = {
                "epoch": epoch,
                "accuracy": score,  # the selected figure (accuracy or macro-F1)
                "loss": val.loss,
                "stale": 0,
                "state": {k: v.clone() for k, v in net.state_dict().items()},
            }
        else:
            best["stale"] += 1
        if world.main:
            with log_path.open("a") as fh:
                fh.write(json.dumps(row) + "\n")
            _atomic_save(_state(view, optimizer, scheduler, epoch, best, history), state_path)
            print(
                f"{name} epoch {epoch}: loss {stats.loss:.4f} train acc {stats.accuracy:.3f} "
                f"val acc {val.accuracy:.3f} ({stats.samples_per_s:.1f} samples/s, {precision})",
                flush=True,
            )
        world.barrier()
    if best["state"] is not None:
        net.load_state_dict(best["state"])
    return net, history, int(best["epoch"])


def _command(cfg: TrainConfig) -> str:
    return cfg.command or shlex.join(["hrc", *sys.argv[1:]])


def calibration_npz(samples: SampleSet, path: Path, n: int = 48) -> Path:
    """``n`` validation samples spread over the split, as ``hrc export --calibration`` reads
    them (its last quarter is held out for the agreement report)."""
    picks = np.unique(np.linspace(0, len(samples) - 1, min(n, len(samples))).astype(int))
    inputs = [samples.inputs(int(i)) for i in picks]
    names = model_spec(samples.model).inputs
    arrays = {k: np.stack([x[j] for x in inputs]) for j, k in enumerate(names)}
    with path.open("wb") as fh:
        np.savez(fh, **arrays)
    return path


def test_metrics(report: dict[str, Any]) -> dict[str, float]:
    """The manifest's flat metrics from a test-split ``classification_report``."""
    out = {
        "test_accuracy": report["accuracy"],
        "test_macro_f1": report["macro_f1"],
        "test_n": float(report["n"]),
    }
    for label, row in report["per_class"].items():
        if row["support"]:
            out[f"test_recall_{label}"] = row["recall"]
    return out


def train(cfg: TrainConfig, *, progress: Progress | None = None) -> TrainResult:
    """The whole run (module doc). Under torchrun every rank calls it; rank 0 writes."""
    world = distributed.init()
    try:
        return _train(cfg, world, progress)
    finally:
        distributed.shutdown(world)


def _train(cfg: TrainConfig, world, progress: Progress | None) -> TrainResult:
    if cfg.threads:
        torch.set_num_threads(cfg.threads)
    out = Path(cfg.out)
    folder = variant_dir(out, cfg.model, cfg.variant)
    if flat_files(out):
        raise ConfigError(
            f"{out} has the old flat model layout; convert it first: hrc models convert {out}"
        )
    folder.mkdir(parents=True, exist_ok=True)
    seed_everything(cfg.seed)
    if world.distributed and not world.main:
        world.barrier()  # rank 0 extracts the recordings once; the others read its cache
    data = prepare(cfg, scenarios=cfg.scenarios, progress=lambda line: log.info("%s", line))
    if world.distributed and world.main:
        world.barrier()
    spec, name = data.spec, cfg.model
    net = spec.build().train()
    started = time.perf_counter()
    net, history, best_epoch = fit(
        cfg, data, net, name=name, world=world, progress=progress, folder=folder
    )
    seconds = time.perf_counter() - started
    precision = pick_precision(cfg.precision, cfg.model)
    view = LogitsView(net, cfg.model)
    # The test split, read once: validation chose the epoch.
    test = evaluate(view, loader(data.test, cfg, world, train=False), precision=precision)
    report = classification_report(test.labels, test.predicted, data.train.labels)
    metrics = {
        **test_metrics(report),
        "val_accuracy": max((h["val_accuracy"] for h in history), default=float("nan")),
    }
    metrics["train_seconds"] = round(seconds, 1)
    info = TrainingInfo(
        data=f"twin dataset {data.index.path.name} ({cfg.split_kind}); test split metrics",
        metrics=metrics,
        epochs=len(history),
        dataset={
            **data.index.describe(data.splits, cfg.split_kind),
            "samples": {
                "train": len(data.train),
                "validation": len(data.validation),
                "test": len(data.test),
            },
            "best_epoch": best_epoch,
        },
        command=_command(cfg),
        seed=cfg.seed,
    )
    checkpoint = folder / CHECKPOINT
    exported = None
    if world.main:
        save_checkpoint(checkpoint, net, spec, info.model_dump(mode="json"))
        (folder / METRICS).write_text(
            json.dumps({"metrics": metrics, "test": report}, indent=1) + "\n"
        )
        if cfg.export:
            from edge.train.export import export_model

            calibration = calibration_npz(data.validation, folder / ".validation-samples.npz")
            try:
                result = export_model(
                    name,
                    cfg.variant,
                    out,
                    weights=checkpoint,
                    int8=cfg.int8,
                    calibration=calibration if cfg.int8 else None,
                )
            finally:
                calibration.unlink(missing_ok=True)
            exported = result.fp32_path
    world.barrier()
    return TrainResult(checkpoint, len(history), best_epoch, metrics, history, exported)
