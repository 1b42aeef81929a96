"""Loading a model directory: manifest checks, the input guard, error translation."""

from __future__ import annotations

import json

import numpy as np
import pytest

from edge.errors import ConfigError, ManifestError, ModelError
from edge.inference.models import ModelSet
from tests.edge.support.onnx_models import write_model_dir

SETTINGS = {"frames": 15, "skeleton_frames": 50, "max_bodies": 2, "contact_window": 200}


def test_a_matching_model_directory_loads_and_says_which_models_are_untrained(tmp_path):
    models = ModelSet.load(write_model_dir(tmp_path), **SETTINGS)
    assert models.fusion_size == (64, 32)
    assert models.untrained == ["fusion", "safety"]
    probs = models.contact.run(window=np.ones((4, 200, 28), np.float32))
    assert probs.shape == (4, 5)
    assert np.allclose(probs.sum(axis=1), 1.0)
    assert (probs.argmax(axis=1) == 4).all()  # positive mean -> last class (test graph)


def test_a_model_fed_with_other_frame_counts_is_refused(tmp_path):
    write_model_dir(tmp_path, frames=16)
    with pytest.raises(ManifestError, match=r"input 'rgb' has shape .*expected \['B', \*\[3, 15"):
        ModelSet.load(tmp_path, **SETTINGS)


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


def test_another_contact_window_is_refused(tmp_path):
    write_model_dir(tmp_path, window=100)
    with pytest.raises(ManifestError, match="contact"):
        ModelSet.load(tmp_path, **SETTINGS)


def test_a_changed_onnx_file_is_refused_by_its_checksum(tmp_path):
    write_model_dir(tmp_path)
    with (tmp_path / "safety.onnx").open("ab") as fh:
        fh.write(b"\0")
    with pytest.raises(ManifestError, match="sha256"):
        ModelSet.load(tmp_path, **SETTINGS)


def test_a_preprocessing_value_the_edge_relies_on_is_checked(tmp_path):
    write_model_dir(tmp_path)
    manifest = json.loads((tmp_path / "safety.json").read_text())
    manifest["preprocessing"]["channel_order"] = "bgr"
    (tmp_path / "safety.json").write_text(json.dumps(manifest))
    with pytest.raises(ManifestError, match="channel_order"):
        ModelSet.load(tmp_path, **SETTINGS)


def test_a_missing_model_or_directory_is_a_config_error(tmp_path):
    with pytest.raises(ConfigError, match="does not exist"):
        ModelSet.load(tmp_path / "nope", **SETTINGS)
    write_model_dir(tmp_path)
    (tmp_path / "contact.json").unlink()
    with pytest.raises(ConfigError, match=r"no contact\.json"):
        ModelSet.load(tmp_path, **SETTINGS)


def test_the_input_guard_says_what_it_got_and_what_it_expected(tmp_path):
    models = ModelSet.load(write_model_dir(tmp_path), **SETTINGS)
    with pytest.raises(ModelError, match=r"got shape \[1, 100, 28\], expected \['B', 200, 28\]"):
        models.contact.run(window=np.zeros((1, 100, 28), np.float32))
    with pytest.raises(ModelError, match="got dtype float64, expected float32"):
        models.contact.run(window=np.zeros((1, 200, 28)))
    with pytest.raises(ModelError, match="input 'skeleton' missing"):
        models.fusion.run(rgb=np.zeros((1, 3, 15, 64, 32), np.float32))
    with pytest.raises(ModelError, match="got batch 2"):
        models.fusion.run(
            rgb=np.zeros((1, 3, 15, 64, 32), np.float32),
            skeleton=np.zeros((2, 3, 50, 25, 2), np.float32),
        )


def test_a_corrupt_onnx_file_is_a_model_error_with_the_cause_kept(tmp_path):
    from edge.inference.manifest import sha256_file

    write_model_dir(tmp_path)
    (tmp_path / "contact.onnx").write_bytes(b"not an onnx file")
    manifest = json.loads((tmp_path / "contact.json").read_text())
    manifest["onnx_sha256"] = sha256_file(tmp_path / "contact.onnx")
    (tmp_path / "contact.json").write_text(json.dumps(manifest))
    with pytest.raises(ModelError, match="cannot load") as info:
        ModelSet.load(tmp_path, **SETTINGS)
    assert info.value.__cause__ is not None
