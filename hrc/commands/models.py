"""``hrc models``: what a model repository holds, and converting the old flat layout.

    hrc models list models/        # each model's variants, the default marked, precisions
    hrc models convert OLD_DIR     # fusion.onnx, fusion.json, ... -> fusion/VARIANT/model.onnx ...

Layout: ``edge.inference.repository`` (docs/models.md). ``convert`` reads each model's
variant from its manifest, moves its files (ONNX, manifests, checkpoints, logs, metrics)
into ``NAME/VARIANT/`` and writes ``repository.json`` naming them the defaults. In a git
work tree, ``git add -A DIR`` afterwards records the moves as renames.
"""

from __future__ import annotations

import argparse
from pathlib import Path


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("models", help="list a model repository, or convert the old flat layout")
    actions = p.add_subparsers(dest="action", required=True, metavar="ACTION")
    listing = actions.add_parser("list", help="each model's variants, the default marked")
    listing.add_argument("repository", type=Path, help="a model repository (models/)")
    listing.set_defaults(func=_list)
    convert = actions.add_parser(
        "convert", help="move a flat directory (fusion.onnx, ...) into NAME/VARIANT/"
    )
    convert.add_argument(
        "directory", type=Path, help="a flat model directory (NAME.onnx, NAME.json, ...)"
    )
    convert.set_defaults(func=_convert)


def _list(args: argparse.Namespace) -> int:
    from edge.inference.repository import Repository, manifest_file
    from shared.model_specs import MODEL_NAMES

    repository = Repository.open(args.repository)
    for name in MODEL_NAMES:
        default = repository.defaults.get(name)
        for variant in repository.variants(name):
            folder = repository.root / name / variant
            precisions = [p for p in ("fp32", "int8") if (folder / manifest_file(p)).is_file()]
            manifest = repository.manifest(name, precisions[0], variant, verify_sha=False)
            mark = "*" if variant == default else " "
            trained = "trained" if manifest.trained else "UNTRAINED"
            print(
                f"{mark} {name}/{variant}: {' '.join(precisions)}, arch "
                f"v{manifest.architecture_version}, {trained}"
            )
        if default is not None and default not in repository.variants(name):
            print(f"! {name}: the default variant {default} is missing")
    print("(* the default variant the edge loads; repository.json)")
    return 0


def _convert(args: argparse.Namespace) -> int:
    from edge.inference.repository import REPOSITORY_FILE, Repository, convert_flat

    moved = convert_flat(args.directory)
    for old, new in moved:
        print(f"{old} -> {new}")
    defaults = Repository.open(args.directory).defaults
    print(
        f"{args.directory / REPOSITORY_FILE}: default "
        + ", ".join(f"{n}={v}" for n, v in defaults.items())
    )
    return 0
