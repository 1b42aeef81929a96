"""Real (small) ONNX files with manifests, made with ``onnx.helper`` for the runtime's tests.

Each graph is ``probs = softmax(mean(inputs) * [0, 1, ..., C-1])``: a positive mean input
makes the last class win, a negative one the first. uint8 image inputs are normalised in the
graph as the real networks do, here to ``pixel / 255 - 0.5`` (so a frame darker than mid
grey makes the first class win). That is enough to see that the edge feeds what it should
(dtypes, normalisation, batching) without torch. The integration tests use the real exported
networks.
"""

from __future__ import annotations

from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np
import onnx
from onnx import TensorProto, helper, numpy_helper

from edge.inference.manifest import Manifest, TensorSpec, TrainingInfo, sha256_file
from edge.inference.repository import (
    Repository,
    manifest_file,
    onnx_file,
    set_default,
    variant_dir,
)
from edge.model_contract import ARCHITECTURE_VERSIONS, CONTACT_FEATURES
from shared.vocab import Action, ContactType, SafetyState, labels_of

#: The variant every model written here has (its folder: ``DIR/NAME/test/``).
VARIANT = "test"


def write_model(
    directory: Path,
    name: str,
    inputs: dict[str, list[int]],
    labels: list[str],
    preprocessing: dict[str, Any],
    *,
    trained: bool = False,
    dtypes: dict[str, str] | None = None,
    architecture_version: int | None = None,
    nan_weights: bool = False,
) -> Manifest:
    classes = len(labels)
    dtypes = dtypes or {}
    nodes, means = [], []
    initializers = [
        numpy_helper.from_array(np.float32(1 / 255), "pixel_scale"),
        numpy_helper.from_array(np.float32(0.5), "pixel_offset"),
    ]
    for input_name in inputs:
        source = input_name
        if dtypes.get(input_name) == "uint8":
            nodes += [
                helper.make_node("Cast", [source], [f"{source}_f"], to=TensorProto.FLOAT),
                helper.make_node("Mul", [f"{source}_f", "pixel_scale"], [f"{source}_s"]),
                helper.make_node("Sub", [f"{source}_s", "pixel_offset"], [f"{source}_n"]),
            ]
            source = f"{source}_n"
        nodes.append(helper.make_node("Flatten", [source], [f"{input_name}_flat"], axis=1))
        nodes.append(
            helper.make_node("ReduceMean", [f"{input_name}_flat"], [f"{input_name}_mean"], axes=[1])
        )
        means.append(f"{input_name}_mean")
    total = means[0]
    for i, other in enumerate(means[1:]):
        nodes.append(helper.make_node("Add", [total, other], [f"sum{i}"]))
        total = f"sum{i}"
    weights = np.arange(classes, dtype=np.float32)[None, :] * 10
    if nan_weights:  # a broken export: every output is NaN
        weights[:] = np.nan
    initializers.append(numpy_helper.from_array(weights, "w"))
    nodes.append(helper.make_node("Mul", [total, "w"], ["logits"]))
    nodes.append(helper.make_node("Softmax", ["logits"], ["probs"], axis=1))
    graph = helper.make_graph(
        nodes,
        name,
        [
            helper.make_tensor_value_info(
                n,
                TensorProto.UINT8 if dtypes.get(n) == "uint8" else TensorProto.FLOAT,
                ["B", *shape],
            )
            for n, shape in inputs.items()
        ],
        [helper.make_tensor_value_info("probs", TensorProto.FLOAT, ["B", classes])],
        initializer=initializers,
    )
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)])
    model.ir_version = 8
    folder = variant_dir(directory, name, VARIANT)
    folder.mkdir(parents=True, exist_ok=True)
    onnx_path = folder / onnx_file()
    onnx.save(model, onnx_path)
    manifest = Manifest(
        name=name,
        variant=VARIANT,
        architecture_version=architecture_version or ARCHITECTURE_VERSIONS.get(name, 1),
        inputs=[
            TensorSpec(name=n, shape=["B", *s], dtype=dtypes.get(n, "float32"))  # type: ignore[arg-type]
            for n, s in inputs.items()
        ],
        outputs=[TensorSpec(name="probs", shape=["B", classes])],
        labels=labels,
        preprocessing=preprocessing,
        onnx_file=onnx_path.name,
        onnx_sha256=sha256_file(onnx_path),
        opset=17,
        training=TrainingInfo(data="test") if trained else None,
        created_at=datetime.now(UTC),
    )
    (folder / manifest_file()).write_text(manifest.model_dump_json(indent=2))
    set_default(directory, name, VARIANT)
    return manifest


