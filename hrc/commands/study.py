"""``hrc study``: the papers' studies, each a set of training runs and one table.

    hrc study transfer --source DAILY/index.json --target ASSEMBLY/index.json --out DIR
    hrc study contact-window --data CONTACT/index.json --out DIR

``transfer``: P1's three-stage MMD transfer beside fine-tune-only for each mu (P1 table IV
form; ``edge.train.transfer``). ``contact-window``: the contact CNN at W = 100, 200, 300
(P2 table 3 form; ``edge.train.contact_study``). Both resume with ``--resume``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from shared.extras import needs_extra


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("study", help="P1's transfer study or P2's contact window study")
    studies = p.add_subparsers(dest="study", required=True, metavar="STUDY")
    t = studies.add_parser("transfer", help="P1 III.B.1: pre-train, three stages with MMD")
    t.add_argument("--source", required=True, type=Path, help="daily-action dataset index")
    t.add_argument("--target", required=True, type=Path, help="assembly-action dataset index")
    t.add_argument("--out", required=True, type=Path, help="output directory (created)")
    t.add_argument("--variant", default="edge", help="fusion config variant (default edge)")
    t.add_argument(
        "--mu",
        type=float,
        nargs="+",
        default=[0.05, 0.10, 0.20],
        help="fractions of the target data to train on (default 0.05 0.10 0.20)",
    )
    t.add_argument(
        "--pretrain-epochs", type=int, default=20, help="epochs on the source (default 20)"
    )
    t.add_argument(
        "--stage-epochs",
        type=int,
        nargs=3,
        default=[10, 10, 5],
        metavar="E",
        help="epochs of the three transfer stages (default 10 10 5)",
    )
    t.add_argument(
        "--mmd-weight", type=float, default=1.0, help="weight of the MMD loss (default 1)"
    )
    t.add_argument("--seed", type=int, default=0, help="torch/numpy/sampler seed (default 0)")
    t.add_argument("--threads", type=int, help="torch intra-op threads")
    t.add_argument(
        "--precision",
        default="auto",
        choices=["auto", "fp32", "bf16"],
        help="training precision (default auto: fp32; bf16 only when asked for)",
    )
    t.add_argument("--max-steps", type=int, help="cap on steps per epoch (smoke runs)")
    t.add_argument(
        "--cache-workers", type=int, default=1, help="processes extracting recordings (default 1)"
    )
    t.add_argument(
        "--resume", action="store_true", help="continue from the last checkpoints in OUT"
    )
    t.set_defaults(func=_transfer)
    c = studies.add_parser("contact-window", help="P2 3.2.2: W = 100, 200, 300")
    c.add_argument("--data", required=True, type=Path, help="dataset index")
    c.add_argument("--out", required=True, type=Path, help="output directory (created)")
    c.add_argument(
        "--epochs", type=int, default=60, help="at most this many per window (default 60)"
    )
    c.add_argument("--seed", type=int, default=0, help="torch/numpy/sampler seed (default 0)")
    c.add_argument("--threads", type=int, help="torch intra-op threads")
    c.add_argument("--max-steps", type=int, help="cap on steps per epoch (smoke runs)")
    c.add_argument(
        "--resume", action="store_true", help="continue from the last checkpoints in OUT"
    )
    c.set_defaults(func=_contact_window)


def _imports():
    with needs_extra("train", "hrc study"):
        from edge.train import contact_study, trainer, transfer
    return contact_study, transfer, trainer


def _transfer(args: argparse.Namespace) -> int:
    _, transfer, _ = _imports()
    cfg = transfer.TransferConfig(
        source=args.source,
        target=args.target,
        out=args.out,
        variant=args.variant,
        mus=tuple(args.mu),
        pretrain_epochs=args.pretrain_epochs,
        stage_epochs=tuple(args.stage_epochs),
        mmd_weight=args.mmd_weight,
        seed=args.seed,
        threads=args.threads,
        precision=args.precision,
        max_steps=args.max_steps,
        cache_workers=args.cache_workers,
        resume=args.resume,
    )
    transfer.study(cfg)
    print((args.out / "transfer.md").read_text(), end="")
    return 0


def _contact_window(args: argparse.Namespace) -> int:
    contact_study, _, trainer = _imports()
    base = trainer.TrainConfig(
        model="contact",
        data=args.data,
        out=args.out,
        epochs=args.epochs,
        seed=args.seed,
        threads=args.threads,
        max_steps=args.max_steps,
        resume=args.resume,
    )
    contact_study.study(base, args.out)
    print((args.out / "contact_window.md").read_text(), end="")
    return 0
