"""``hrc eval``: how good the models of a directory are on held-out twin data.

    hrc eval --models models --data HELD_OUT/index.json --out docs/results [--json]
    hrc eval --models models --data a.mcap b.mcap --out /tmp/eval
             [--source-model STUDY/source.pt]   # + the real-data top-3 (needs torch)

Writes ``results.json``, ``results.md`` and PNG figures into ``--out``; ``--json`` prints
``{"fusion": {"accuracy", "macro_f1", "n", ...}, ..., "separation": {"danger_recall",
"false_stop_rate", "distance_error_m"}}`` for the models present and the separation monitor
(``--v-h-floor`` picks its reading of the 1.6 m/s floor). ``--models`` is a model
repository: the default variants of its ``repository.json`` unless ``--variant
NAME=VARIANT`` picks others. With the train extra installed and the fusion variant's
``model.pt`` present, the stream ablation is added.
Library: ``edge.evaluation.run`` (docs/evaluation.md).
"""

from __future__ import annotations

import argparse
import json
import shlex
from pathlib import Path

DATA_ROOT = Path(__file__).resolve().parents[2].parent / "shared" / "data"


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("eval", help="evaluate exported models on held-out twin data")
    p.add_argument(
        "--models",
        type=Path,
        help="model repository (docs/models.md; left out: the separation section alone)",
    )
    p.add_argument(
        "--variant",
        action="append",
        default=[],
        dest="variants",
        metavar="NAME=VARIANT",
        help="evaluate this variant of NAME instead of the repository's default (repeatable)",
    )
    p.add_argument("--data", required=True, type=Path, nargs="+", help="index.json or .mcap files")
    p.add_argument("--out", required=True, type=Path, help="results directory (created)")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.add_argument("--source-model", type=Path, help="source.pt of hrc study transfer")
    p.add_argument(
        "--real-data",
        type=Path,
        default=DATA_ROOT,
        help="the shared real recordings (ntu/, kinect/)",
    )
    p.add_argument(
        "--v-h-floor",
        choices=("always", "approaching"),
        default=None,
        help="the separation section's reading of ISO/TS 15066's 1.6 m/s floor (default: the "
        "edge's, docs/separation.md)",
    )
    p.set_defaults(func=_run)


def _torch_hooks(args: argparse.Namespace, variant: str | None):
    """The ablation hook when torch and the fusion variant's model.pt are there (else none)."""
    from edge.inference.repository import CHECKPOINT, variant_dir

    if variant is None or args.models is None:
        return []
    checkpoint = variant_dir(args.models, "fusion", variant) / CHECKPOINT
    if not checkpoint.is_file():
        return []
    try:
        from edge.train.torch_eval import ablation_hook
    except ImportError:
        return []
    return [ablation_hook(checkpoint, variant)]


def _command(args: argparse.Namespace) -> str:
    """The command these results came from, rebuilt from the parsed arguments (so it is right
    when ``hrc.cli.main`` is called with its own argv, not only from the shell)."""
    words = ["hrc", "eval"]
    if args.models is not None:
        words += ["--models", str(args.models)]
    for item in args.variants:
        words += ["--variant", item]
    words += ["--data", *map(str, args.data)]
    words += ["--out", str(args.out)]
    if args.source_model is not None:
        words += ["--source-model", str(args.source_model)]
    if args.real_data != DATA_ROOT:
        words += ["--real-data", str(args.real_data)]
    if args.v_h_floor is not None:
        words += ["--v-h-floor", args.v_h_floor]
    if args.json:
        words.append("--json")
    return shlex.join(words)


def _run(args: argparse.Namespace) -> int:
    from edge.evaluation.report import write
    from edge.evaluation.run import evaluate_directory
    from edge.inference.repository import Repository, parse_variants

    command = _command(args)
    variants = parse_variants(args.variants)
    fusion = None
    if args.models is not None:
        repository = Repository.open(args.models)
        fusion = variants.get("fusion") or repository.defaults.get("fusion")
        fusion = fusion if repository.has("fusion", variant=fusion) else None
    hooks = _torch_hooks(args, fusion)
    from edge.separation.protective import ProtectiveParams

    params = (
        ProtectiveParams() if args.v_h_floor is None else ProtectiveParams(v_h_floor=args.v_h_floor)
    )
    result = evaluate_directory(
        args.models, args.data, args.out, hooks=hooks, variants=variants, separation=params
    )
    if args.source_model is not None:
        from edge.train.torch_eval import real_sanity
        from edge.train.transfer import source_variant

        # The source model's own variant (a tiny pre-training beside edge models is usual).
        source = source_variant(args.source_model)
        result["sanity"] = real_sanity(args.source_model, source, args.real_data)
    _, md_path = write(result, args.out, command)
    if args.json:
        print(json.dumps(result["summary"], indent=1))
    else:
        print(md_path.read_text(), end="")
    return 0
