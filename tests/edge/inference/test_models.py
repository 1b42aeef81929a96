"""Loading a model directory: manifest checks, the input guard, error translation."""

from __future__ import annotations

import json

import numpy as np
import pytest

from edge.errors import ConfigError, ManifestError
from edge.inference.models import ModelSet
from tests.edge.support.onnx_models import model_path, write_model_dir

SETTINGS = {"frames": 15, "skeleton_frames": 50, "max_bodies": 2, "contact_window": 200}


def _edit(path, change) -> None:
    manifest = json.loads(path.read_text())
    change(manifest)
    path.write_text(json.dumps(manifest))


def test_a_matching_model_directory_loads_and_says_which_models_are_untrained(tmp_path):
    models = ModelSet.load(write_model_dir(tmp_path), **SETTINGS)
    assert (models.shapes.fusion.height, models.shapes.fusion.width) == (64, 32)
    assert models.untrained == ["fusion", "safety"]
    probs = models.contact.run(window=np.ones((4, 200, 28), np.float32))
    assert probs.shape == (4, 5)
    assert np.allclose(probs.sum(axis=1), 1.0)
    assert (probs.argmax(axis=1) == 4).all()  # positive mean -> last class (test graph)


def test_every_model_shaped_parameter_comes_from_the_manifests(tmp_path):
    write_model_dir(tmp_path, frames=4, skeleton_frames=12, bodies=1, window=100, height=48)
    shapes = ModelSet.load(tmp_path).shapes
    assert (shapes.fusion.frames, shapes.fusion.skeleton_frames, shapes.fusion.persons) == (
        4,
        12,
        1,
    )
    assert (shapes.fusion.height, shapes.fusion.width) == (48, 32)
    assert (shapes.safety.frames, shapes.safety.height, shapes.safety.width) == (3, 180, 320)
    assert shapes.contact.window == 100


def test_an_override_that_agrees_with_the_manifest_is_accepted(tmp_path):
    write_model_dir(tmp_path, frames=4, skeleton_frames=12)
    assert ModelSet.load(tmp_path, frames=4, skeleton_frames=12).shapes.fusion.frames == 4


def test_overrides_that_disagree_are_refused_in_one_line_naming_both(tmp_path):
    write_model_dir(tmp_path, frames=4, skeleton_frames=12, window=100)
    with pytest.raises(ConfigError) as info:
        ModelSet.load(tmp_path, frames=15, skeleton_frames=12, contact_window=200)
    text = str(info.value)
    assert "\n" not in text
    assert "frames 15 (--frames or HRC_FRAMES) disagrees with the fusion model (test): its " in text
    assert "manifest says rgb_frames 4" in text
    assert "contact_window 200" in text and "manifest says window 100" in text
    assert "skeleton_frames 12" not in text  # it agrees


def test_a_manifest_whose_input_shape_contradicts_its_preprocessing_is_refused(tmp_path):
    write_model_dir(tmp_path, frames=16)
    _edit(model_path(tmp_path, "fusion"), lambda m: m["preprocessing"].update(rgb_frames=15))
    with pytest.raises(ManifestError, match=r"input 'rgb' has shape .*expected \['B', \*\[3, 15"):
        ModelSet.load(tmp_path)


def test_float_image_inputs_are_refused_the_edge_feeds_uint8(tmp_path):
    write_model_dir(tmp_path)
    _edit(model_path(tmp_path, "safety"), lambda m: m["inputs"][0].update(dtype="float32"))
    with pytest.raises(ManifestError, match="input 'frames' is float32, expected uint8"):
        ModelSet.load(tmp_path)


def test_normalisation_outside_the_graph_is_refused(tmp_path):
    write_model_dir(tmp_path)
    _edit(
        model_path(tmp_path, "fusion"),
        lambda m: m["preprocessing"].update(rgb_normalisation="feeder"),
    )
    with pytest.raises(ManifestError, match="rgb_normalisation"):
        ModelSet.load(tmp_path)


def test_a_model_of_another_architecture_version_is_refused(tmp_path):
    write_model_dir(tmp_path, architecture_versions={"safety": 1})
    with pytest.raises(ManifestError) as info:
        ModelSet.load(tmp_path)
    assert "safety/test: architecture version is 1, this code feeds version 2" in str(info.value)


def test_a_manifest_of_another_manifest_version_is_refused_before_its_fields(tmp_path):
    write_model_dir(tmp_path)
    _edit(model_path(tmp_path, "contact"), lambda m: m.update(manifest_version=1, version="1"))
    with pytest.raises(ManifestError, match="manifest version 1, this edge reads version 2"):
        ModelSet.load(tmp_path)


def test_labels_in_another_order_are_refused(tmp_path):
    write_model_dir(
        tmp_path,
        fusion_labels=[
            "bracket_fixing",
            "part_picking",
            "robot_guiding",
            "robot_leaving",
            "station_changing",
        ],
    )
    with pytest.raises(ManifestError, match="labels are"):
        ModelSet.load(tmp_path, **SETTINGS)


def test_a_changed_onnx_file_is_refused_by_its_checksum(tmp_path):
    write_model_dir(tmp_path)
    with model_path(tmp_path, "safety", "model.onnx").open("ab") as fh:
        fh.write(b"\0")
    with pytest.raises(ManifestError, match="sha256"):
        ModelSet.load(tmp_path, **SETTINGS)


def test_a_preprocessing_value_the_edge_relies_on_is_checked(tmp_path):
    write_model_dir(tmp_path)
    _edit(model_path(tmp_path, "safety"), lambda m: m["preprocessing"].update(channel_order="bgr"))
    with pytest.raises(ManifestError, match="channel_order"):
        ModelSet.load(tmp_path, **SETTINGS)


def test_a_missing_model_or_directory_is_a_config_error(tmp_path):
    with pytest.raises(ConfigError, match="does not exist"):
        ModelSet.load(tmp_path / "nope", **SETTINGS)
    write_model_dir(tmp_path)
    model_path(tmp_path, "contact").unlink()
    with pytest.raises(ConfigError, match=r"has no contact/test/model\.json"):
        ModelSet.load(tmp_path, **SETTINGS)


def test_a_directory_with_untrained_models_is_refused_when_trained_ones_are_required(tmp_path):
    directory = write_model_dir(tmp_path)
    with pytest.raises(ConfigError, match=r"fusion, safety untrained .* --allow-untrained"):
        ModelSet.load(directory, require_trained=True, **SETTINGS)
    for name in ("fusion", "safety"):
        _edit(
            model_path(directory, name),
            lambda m: m.update(training={"data": "a test's record", "epochs": 1}),
        )
    assert ModelSet.load(directory, require_trained=True, **SETTINGS).untrained == []
