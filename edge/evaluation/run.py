"""``hrc eval``: the exported models of a repository on held-out twin data, as the edge runs them.

The models are the default variants of the repository's ``repository.json``
(``edge.inference.repository``), or those ``variants`` names.

Data: a dataset index (its ``test`` split read twice, cross-subject and cross-view, each
reported apart; an index made with ``--held-out`` is read once as ``held_out``) or MCAP
files (one set, ``files``). Samples come through ``edge.datasets`` (the edge's own input
path, every no-contact window kept), shaped by the directory's manifests, and each model
runs on the backend the edge uses (``edge.inference.models.OnnxModel``, onnxruntime).

Per set also the separation monitor's section (``edge.evaluation.separation``: no model,
the simulator's geometry as the truth). Per model and set: ``classification_report``
(accuracy, macro-F1, per-class precision and recall, confusion matrix, n) and a confusion
PNG; the safety engineer's numbers, each a rate with its Wilson 95 % interval and n
(``SAFETY_QUESTIONS``); for the fusion model P1's
early-prediction curve (accuracy against the share of the action observed at the tick,
10 % bins); for every ``model.int8.onnx`` its top-1 agreement with fp32 and both
accuracies on the same samples. Torch-free (the stream ablation and the real-data sanity
check need the torch checkpoints: ``edge.train.torch_eval``).
"""

from __future__ import annotations

import hashlib
import logging
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from edge.datasets.cache import Shard, ensure
from edge.datasets.index import DatasetIndex, IndexEntry
from edge.datasets.recording import RecordingError, RecordingReader
from edge.errors import ConfigError
from edge.evaluation.metrics import classification_report, rate, wilson
from edge.evaluation.plots import confusion_png, curve_png
from edge.evaluation.separation import evaluate_separation
from edge.inference.manifest import Manifest
from edge.inference.models import MODEL_NAMES, OnnxModel
from edge.inference.repository import Repository
from edge.inference.shapes import DEFAULT_SHAPES, ModelShapes
from edge.pipeline.contact import normalise_window
from edge.separation.protective import ProtectiveParams
from shared.model_specs import model_spec

__all__ = ["SAFETY_QUESTIONS", "EvalSet", "Outputs", "data_sets", "evaluate_directory"]

log = logging.getLogger(__name__)

#: The safety engineer's questions: (name, model, true classes, predicted classes that
#: count as the event). "Read as safe": a prediction the CDM (DESIGN.md section 8) turns into
#: ``safe`` with no contact (states) or with a safe state (contact) while the truth is danger.
SAFETY_QUESTIONS: tuple[tuple[str, str, tuple[str, ...], tuple[str, ...]], ...] = (
    (
        "recall dangerous_observation",
        "safety",
        ("dangerous_observation",),
        ("dangerous_observation",),
    ),
    ("recall interaction", "safety", ("interaction",), ("interaction",)),
    (
        "dangerous_observation read as safe (passing, observation, interaction)",
        "safety",
        ("dangerous_observation",),
        ("passing", "observation", "interaction"),
    ),
    ("recall incidental_link5", "contact", ("incidental_link5",), ("incidental_link5",)),
    ("recall incidental_link6", "contact", ("incidental_link6",), ("incidental_link6",)),
    (
        "incidental contact read as no_contact",
        "contact",
        ("incidental_link5", "incidental_link6"),
        ("no_contact",),
    ),
    (
        "incidental contact read as intentional (safe beside interaction)",
        "contact",
        ("incidental_link5", "incidental_link6"),
        ("intentional_link5", "intentional_link6"),
    ),
)


@dataclass(frozen=True)
class EvalSet:
    name: str
    entries: list[IndexEntry]


def _file_entry(path: Path) -> IndexEntry:
    with RecordingReader(path) as reader:
        info = reader.info
    with path.open("rb") as handle:
        digest = hashlib.file_digest(handle, "sha256").hexdigest()
    seed = int(info.get("seed", -1)) if str(info.get("seed", "")).lstrip("-").isdigit() else -1
    return IndexEntry(
        path,
        digest,
        seed,
        info.get("subject", "?"),
        None,
        info.get("scenario", "?"),
        {"cross_subject": "held_out", "cross_view": "held_out"},
    )


def data_sets(data: list[Path]) -> list[EvalSet]:
    """What ``--data`` names, as the sets to report apart (module doc)."""
    if len(data) == 1 and (data[0].is_dir() or data[0].suffix == ".json"):
        index = DatasetIndex.load(data[0])
        held = index.select("held_out")
        if held:
            return [EvalSet("held_out", held)]
        sets = [
            EvalSet(kind, index.select("test", kind=kind))
            for kind in ("cross_subject", "cross_view")
        ]
        sets = [s for s in sets if s.entries]
        if not sets:
            raise ConfigError(f"{index.path}: no test or held-out recordings to evaluate on")
        return sets
    missing = [p for p in data if not p.is_file()]
    if missing:
        raise ConfigError(f"--data: {', '.join(map(str, missing))} not found")
    return [EvalSet("files", [_file_entry(p) for p in data])]


