"""The model repository: one folder per model and variant, and the file that names the defaults.

    REPO/repository.json                 {"format": 1, "default": {"fusion": "edge", ...}}
    REPO/<name>/<variant>/model.onnx     fp32 ONNX             (hrc export, hrc train)
    REPO/<name>/<variant>/model.json     its manifest          (edge.inference.manifest)
    REPO/<name>/<variant>/model.int8.onnx + model.int8.json    int8 QDQ copy (--int8)
    REPO/<name>/<variant>/model.pt       best epoch's torch checkpoint  (hrc train)
    REPO/<name>/<variant>/model.last.pt  resumable state of the last epoch (not shipped)
    REPO/<name>/<variant>/log.jsonl      one JSON line per epoch        (hrc train)
    REPO/<name>/<variant>/metrics.json   the test split's full report   (hrc train)

``repository.json`` says which variant of each model the edge loads unless told otherwise
(``hrc edge --variant NAME=VARIANT``). A manifest's ``name`` and ``variant`` must be its
folder's (``load_variant_manifest``), so a path says what is in it. The old flat layout
(``REPO/fusion.onnx`` + ``fusion.json`` ...) is refused with the command that converts it
(``convert_flat``: ``hrc models convert REPO``). Torch-free.
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

from edge.errors import ConfigError, ManifestError
from edge.inference.manifest import Manifest, load_manifest
from shared.model_specs import MODEL_NAMES

__all__ = [
    "CHECKPOINT",
    "FORMAT",
    "LAST_CHECKPOINT",
    "LOG",
    "METRICS",
    "REPOSITORY_FILE",
    "Repository",
    "convert_flat",
    "flat_files",
    "load_variant_manifest",
    "manifest_file",
    "onnx_file",
    "parse_variants",
    "set_default",
    "variant_dir",
]

REPOSITORY_FILE = "repository.json"
#: The version of ``repository.json``'s format.
FORMAT = 1
CHECKPOINT = "model.pt"
LAST_CHECKPOINT = "model.last.pt"
LOG = "log.jsonl"
METRICS = "metrics.json"
#: The old flat layout's ``NAME<suffix>`` -> the file's name in ``<name>/<variant>/``.
_FLAT = {
    ".onnx": "model.onnx",
    ".json": "model.json",
    ".int8.onnx": "model.int8.onnx",
    ".int8.json": "model.int8.json",
    ".pt": CHECKPOINT,
    ".last.pt": LAST_CHECKPOINT,
    ".log.jsonl": LOG,
    ".metrics.json": METRICS,
}


def onnx_file(precision: str = "fp32") -> str:
    return "model.onnx" if precision == "fp32" else f"model.{precision}.onnx"


def manifest_file(precision: str = "fp32") -> str:
    return "model.json" if precision == "fp32" else f"model.{precision}.json"


def variant_dir(root: Path, name: str, variant: str) -> Path:
    return Path(root) / name / variant


def flat_files(root: Path) -> list[str]:
    """The files of ``root`` named as the old flat layout named them (``fusion.onnx``, ...)."""
    root = Path(root)
    return [
        f"{name}{suffix}"
        for name in MODEL_NAMES
        for suffix in _FLAT
        if (root / f"{name}{suffix}").is_file()
    ]


def _refuse_flat(root: Path) -> None:
    found = flat_files(root)
    if found:
        raise ConfigError(
            f"{root} has the old flat model layout ({', '.join(found[:3])}"
            f"{', ...' if len(found) > 3 else ''}); convert it with: hrc models convert {root} "
            "(NAME/VARIANT/model.onnx + repository.json, docs/models.md)"
        )


def load_variant_manifest(path: Path, *, verify_sha: bool = True) -> Manifest:
    """``load_manifest`` of ``REPO/<name>/<variant>/model*.json``, refused (``ManifestError``)
    when the manifest names another model or variant than its folder."""
    manifest = load_manifest(path, verify_sha=verify_sha)
    variant, name = path.parent.name, path.parent.parent.name
    if (manifest.name, manifest.variant) != (name, variant):
        raise ManifestError(
            f"{path}: the manifest is {manifest.name}/{manifest.variant} but its folder is "
            f"{name}/{variant}; a variant lives in REPO/<name>/<variant>/ (re-export it there)"
        )
    return manifest


def parse_variants(items: list[str] | Mapping[str, str] | None) -> dict[str, str]:
    """``["safety=edge"]`` (``hrc edge --variant``) as ``{"safety": "edge"}``."""
    if items is None:
        return {}
    if isinstance(items, Mapping):
        pairs = list(items.items())
    else:
        pairs = [tuple(item.split("=", 1)) if "=" in item else (item, "") for item in items]
    out: dict[str, str] = {}
    for name, variant in pairs:
        if name not in MODEL_NAMES or not variant:
            raise ConfigError(
                f"--variant takes NAME=VARIANT with NAME in {list(MODEL_NAMES)}, got "
                f"{name}={variant}"
            )
        out[name] = variant
    return out


@dataclass(frozen=True)
class Repository:
    """An opened repository: its root and the default variant of each model it names."""

    root: Path
    defaults: dict[str, str]

    @classmethod
    def open(cls, root: Path) -> Repository:
        """``ConfigError`` for a missing directory, the old flat layout (with the command that
        converts it) or a missing or invalid ``repository.json``."""
        root = Path(root)
        if not root.is_dir():
            raise ConfigError(f"model repository {root} does not exist")
        _refuse_flat(root)
        path = root / REPOSITORY_FILE
        if not path.is_file():
            raise ConfigError(
                f"{root} is not a model repository: it has no {REPOSITORY_FILE} (hrc export "
                "and hrc train write one; docs/models.md)"
            )
        try:
            raw = json.loads(path.read_text())
            defaults = raw["default"]
            fmt = raw.get("format")
        except (OSError, ValueError, KeyError, TypeError, AttributeError) as exc:
            raise ConfigError(f"{path}: not a repository file ({exc!r})") from exc
        if fmt != FORMAT:
            raise ConfigError(f"{path}: format {fmt!r}, this edge reads format {FORMAT}")
        if not isinstance(defaults, dict) or not all(
            isinstance(k, str) and k in MODEL_NAMES and isinstance(v, str) and v
            for k, v in defaults.items()
        ):
            raise ConfigError(
                f"{path}: 'default' must map model names {list(MODEL_NAMES)} to variant names"
            )
        return cls(root, dict(defaults))

    def variants(self, name: str) -> list[str]:
        """The variants of ``name`` that have a manifest (fp32 or int8)."""
        folder = self.root / name
        if not folder.is_dir():
            return []
        return sorted(
            d.name
            for d in folder.iterdir()
            if d.is_dir() and any((d / manifest_file(p)).is_file() for p in ("fp32", "int8"))
        )

    def variant(self, name: str, override: str | None = None) -> str:
        """``override``, else the repository's default variant of ``name``."""
        if override:
            return override
        if name not in self.defaults:
            raise ConfigError(
                f"{self.root / REPOSITORY_FILE} names no default variant of {name} (variants "
                f"here: {', '.join(self.variants(name)) or 'none'}; hrc export --default)"
            )
        return self.defaults[name]

    def manifest_path(self, name: str, precision: str = "fp32", variant: str | None = None) -> Path:
        return variant_dir(self.root, name, self.variant(name, variant)) / manifest_file(precision)

    def has(self, name: str, precision: str = "fp32", variant: str | None = None) -> bool:
        """Whether the (default) variant of ``name`` has a manifest of ``precision``."""
        if variant is None and name not in self.defaults:
            return False
        return self.manifest_path(name, precision, variant).is_file()

    def manifest(
        self,
        name: str,
        precision: str = "fp32",
        variant: str | None = None,
        *,
        verify_sha: bool = True,
    ) -> Manifest:
        """The manifest of ``name``'s (default) variant, its ONNX file's sha256 checked."""
        path = self.manifest_path(name, precision, variant)
        if not path.is_file():
            chosen = self.variant(name, variant)
            raise ConfigError(
                f"model repository {self.root} has no {name}/{chosen}/{path.name} (variants of "
                f"{name} here: {', '.join(self.variants(name)) or 'none'}; run hrc export)"
            )
        return load_variant_manifest(path, verify_sha=verify_sha)

    def model(
        self, name: str, precision: str = "fp32", variant: str | None = None
    ) -> tuple[Manifest, Path]:
        """The checked manifest of ``name``'s (default) variant and its ONNX file's path."""
        manifest = self.manifest(name, precision, variant)
        return manifest, self.manifest_path(name, precision, variant).parent / manifest.onnx_file


