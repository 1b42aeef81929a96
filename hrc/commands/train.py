"""``hrc train``: train one network on a twin dataset and export it with its training record.

    hrc train --model fusion --variant edge --data DATASET/index.json --out models/
    torchrun --standalone --nproc-per-node 2 "$(command -v hrc)" train --model safety ...

Library: ``edge.train.trainer`` (files written, checkpoints, resume: docs/training.md).
"""

from __future__ import annotations

import argparse
import shlex
import sys
from pathlib import Path

from shared.extras import needs_extra
from shared.model_specs import MODEL_NAMES


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("train", help="train a network on a twin dataset, then export it")
    p.add_argument("--model", required=True, choices=list(MODEL_NAMES), help="the network")
    p.add_argument("--variant", default="edge", help="config variant (default: edge)")
    p.add_argument("--data", required=True, type=Path, help="the dataset's index.json (or dir)")
    p.add_argument("--out", required=True, type=Path, help="output directory (created)")
    p.add_argument("--epochs", type=int, default=30, help="at most this many (default 30)")
    p.add_argument("--seed", type=int, default=0, help="torch/numpy/sampler seed (default 0)")
    p.add_argument(
        "--resume", action="store_true", help="continue from OUT/MODEL/VARIANT/model.last.pt"
    )
    p.add_argument("--batch", type=int, help="batch size (default fusion 8, safety 8, contact 64)")
    p.add_argument("--lr", type=float, default=1e-3, help="AdamW learning rate (default 1e-3)")
    p.add_argument("--patience", type=int, default=5, help="early stopping (default 5 epochs)")
    p.add_argument(
        "--balance",
        action="store_true",
        help="class-balanced batches and an unweighted loss (skewed labels)",
    )
    p.add_argument(
        "--select",
        default="accuracy",
        choices=["accuracy", "macro_f1"],
        help="validation figure that picks the epoch (default accuracy)",
    )
    p.add_argument(
        "--split",
        default="cross_subject",
        choices=["cross_subject", "cross_view"],
        help="which of the index's splits to train/validate/test on",
    )
    p.add_argument(
        "--scenario",
        action="append",
        default=[],
        dest="scenarios",
        help="only recordings of this scenario (repeatable; default all)",
    )
    p.add_argument(
        "--precision",
        default="auto",
        choices=["auto", "fp32", "bf16"],
        help="training precision (default auto: fp32; bf16 only when asked for)",
    )
    p.add_argument("--workers", type=int, default=0, help="DataLoader workers (default 0)")
    p.add_argument(
        "--cache-workers", type=int, default=1, help="processes extracting recordings (default 1)"
    )
    p.add_argument("--stride", type=int, help="frames between ticks (default N, the edge's)")
    p.add_argument("--max-steps", type=int, help="cap on steps per epoch (smoke runs)")
    p.add_argument("--threads", type=int, help="torch intra-op threads")
    p.add_argument("--no-augment", action="store_true", help="train without augmentation")
    p.add_argument("--no-int8", action="store_true", help="export fp32 only")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    from edge.errors import ConfigError

    with needs_extra("train", "hrc train"):
        from edge.train.progress import Progress
        from edge.train.trainer import TrainConfig, train

    try:
        cfg = TrainConfig(
            model=args.model,
            variant=args.variant,
            data=args.data,
            out=args.out,
            epochs=args.epochs,
            seed=args.seed,
            resume=args.resume,
            batch=args.batch,
            lr=args.lr,
            patience=args.patience,
            balance=args.balance,
            select=args.select,
            split_kind=args.split,
            scenarios=tuple(args.scenarios),
            precision=args.precision,
            workers=args.workers,
            cache_workers=args.cache_workers,
            stride=args.stride,
            max_steps=args.max_steps,
            threads=args.threads,
            augment=not args.no_augment,
            int8=not args.no_int8,
            command=shlex.join(["hrc", *sys.argv[1:]]),
        )
    except ValueError as exc:
        raise ConfigError(str(exc).replace("\n", " ")) from exc
    with Progress(enabled=None if not args.quiet else False) as progress:
        result = train(cfg, progress=progress)
    m = result.metrics
    print(
        f"{args.model}/{args.variant}: {result.epochs} epochs (best {result.best_epoch}), test "
        f"accuracy {m['test_accuracy']:.3f}, macro-F1 {m['test_macro_f1']:.3f} "
        f"(n={int(m['test_n'])}); {result.checkpoint}"
        + (f", {result.exported}" if result.exported else "")
    )
    return 0