def _load(directory: Path, variants: dict[str, str] | None = None) -> dict[str, dict[str, Any]]:
    """The default variant (or the one ``variants`` names) of each model the repository has."""
    repository = Repository.open(directory)
    chosen = variants or {}
    found: dict[str, dict[str, Any]] = {}
    for name in MODEL_NAMES:
        if name not in repository.defaults and name not in chosen:
            continue  # a repository of some models: only theirs are evaluated
        manifest = repository.manifest(name, variant=chosen.get(name))
        folder = repository.manifest_path(name, variant=chosen.get(name)).parent
        entry: dict[str, Any] = {
            "manifest": manifest,
            "fp32": OnnxModel(manifest, folder / manifest.onnx_file, threads=2),
        }
        if repository.has(name, "int8", chosen.get(name)):
            m8 = repository.manifest(name, "int8", chosen.get(name))
            entry["int8"] = OnnxModel(m8, folder / m8.onnx_file, threads=2)
        found[name] = entry
    if not found:
        raise ConfigError(
            f"{directory}: no fusion, safety or contact model with a default variant in "
            "repository.json (hrc export)"
        )
    return found


def _shapes(manifests: dict[str, Manifest]) -> ModelShapes:
    # The models a directory lacks take the default shapes (only their parts are skipped).
    return ModelShapes.of(manifests, DEFAULT_SHAPES)


@dataclass(frozen=True)
class Outputs:
    """One model's probabilities on one set, the true label indices and each sample's meta."""

    probs: np.ndarray
    labels: np.ndarray
    meta: list[dict[str, Any]]


def _run(model: OnnxModel, name: str, shards: list[Shard], shapes: ModelShapes) -> Outputs:
    spec = model_spec(name)
    lookup = {label: i for i, label in enumerate(model.labels)}
    rows = [
        (s, r, lookup[m[spec.field]])
        for s, shard in enumerate(shards)
        for r, m in enumerate(shard.meta)
        if m.get(spec.field) in lookup
    ]
    # The dataset cache keeps the contact model's raw rows; the window is normalised here.
    keys = ("rows",) if name == "contact" else spec.inputs
    probs = []
    for start in range(0, len(rows), spec.eval_batch):
        chunk = rows[start : start + spec.eval_batch]
        arrays = {k: np.stack([shards[s].arrays[k][r] for s, r, _ in chunk]) for k in keys}
        if name == "contact":
            c = shapes.contact
            probs.append(model.run(window=normalise_window(arrays.pop("rows"), c.mean, c.std)))
        else:
            probs.append(model.run(**arrays))
    meta = [{**shards[s].meta[r], "recording": shards[s].recording.name} for s, r, _ in rows]
    classes = len(model.labels)
    return Outputs(
        np.concatenate(probs) if probs else np.zeros((0, classes), np.float32),
        np.array([y for _, _, y in rows], dtype=np.int64),
        meta,
    )


def safety_numbers(name: str, out: Outputs, labels: list[str]) -> dict[str, Any]:
    """The safety engineer's questions of ``SAFETY_QUESTIONS`` that concern ``name``."""
    predicted = out.probs.argmax(axis=1) if len(out.probs) else np.zeros(0, int)
    answers = {}
    for question, model, truth, events in SAFETY_QUESTIONS:
        if model != name:
            continue
        t = np.isin(out.labels, [labels.index(c) for c in truth])
        e = np.isin(predicted, [labels.index(c) for c in events])
        answers[question] = rate(int((t & e).sum()), int(t.sum()))
    return answers


def early_curve(out: Outputs) -> list[dict[str, Any]]:
    """Fusion accuracy per 10 % bin of the observed share of the action (bin upper edges)."""
    shares = np.array([m.get("observed", math.nan) for m in out.meta], dtype=float)
    correct = out.probs.argmax(axis=1) == out.labels if len(out.probs) else np.zeros(0, bool)
    points = []
    for k in range(1, 11):
        low, high = (k - 1) / 10, k / 10
        inside = (shares > low) & (shares <= high)
        n, hits = int(inside.sum()), int(correct[inside].sum())
        lo, hi = wilson(hits, n)
        points.append(
            {"observed": high, "accuracy": hits / n if n else math.nan, "n": n, "ci95": [lo, hi]}
        )
    return points


