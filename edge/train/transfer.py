"""P1's transfer (III.B.1, DESIGN.md section 12): pre-train on the twin's daily actions, then
three stages on the assembly actions with a share mu of their labels; fine-tune-only beside it.

- **Pre-training**: the fusion network with a head per daily action (``DailyAction``, the
  NTU-like source domain) on the source dataset's training split (``source.pt``).
- **Stage 1**: the extractor G (everything but the two heads) and the classifier theta_c
  (``visual.fc`` + ``skeleton.fc``, now five classes) fine-tuned on the labelled share mu of
  the target training split.
- **Stage 2**: G (and the MMD modules theta_m^v, theta_m^s: a fully connected layer per
  stream) trained with the labelled cross-entropy plus ``mmd_weight`` x the multi-kernel
  Gaussian MMD^2 (``edge.train.mmd``, the unbiased estimator) between source and target
  pooled features of each stream (``FusionNet.features``), target batches drawn from the
  whole target training split without their labels; theta_c frozen. P1 calls this stage
  semi-supervised: the labelled loss keeps the frozen classifier meaningful while MMD
  aligns the domains.
- **Stage 3**: theta_c fine-tuned on the labelled share with G frozen, MMD removed.
- **Fine-tune only**: stage 1 alone for as many epochs as the three stages together.

Both are read on the target test split: per-class average precision (A1..A5), their mean
(P1 table IV's mAP) and accuracy (``study`` writes ``transfer.json`` and ``transfer.md``).
Each stage's weights are kept (``mu{mu}-{stage}.pt``), so ``resume`` skips finished stages.
"""

from __future__ import annotations

import json
import logging
import pickle
from collections.abc import Iterator
from pathlib import Path
from typing import Any, Literal

import numpy as np
import torch
from pydantic import BaseModel, ConfigDict, Field
from torch import nn

from edge.errors import ConfigError
from edge.evaluation.metrics import average_precision
from edge.nets.registry import net_spec
from edge.train import distributed
from edge.train.loop import LogitsView, evaluate, pick_precision
from edge.train.mmd import MmdHead
from edge.train.trainer import (
    VOCABULARIES,
    Prepared,
    TrainConfig,
    fit,
    loader,
    prepare,
    seed_everything,
)
from shared.vocab import PAPER_CODES, Action

__all__ = ["TransferConfig", "head_parameters", "pretrain", "study", "with_classes"]

log = logging.getLogger(__name__)

HEADS = ("visual.fc", "skeleton.fc")


class TransferConfig(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)

    source: Path = Field(description="index of the source (daily-action) dataset")
    target: Path = Field(description="index of the target (assembly-action) dataset")
    out: Path
    variant: str = "edge"
    mus: tuple[float, ...] = (0.05, 0.10, 0.20)
    pretrain_epochs: int = Field(20, ge=1)
    stage_epochs: tuple[int, int, int] = (10, 10, 5)
    mmd_weight: float = Field(1.0, ge=0)
    seed: int = 0
    batch: int | None = None
    lr: float = 1e-3
    #: As ``hrc train --precision``; ``fp32`` where bf16 autocast diverges (a tiny-variant
    #: pre-training hit a NaN loss at step 151 under ``auto``'s bf16 on an AMX box).
    precision: Literal["auto", "fp32", "bf16"] = "auto"
    threads: int | None = None
    max_steps: int | None = None
    cache_workers: int = 1
    split_kind: Literal["cross_subject", "cross_view"] = "cross_subject"
    source_labels: Literal["daily", "fusion"] = Field(
        "daily", description="the source vocabulary (tests use the assembly actions)"
    )
    resume: bool = False


def with_classes(net: nn.Module, classes: int) -> nn.Module:
    """``net`` (a FusionNet) with new, seeded heads of ``classes`` outputs."""
    net.visual.fc = nn.Linear(net.visual.fc.in_features, classes)
    net.skeleton.fc = nn.Linear(net.skeleton.fc.in_features, classes)
    return net


def head_parameters(net: nn.Module) -> list[nn.Parameter]:
    return [*net.visual.fc.parameters(), *net.skeleton.fc.parameters()]