def model_path(directory: Path, name: str, file: str = "model.json") -> Path:
    """``file`` of the default variant of ``name`` in a repository (written here or by
    ``hrc export``): ``DIR/NAME/VARIANT/model.json`` and its neighbours."""
    return Repository.open(directory).manifest_path(name).parent / file


def write_model_dir(
    directory: Path,
    *,
    frames: int = 15,
    skeleton_frames: int = 50,
    bodies: int = 2,
    window: int = 200,
    height: int = 64,
    width: int = 32,
    contact_mean: list[float] | None = None,
    fusion_labels: list[str] | None = None,
    architecture_versions: dict[str, int] | None = None,
    nan_models: tuple[str, ...] = (),
) -> Path:
    """A model repository as ``hrc export`` writes one (manifest keys, dtypes, versions;
    ``NAME/test/model.onnx`` + ``model.json``, ``repository.json``) with the tiny graphs of
    ``write_model``."""
    versions = architecture_versions or {}
    directory.mkdir(parents=True, exist_ok=True)
    write_model(
        directory,
        "fusion",
        {"rgb": [3, frames, height, width], "skeleton": [3, skeleton_frames, 25, bodies]},
        fusion_labels or labels_of(Action),
        {
            "rgb_frames": frames,
            "skeleton_frames": skeleton_frames,
            "persons": bodies,
            "height": height,
            "width": width,
            "channel_order": "rgb",
            "rgb_dtype": "uint8",
            "rgb_normalisation": "in_graph",
            "crop_alpha": 2.0,
            "skeleton_normalisation": "ntu_spine_mid_first_frame",
        },
        dtypes={"rgb": "uint8", "skeleton": "float32"},
        architecture_version=versions.get("fusion"),
        nan_weights="fusion" in nan_models,
    )
    write_model(
        directory,
        "safety",
        {"frames": [3, 3, 180, 320]},
        labels_of(SafetyState),
        {
            "layout": "NCTHW",
            "frames": 3,
            "height": 180,
            "width": 320,
            "channel_order": "rgb",
            "skeleton_overlay": True,
            "dtype": "uint8",
            "normalisation": "in_graph",
        },
        dtypes={"frames": "uint8"},
        architecture_version=versions.get("safety"),
    )
    write_model(
        directory,
        "contact",
        {"window": [window, 28]},
        labels_of(ContactType),
        {
            "layout": "NWF",
            "window": window,
            "sample_rate_hz": 200.0,
            "features": list(CONTACT_FEATURES),
            "normalisation": "per_feature_mean_std",
            "mean": contact_mean or [0.0] * 28,
            "std": [1.0] * 28,
        },
        trained=True,
        architecture_version=versions.get("contact"),
    )
    return directory


def mark_trained(directory: Path, names: tuple[str, ...] = ("fusion", "safety", "contact")) -> Path:
    """Write a training record into the named manifests of an exported or written directory,
    so that the edge (which refuses ``training: null`` unless ``--allow-untrained``) takes it
    as a trained set. The weights stay what they were: only for tests of that refusal."""
    for name in names:
        path = model_path(directory, name)
        manifest = Manifest.model_validate_json(path.read_text())
        if manifest.training is None:
            manifest = manifest.model_copy(update={"training": TrainingInfo(data="a test's")})
        path.write_text(manifest.model_dump_json(indent=2))
    return directory