def _int8(entry: dict[str, Any], name: str, shards, shapes, fp32: Outputs) -> dict[str, Any]:
    out = _run(entry["int8"], name, shards, shapes)
    a, b = fp32.probs.argmax(axis=1), out.probs.argmax(axis=1)
    n = len(a)
    return {
        "top1_agreement": rate(int((a == b).sum()), n),
        "fp32_accuracy": float((a == fp32.labels).mean()) if n else math.nan,
        "int8_accuracy": float((b == out.labels).mean()) if n else math.nan,
        "max_prob_abs_diff": float(np.abs(out.probs - fp32.probs).max()) if n else math.nan,
        "n": n,
    }


def evaluate_directory(
    directory: Path | None,
    data: list[Path],
    out: Path,
    *,
    hooks: Sequence[Callable[[str, list[Shard], list[str]], dict[str, Any]]] = (),
    variants: dict[str, str] | None = None,
    separation: ProtectiveParams | None = None,
) -> dict[str, Any]:
    """Every model of ``directory`` on every set of ``data``; figures under ``out``. Returns
    ``{"models": ..., "sets": {set: {model: {...}}}, "summary": {model: {...}}}`` where
    the summary is the first set's (held-out, cross-subject or files). Each of ``hooks``
    gets (model name, that model's shards of a set, its labels) and returns fields added
    to that model's results (the torch-side ablation). ``variants`` picks other variants
    than the repository's defaults. ``separation``: the separation monitor's parameters for
    its section (``edge.evaluation.separation``; default the edge's), in
    ``result["separation"][set]`` and the summary's ``separation``."""
    directory = None if directory is None else Path(directory)
    out = Path(out)
    # no directory: the separation section alone (the monitor needs no model)
    models = _load(directory, variants) if directory is not None else {}
    manifests = {n: e["manifest"] for n, e in models.items()}
    shapes = _shapes(manifests)
    sets = data_sets([Path(p) for p in data])
    parts = tuple(n for n in MODEL_NAMES if n in models)
    results: dict[str, Any] = {}
    separations: dict[str, Any] = {}
    outputs: dict[tuple[str, str], Outputs] = {}
    for s in sets:
        try:
            shards = [ensure(e, shapes, parts) for e in s.entries] if parts else []
        except RecordingError as exc:
            raise ConfigError(str(exc)) from exc
        per_model: dict[str, Any] = {}
        for name, entry in models.items():
            labels = list(entry["fp32"].labels)
            got = _run(entry["fp32"], name, [d[name] for d in shards], shapes)
            outputs[(s.name, name)] = got
            predicted = got.probs.argmax(axis=1) if len(got.probs) else np.zeros(0, int)
            report = classification_report(got.labels, predicted, labels)
            figure = confusion_png(
                report["confusion"],
                labels,
                f"{name}/{manifests[name].variant} on {s.name} (n={report['n']})",
                out / f"{name}-{s.name}-confusion.png",
            )
            result = {
                **report,
                "confusion_png": figure.name,
                "safety_engineer": safety_numbers(name, got, labels),
            }
            if name == "fusion":
                result["early_prediction"] = early_curve(got)
            if "int8" in entry:
                result["int8"] = _int8(entry, name, [d[name] for d in shards], shapes, got)
            for hook in hooks:
                result.update(hook(name, [d[name] for d in shards], labels))
            per_model[name] = result
        results[s.name] = per_model
        separations[s.name] = evaluate_separation([e.path for e in s.entries], separation)
    if "fusion" in models:
        curve_png(
            {
                s: [
                    (p["observed"], p["accuracy"], *p["ci95"])
                    for p in r["fusion"]["early_prediction"]
                ]
                for s, r in results.items()
            },
            "P1 early prediction: fusion accuracy by observed share",
            out / "fusion-early-prediction.png",
        )
    first = sets[0].name
    summary = {
        name: {
            "accuracy": r["accuracy"],
            "macro_f1": r["macro_f1"],
            "n": r["n"],
            "set": first,
            **({"int8_agreement": r["int8"]["top1_agreement"]["rate"]} if "int8" in r else {}),
        }
        for name, r in results[first].items()
    }
    described = {
        n: {
            "variant": m.variant,
            "architecture_version": m.architecture_version,
            "sha256": m.onnx_sha256[:12],
            "trained": m.trained,
            "training": m.training.model_dump(mode="json") if m.training else None,
        }
        for n, m in manifests.items()
    }
    summary["separation"] = separation_summary(separations[first]["all"], first)
    return {
        "models": described,
        "sets": results,
        "separation": separations,
        "summary": summary,
    }


def separation_summary(report: dict[str, Any], set_name: str) -> dict[str, Any]:
    """The separation figures ``hrc eval --json`` prints, each with its n."""
    error = report["distance_error_m"]
    return {
        "danger_recall": {k: report["danger_recall"][k] for k in ("rate", "n")},
        "false_stop_rate": {k: report["false_stop_rate"][k] for k in ("rate", "n")},
        "distance_error_m": {k: error[k] for k in ("p50", "p95", "n")},
        "set": set_name,
    }