def extractor_parameters(net: nn.Module) -> list[nn.Parameter]:
    heads = {id(p) for p in head_parameters(net)}
    return [p for p in net.parameters() if id(p) not in heads]


def _train_config(cfg: TransferConfig, data: Path, epochs: int) -> TrainConfig:
    return TrainConfig(
        model="fusion",
        variant=cfg.variant,
        data=data,
        out=cfg.out,
        epochs=epochs,
        seed=cfg.seed,
        batch=cfg.batch,
        lr=cfg.lr,
        precision=cfg.precision,
        threads=cfg.threads,
        max_steps=cfg.max_steps,
        cache_workers=cfg.cache_workers,
        split_kind=cfg.split_kind,
        patience=10_000,
        export=False,
        resume=cfg.resume,
    )


def _source_vocabulary(cfg: TransferConfig) -> list[str]:
    return VOCABULARIES[cfg.source_labels]


def pretrain(cfg: TransferConfig) -> Path:
    """The source-domain model (``out/source.pt``: state dict, labels, architecture)."""
    path = Path(cfg.out) / "source.pt"
    if cfg.resume and path.is_file():
        return path
    world = distributed.World()
    labels = _source_vocabulary(cfg)
    tc = _train_config(cfg, cfg.source, cfg.pretrain_epochs)
    data = prepare(tc, labels=labels)
    seed_everything(cfg.seed)
    net = with_classes(data.spec.build(), len(labels)).train()
    net, history, best = fit(tc, data, net, name="source", world=world)
    spec = data.spec
    blob = {
        "architecture": {
            "name": spec.name,
            "variant": spec.variant,
            "version": spec.architecture_version,
        },
        "labels": labels,
        "state_dict": net.state_dict(),
        "history": history,
        "best_epoch": best,
    }
    Path(cfg.out).mkdir(parents=True, exist_ok=True)
    torch.save(blob, path)
    return path


def source_variant(path: Path) -> str:
    """The fusion variant a source checkpoint holds (its architecture header)."""
    try:
        blob = torch.load(path, map_location="cpu", weights_only=False)
        return str(blob["architecture"]["variant"])
    except (OSError, KeyError, TypeError, RuntimeError, EOFError, pickle.UnpicklingError) as exc:
        raise ConfigError(f"{path}: not a source checkpoint of hrc study transfer: {exc}") from exc


def load_source(path: Path, variant: str) -> tuple[nn.Module, list[str]]:
    """The pre-trained source network (heads of its own labels) and those labels."""
    blob = torch.load(path, map_location="cpu", weights_only=False)
    spec = net_spec("fusion", variant)
    arch = blob["architecture"]
    if (arch["name"], arch["variant"], arch["version"]) != (
        spec.name,
        spec.variant,
        spec.architecture_version,
    ):
        raise ConfigError(f"{path} holds {arch}, not fusion/{variant} v{spec.architecture_version}")
    net = with_classes(spec.build(), len(blob["labels"]))
    net.load_state_dict(blob["state_dict"])
    return net, list(blob["labels"])


def _cycle(batches) -> Iterator:
    while True:
        yield from batches


def _scores(net: nn.Module, data: Prepared, tc: TrainConfig) -> dict[str, Any]:
    precision = pick_precision(tc.precision, "fusion")
    batches = loader(data.test, tc, distributed.World(), train=False)
    pred = evaluate(LogitsView(net, "fusion"), batches, precision=precision)
    labels = data.test.labels
    ap = {
        PAPER_CODES[Action(label)]: average_precision(pred.probs[:, i], pred.labels == i)
        for i, label in enumerate(labels)
    }
    present = [v for v in ap.values() if not np.isnan(v)]
    return {
        "ap": ap,
        "map": float(np.mean(present)) if present else float("nan"),
        "accuracy": pred.accuracy,
        "n": len(pred.labels),
    }


def _stage(cfg, tc, data, net, name, params, extra=None) -> nn.Module:
    path = Path(cfg.out) / f"{name}.pt"
    if cfg.resume and path.is_file():
        net.load_state_dict(torch.load(path, map_location="cpu", weights_only=True))
        return net
    params = list(net.parameters()) if params is None else params
    for p in net.parameters():
        p.requires_grad_(False)
    for p in params:
        p.requires_grad_(True)
    net, _, _ = fit(
        tc, data, net, name=name, world=distributed.World(), params=params, extra_loss=extra
    )
    for p in net.parameters():
        p.requires_grad_(True)
    torch.save(net.state_dict(), path)
    return net


