"""Calibration data: the synthetic generator and dataset files."""

from __future__ import annotations

import numpy as np
import onnx
import pytest
from onnx import TensorProto, helper

from edge.errors import ConfigError
from edge.train.quantize import _float_nodes, load_dataset, split_dataset, synthetic_inputs

SHAPES = {"rgb": (3, 4, 32, 16), "skeleton": (3, 12, 25, 2), "window": (200, 28)}


def test_synthetic_inputs_have_the_requested_shapes_and_are_float32():
    data = synthetic_inputs(SHAPES, 5, seed=0)
    assert set(data) == set(SHAPES)
    for name, shape in SHAPES.items():
        assert data[name].shape == (5, *shape)
        assert data[name].dtype == np.float32
        assert np.isfinite(data[name]).all()


def test_synthetic_inputs_repeat_for_a_seed_and_differ_between_seeds():
    a, b, c = (synthetic_inputs(SHAPES, 3, seed=s) for s in (7, 7, 8))
    assert all(np.array_equal(a[k], b[k]) for k in SHAPES)
    assert not any(np.array_equal(a[k], c[k]) for k in SHAPES)


def test_synthetic_skeletons_leave_the_second_body_empty_in_some_clips_as_the_feeder_pads():
    skeleton = synthetic_inputs({"skeleton": (3, 12, 25, 2)}, 40, seed=0)["skeleton"]
    second_empty = np.all(skeleton[..., 1] == 0, axis=(1, 2, 3))
    assert 0 < second_empty.sum() < 40
    assert not np.any(np.all(skeleton[..., 0] == 0, axis=(1, 2, 3)))


def test_synthetic_windows_are_smooth_time_series_not_white_noise():
    window = synthetic_inputs({"window": (200, 28)}, 8, seed=0)["window"]
    steps = np.abs(np.diff(window, axis=1)).mean()
    spread = np.abs(window - window.mean(axis=1, keepdims=True)).mean()
    assert steps < 0.5 * spread


def test_dataset_file_is_read_and_split_with_a_held_out_quarter(tmp_path):
    rng = np.random.default_rng(0)
    np.savez(tmp_path / "d.npz", window=rng.standard_normal((12, 200, 28)))
    data = load_dataset(tmp_path / "d.npz", {"window": (200, 28)})
    assert data["window"].dtype == np.float32
    calib, held = split_dataset(data)
    assert calib["window"].shape[0] == 9 and held["window"].shape[0] == 3
    np.testing.assert_array_equal(held["window"], data["window"][9:])


def test_dataset_with_wrong_sample_shape_is_refused_with_both_shapes(tmp_path):
    np.savez(tmp_path / "d.npz", window=np.zeros((4, 100, 28)))
    with pytest.raises(ConfigError, match=r"\(4, 100, 28\).*\(200, 28\)"):
        load_dataset(tmp_path / "d.npz", {"window": (200, 28)})


def test_dataset_with_unequal_sample_counts_per_input_is_refused(tmp_path):
    np.savez(
        tmp_path / "d.npz", rgb=np.zeros((3, 3, 4, 32, 16)), skeleton=np.zeros((2, 3, 12, 25, 2))
    )
    with pytest.raises(ConfigError, match="same number"):
        load_dataset(tmp_path / "d.npz", {"rgb": SHAPES["rgb"], "skeleton": SHAPES["skeleton"]})


def test_unreadable_dataset_is_a_config_error(tmp_path):
    (tmp_path / "d.npz").write_text("not a zip")
    with pytest.raises(ConfigError, match="cannot read calibration dataset"):
        load_dataset(tmp_path / "d.npz", {"window": (200, 28)})


def test_min_conv_channels_zero_quantises_the_stem_too(tmp_path):
    w = onnx.numpy_helper.from_array(np.zeros((8, 3, 7, 7), np.float32), "w")
    graph = helper.make_graph(
        [helper.make_node("Conv", ["x", "w"], ["y"], name="stem")],
        "g",
        [helper.make_tensor_value_info("x", TensorProto.FLOAT, [1, 3, 16, 16])],
        [helper.make_tensor_value_info("y", TensorProto.FLOAT, None)],
        [w],
    )
    path = tmp_path / "g.onnx"
    onnx.save(helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)]), path)
    assert _float_nodes(path) == ["stem"]  # the default keeps 3-channel convs float
    assert _float_nodes(path, min_conv_channels=0) == []
