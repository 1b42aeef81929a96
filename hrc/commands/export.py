"""``hrc export``: write a network as ONNX plus its manifest into a model directory.

    hrc export --model contact --variant full --out models/   # models/contact/full/model.onnx
    hrc export --model safety --variant edge --out models/ --int8 --default  # + model.int8.*

``--out`` is a model repository (``edge.inference.repository``): the export goes into
``NAME/VARIANT/`` and becomes the model's default variant in ``repository.json`` when it has
none yet, or with ``--default``.

Library: ``edge.train.export`` (layout and manifest contents: docs/models.md).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from shared.extras import needs_extra
from shared.model_specs import MODEL_NAMES, model_spec


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "export", help="export a network to ONNX with its manifest (and int8 QDQ with --int8)"
    )
    p.add_argument("--model", required=True, choices=list(MODEL_NAMES), help="the network")
    p.add_argument(
        "--variant", help="config variant (default: the model's, shared.model_specs: edge)"
    )
    p.add_argument("--out", required=True, type=Path, help="model repository (created)")
    p.add_argument("--int8", action="store_true", help="also write model.int8.onnx/.json")
    p.add_argument(
        "--default",
        action="store_true",
        help="make this variant the model's default in repository.json (without it: only "
        "when the model has no default yet)",
    )
    p.add_argument(
        "--calibration",
        type=Path,
        help=".npz with one array per input for int8 calibration (default: the synthetic "
        "cell through the edge's preprocessing)",
    )
    p.add_argument(
        "--calibration-samples",
        type=int,
        default=32,
        help="synthetic-cell ticks for calibration (seed 0) and held out (seed 1), each "
        "(default 32)",
    )
    p.add_argument(
        "--int8-min-conv-channels",
        type=int,
        default=None,
        metavar="N",
        help="with --int8: convolutions with fewer input channels per group stay float "
        "(default 16, best on onnxruntime; 0 quantises every convolution, the stem "
        "included: docs/performance.md measures it on OpenVINO)",
    )
    p.add_argument("--weights", type=Path, help="torch state dict (default: random init)")
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    from edge.errors import ConfigError  # here, so `hrc` runs where edge/ is not installed

    with needs_extra("train", "hrc export"):
        from edge.train.export import export_model
    if args.calibration is not None and not args.int8:
        raise ConfigError("--calibration is only used with --int8")
    if args.int8_min_conv_channels is not None and not args.int8:
        raise ConfigError("--int8-min-conv-channels is only used with --int8")
    options = {}
    if args.int8_min_conv_channels is not None:
        options["int8_min_conv_channels"] = args.int8_min_conv_channels
    result = export_model(
        args.model,
        args.variant or model_spec(args.model).default_variant,
        args.out,
        int8=args.int8,
        calibration=args.calibration,
        weights=args.weights,
        calibration_samples=args.calibration_samples,
        held_out_samples=args.calibration_samples,
        default=args.default,
        **options,
    )
    for manifest, path in ((result.fp32, result.fp32_path), (result.int8, result.int8_path)):
        if manifest is None or path is None:
            continue
        print(
            f"{path}: {manifest.name}/{manifest.variant} {manifest.precision}, "
            f"{manifest.onnx_file} sha256 {manifest.onnx_sha256[:12]}"
        )
        if manifest.quantization is not None:
            q = manifest.quantization
            print(
                f"  int8 vs fp32 on {q['held_out']['samples']} held-out inputs "
                f"({q['held_out']['source']}): top-1 agreement {q['top1_agreement']:.3f}, "
                f"max |prob diff| {q['max_prob_abs_diff']:.4f}"
            )
            print("  " + json.dumps(q))
    from edge.inference.repository import REPOSITORY_FILE, Repository

    chosen = Repository.open(args.out).defaults[args.model]
    print(f"{args.out / REPOSITORY_FILE}: the edge loads {args.model}/{chosen} by default")
    sys.stdout.flush()
    return 0