def _write_json(path: Path, value: object) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(value, indent=2) + "\n")
    os.replace(tmp, path)


def set_default(root: Path, name: str, variant: str, *, replace: bool = False) -> str:
    """Make ``variant`` the default of ``name`` in ``root/repository.json`` (created) when it
    has none yet, or always with ``replace``; returns the default it has now."""
    root = Path(root)
    path = root / REPOSITORY_FILE
    defaults: dict[str, str] = {}
    if path.is_file():
        defaults = dict(Repository.open(root).defaults)
    if replace or name not in defaults:
        defaults[name] = variant
        ordered = {n: defaults[n] for n in MODEL_NAMES if n in defaults}
        _write_json(path, {"format": FORMAT, "default": ordered})
    return defaults[name]


def _rename_onnx_file(manifest_path: Path, new: str) -> None:
    """Point a moved manifest at its renamed ONNX file, changing only that line."""
    text = manifest_path.read_text()
    old = json.loads(text)["onnx_file"]
    line = f'"onnx_file": {json.dumps(old)}'
    if text.count(line) == 1:
        text = text.replace(line, f'"onnx_file": {json.dumps(new)}')
    else:  # written by another JSON writer: rewrite it whole
        raw = json.loads(text)
        raw["onnx_file"] = new
        text = json.dumps(raw, indent=2) + "\n"
    manifest_path.write_text(text)