def run_mu(cfg: TransferConfig, mu: float, source_path: Path) -> dict[str, Any]:
    """Both procedures for one share ``mu``: their test-split scores."""
    e1, e2, e3 = cfg.stage_epochs
    tag = f"mu{mu:g}"
    labelled_cfg = _train_config(cfg, cfg.target, e1)
    data = prepare(labelled_cfg, share=mu)
    unlabelled = prepare(labelled_cfg).train  # the whole target split; labels unused
    source = prepare(_train_config(cfg, cfg.source, e2), labels=_source_vocabulary(cfg)).train

    def start() -> nn.Module:
        seed_everything(cfg.seed)
        net, _ = load_source(source_path, cfg.variant)
        return with_classes(net, len(Action)).train()

    # Fine-tune only: stage 1 for as long as the three stages together.
    tc_ft = _train_config(cfg, cfg.target, e1 + e2 + e3)
    finetuned = _stage(cfg, tc_ft, data, start(), f"{tag}-finetune", None)
    # The three stages.
    net = _stage(cfg, labelled_cfg, data, start(), f"{tag}-stage1", None)
    heads = MmdHead(net.visual.fc.in_features), MmdHead(net.skeleton.fc.in_features)
    world = distributed.World()
    src = _cycle(loader(source, _train_config(cfg, cfg.source, e2), world, train=True))
    tgt = _cycle(loader(unlabelled, _train_config(cfg, cfg.target, e2), world, train=True))

    def mmd() -> torch.Tensor:
        (s_in, _), (t_in, _) = next(src), next(tgt)
        sv, ss = net.features(*s_in)
        tv, ts = net.features(*t_in)
        return cfg.mmd_weight * (heads[0](sv, tv) + heads[1](ss, ts))

    stage2 = [*extractor_parameters(net), *heads[0].parameters(), *heads[1].parameters()]
    net = _stage(cfg, _train_config(cfg, cfg.target, e2), data, net, f"{tag}-stage2", stage2, mmd)
    net = _stage(
        cfg, _train_config(cfg, cfg.target, e3), data, net, f"{tag}-stage3", head_parameters(net)
    )
    return {
        "mu": mu,
        "labelled": len(data.train),
        "transfer": _scores(net, data, labelled_cfg),
        "fine_tune": _scores(finetuned, data, labelled_cfg),
    }


def _markdown(rows: list[dict[str, Any]]) -> str:
    codes = [PAPER_CODES[a] for a in Action]
    lines = [
        "| mu | procedure | labelled | " + " | ".join(codes) + " | mAP | accuracy | n |",
        "|---|---|---|" + "---|" * (len(codes) + 3),
    ]
    for row in rows:
        for proc, name in (("transfer", "3 stages + MMD"), ("fine_tune", "fine-tune only")):
            s = row[proc]
            cells = [f"{100 * s['ap'][c]:.2f}%" if not np.isnan(s["ap"][c]) else "-" for c in codes]
            lines.append(
                f"| {row['mu']:.2f} | {name} | {row['labelled']} | "
                + " | ".join(cells)
                + f" | {100 * s['map']:.2f}% | {100 * s['accuracy']:.2f}% | {s['n']} |"
            )
    return "\n".join(lines) + "\n"


def study(cfg: TransferConfig) -> dict[str, Any]:
    """Pre-train once, then both procedures per mu; writes transfer.json and transfer.md."""
    out = Path(cfg.out)
    out.mkdir(parents=True, exist_ok=True)
    if cfg.threads:
        torch.set_num_threads(cfg.threads)
    source_path = pretrain(cfg)
    rows = [run_mu(cfg, mu, source_path) for mu in cfg.mus]
    result = {"config": json.loads(cfg.model_dump_json()), "rows": rows}
    (out / "transfer.json").write_text(json.dumps(result, indent=1) + "\n")
    (out / "transfer.md").write_text(
        "P1 table IV form: per-class average precision on the target test split.\n\n"
        + _markdown(rows)
    )
    return result