def convert_flat(root: Path) -> list[tuple[Path, Path]]:
    """Move a flat model directory's files into ``<name>/<variant>/`` (the variant read from
    each model's manifest) and write ``repository.json`` naming them the defaults. Returns
    the (old, new) paths moved. ``ConfigError`` before anything moves when a model's files
    have no manifest to read the variant from, or a target file exists already."""
    root = Path(root)
    if not root.is_dir():
        raise ConfigError(f"{root} does not exist")
    plan: list[tuple[Path, Path]] = []
    variants: dict[str, str] = {}
    for name in MODEL_NAMES:
        files = {s: root / f"{name}{s}" for s in _FLAT if (root / f"{name}{s}").is_file()}
        if not files:
            continue
        source = files.get(".json") or files.get(".int8.json")
        if source is None:
            raise ConfigError(
                f"{root}: {', '.join(p.name for p in files.values())} but no {name}.json to "
                "read the variant from; move them into NAME/VARIANT/ by hand (docs/models.md)"
            )
        variant = load_manifest(source, verify_sha=False).variant
        variants[name] = variant
        for suffix, path in files.items():
            plan.append((path, variant_dir(root, name, variant) / _FLAT[suffix]))
    if not plan:
        raise ConfigError(f"{root} has no flat model files (fusion.onnx, ...) to convert")
    taken = [str(new) for _, new in plan if new.exists()]
    if taken:
        raise ConfigError(f"not converting {root}: {', '.join(taken)} exist already")
    for old, new in plan:
        new.parent.mkdir(parents=True, exist_ok=True)
        os.replace(old, new)
        if new.name in (manifest_file("fp32"), manifest_file("int8")):
            precision = "fp32" if new.name == manifest_file("fp32") else "int8"
            _rename_onnx_file(new, onnx_file(precision))
    for name, variant in variants.items():
        set_default(root, name, variant)
    return plan
