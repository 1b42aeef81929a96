"""ONNX export: model-directory layout, manifests, dynamic batch, parity with torch, int8."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import onnx
import onnxruntime as ort
import pytest
import torch

from edge.errors import ConfigError, ManifestError
from edge.inference.manifest import load_manifest
from edge.inference.models import ModelSet
from edge.inference.repository import Repository, manifest_file
from edge.model_contract import ARCHITECTURE_VERSIONS
from edge.nets.checkpoint import save_checkpoint
from edge.nets.registry import MODELS as MODEL_ENTRIES
from edge.nets.registry import net_spec
from edge.train.export import export_model, op_counts
from shared.vocab import Action, ContactType, SafetyState
from tests.edge.support.onnx_models import model_path

REPO = Path(__file__).resolve().parents[3]
VOCAB = {"fusion": Action, "safety": SafetyState, "contact": ContactType}
MODELS = sorted(VOCAB)
SLOW = ("fusion", "full")


def _session(path: Path) -> ort.InferenceSession:
    options = ort.SessionOptions()
    options.intra_op_num_threads = 2
    return ort.InferenceSession(str(path), options, providers=["CPUExecutionProvider"])


def _random_inputs(name: str, variant: str, batch: int, seed: int) -> dict[str, np.ndarray]:
    """Random inputs of the network's shapes and dtypes: uint8 pixels, float32 otherwise."""
    spec = net_spec(name, variant)
    rng = np.random.default_rng(seed)
    out = {}
    for k, v in spec.example_inputs(batch=1).items():
        shape = (batch, *v.shape[1:])
        if v.dtype == torch.uint8:
            out[k] = rng.integers(0, 256, shape, dtype=np.uint8)
        else:
            out[k] = rng.standard_normal(shape).astype(np.float32)
    return out


def test_the_repository_holds_each_variant_in_its_folder_and_names_the_defaults(tiny_exports):
    out, _ = tiny_exports
    files = {"model.onnx", "model.json", "model.int8.onnx", "model.int8.json"}
    want = {f"{n}/tiny/{f}" for n in MODELS for f in files} | {"repository.json"}
    assert {p.relative_to(out).as_posix() for p in out.rglob("*") if p.is_file()} == want
    assert json.loads((out / "repository.json").read_text()) == {
        "format": 1,
        "default": dict.fromkeys(("fusion", "safety", "contact"), "tiny"),
    }


@pytest.mark.parametrize("name", MODELS)
def test_manifest_loads_with_its_sha256_and_states_the_export(tiny_exports, name):
    out, _ = tiny_exports
    manifest = load_manifest(model_path(out, name))
    assert (manifest.name, manifest.variant, manifest.precision) == (name, "tiny", "fp32")
    assert manifest.onnx_file == "model.onnx"
    assert manifest.opset >= 17
    assert manifest.training is None and not manifest.trained
    assert manifest.labels == [m.value for m in VOCAB[name]]
    graph = onnx.load(str(model_path(out, name, manifest.onnx_file))).graph
    assert [i.name for i in graph.input] == [s.name for s in manifest.inputs]
    assert [o.name for o in graph.output] == [s.name for s in manifest.outputs]
    for value, spec in zip(graph.input, manifest.inputs, strict=True):
        dims = value.type.tensor_type.shape.dim
        assert dims[0].dim_param  # a named, dynamic batch axis
        assert spec.shape[0] == "B"
        assert [d.dim_value for d in dims[1:]] == spec.shape[1:]
    assert all(s.shape == ["B", len(VOCAB[name])] for s in manifest.outputs)


def test_a_changed_onnx_file_is_refused_by_its_manifest(tiny_exports, tmp_path):
    out, _ = tiny_exports
    shutil.copy(model_path(out, "contact"), tmp_path / "model.json")
    data = model_path(out, "contact", "model.onnx").read_bytes()
    (tmp_path / "model.onnx").write_bytes(data[:-1] + bytes([data[-1] ^ 1]))
    with pytest.raises(ManifestError, match="sha256"):
        load_manifest(tmp_path / "model.json")


def test_manifests_match_what_the_edge_feeds_safety_and_contact(tiny_exports):
    out, _ = tiny_exports
    load_manifest(model_path(out, "safety")).check_matches(
        name="safety",
        labels=[s.value for s in SafetyState],
        inputs={"frames": [3, 3, 180, 320]},
        dtypes={"frames": "uint8"},
        architecture_version=2,
        preprocessing={"layout": "NCTHW", "frames": 3, "height": 180, "width": 320},
    )
    load_manifest(model_path(out, "contact")).check_matches(
        name="contact",
        labels=[c.value for c in ContactType],
        inputs={"window": [200, 28]},
        dtypes={"window": "float32"},
        architecture_version=1,
        preprocessing={"layout": "NWF", "window": 200, "sample_rate_hz": 200.0},
    )


def test_every_exported_directory_loads_on_the_edge_without_settings(tiny_exports):
    out, _ = tiny_exports
    for precision in ("fp32", "int8"):
        shapes = ModelSet.load(out, precision=precision).shapes
        assert (shapes.fusion.frames, shapes.fusion.skeleton_frames) == (4, 12)


@pytest.mark.parametrize("name", MODELS)
@pytest.mark.parametrize("precision", ["fp32", "int8"])
def test_onnx_runs_at_batch_1_and_3_and_each_row_depends_only_on_its_sample(
    tiny_exports, name, precision
):
    out, _ = tiny_exports
    manifest = load_manifest(model_path(out, name, manifest_file(precision)))
    session = _session(model_path(out, name, manifest.onnx_file))
    batch = _random_inputs(name, "tiny", 3, seed=5)
    together = session.run(None, batch)
    for i in range(3):
        alone = session.run(None, {k: v[i : i + 1] for k, v in batch.items()})
        for got, want in zip(alone, together, strict=True):
            assert got.shape == (1, len(VOCAB[name]))
            np.testing.assert_allclose(got[0], want[i], rtol=1e-4, atol=1e-5)


@pytest.mark.parametrize("name", MODELS)
def test_exported_graphs_use_no_einsum(tiny_exports, name):
    out, _ = tiny_exports
    for file in ("model.onnx", "model.int8.onnx"):
        assert "Einsum" not in op_counts(model_path(out, name, file))


@pytest.mark.parametrize("name", MODELS)
def test_int8_export_is_qdq_and_reports_its_agreement_with_fp32(tiny_exports, name):
    out, results = tiny_exports
    manifest = load_manifest(model_path(out, name, "model.int8.json"))
    assert manifest == results[name].int8
    assert manifest.precision == "int8" and manifest.onnx_file == "model.int8.onnx"
    ops = op_counts(model_path(out, name, manifest.onnx_file))
    assert ops["QuantizeLinear"] > 0 and ops["DequantizeLinear"] > 0
    report = manifest.quantization
    assert report["format"] == "QDQ" and report["per_channel"] is True
    assert report["fp32_onnx_sha256"] == load_manifest(model_path(out, name)).onnx_sha256
    assert report["held_out"]["samples"] == 32
    assert 0.0 <= report["top1_agreement"] <= 1.0
    assert 0.0 <= report["max_prob_abs_diff"] <= 1.0
    # Seeded synthetic calibration and held-out sets: the tiny nets agree reproducibly.
    assert report["top1_agreement"] >= 0.75


def _randomised_state(name: str, variant: str, seed: int) -> tuple[torch.nn.Module, dict]:
    """A network with random weights and non-trivial batch-norm statistics (and the
    checkpoint helper's ``spec`` to save it with)."""
    spec = net_spec(name, variant)
    torch.manual_seed(seed)
    model = spec.build()
    state = model.state_dict()
    for key, value in state.items():
        if key.endswith("running_mean"):
            state[key] = torch.randn_like(value) * 0.1
        elif key.endswith("running_var"):
            state[key] = torch.rand_like(value) + 0.5
    model.load_state_dict(state)
    return model.eval(), state


#: Every variant of every model; the full fusion net (seconds per clip in torch) is slow.
PARITY = [
    pytest.param(name, variant, marks=[pytest.mark.slow] if (name, variant) == SLOW else [])
    for name in MODELS
    for variant in sorted(MODEL_ENTRIES[name].load().VARIANTS)
]


@pytest.mark.parametrize(("name", "variant"), PARITY)
def test_onnxruntime_matches_torch_within_1e4_relative_error(tmp_path, name, variant):
    model, _ = _randomised_state(name, variant, seed=11)
    weights = save_checkpoint(tmp_path / "weights.pt", model, net_spec(name, variant))
    result = export_model(name, variant, tmp_path, weights=weights)
    session = _session(result.fp32_path.parent / result.fp32.onnx_file)
    spec = net_spec(name, variant)
    # The full fusion net takes seconds per clip in torch: one batch size is enough there.
    for batch in (1,) if (name, variant) == SLOW else (1, 3):
        inputs = _random_inputs(name, variant, batch, seed=batch)
        got = session.run(list(spec.output_names), inputs)
        with torch.inference_mode():
            want = model(*(torch.from_numpy(inputs[k]) for k in spec.input_names))
        want = want if isinstance(want, tuple) else (want,)
        for g, w in zip(got, want, strict=True):
            w = w.numpy()
            assert g.shape == w.shape == (batch, 5)
            assert np.abs(g - w).max() <= 1e-4 * np.abs(w).max()


def test_training_info_saved_with_the_weights_lands_in_the_manifest(tmp_path):
    model, _ = _randomised_state("contact", "tiny", seed=3)
    training = {"data": "unit-test windows", "metrics": {"accuracy": 0.91}, "epochs": 4}
    save_checkpoint(tmp_path / "w.pt", model, net_spec("contact", "tiny"), training)
    result = export_model("contact", "tiny", tmp_path, weights=tmp_path / "w.pt")
    manifest = load_manifest(result.fp32_path)
    assert manifest.trained
    assert manifest.training.model_dump(exclude_none=True) == training


def test_weights_of_another_variant_are_refused(tmp_path):
    model, _ = _randomised_state("contact", "tiny", seed=3)
    save_checkpoint(tmp_path / "w.pt", model, net_spec("contact", "tiny"))
    with pytest.raises(ConfigError, match=r"holds contact/tiny .* builds contact/full"):
        export_model("contact", "full", tmp_path, weights=tmp_path / "w.pt")


def test_a_bare_state_dict_is_refused_its_architecture_is_unknown(tmp_path):
    _, state = _randomised_state("contact", "tiny", seed=3)
    torch.save(state, tmp_path / "w.pt")
    with pytest.raises(ConfigError, match="not a checkpoint with an architecture header"):
        export_model("contact", "tiny", tmp_path, weights=tmp_path / "w.pt")


def test_the_manifest_records_the_architecture_version_and_input_dtypes(tiny_exports):
    out, _ = tiny_exports
    for name in MODELS:
        manifest = load_manifest(model_path(out, name))
        assert manifest.architecture_version == ARCHITECTURE_VERSIONS[name]
        want = {"rgb": "uint8", "skeleton": "float32", "frames": "uint8", "window": "float32"}
        assert {s.name: s.dtype for s in manifest.inputs} == {
            s.name: want[s.name] for s in manifest.inputs
        }


def test_calibration_dataset_is_used_and_its_last_quarter_held_out(tmp_path):
    rng = np.random.default_rng(0)
    np.savez(tmp_path / "calib.npz", window=rng.standard_normal((8, 200, 28)).astype(np.float32))
    result = export_model(
        "contact", "tiny", tmp_path, int8=True, calibration=tmp_path / "calib.npz"
    )
    report = result.int8.quantization
    assert report["calibration"] == {"source": str(tmp_path / "calib.npz"), "samples": 6}
    assert report["held_out"]["samples"] == 2


def test_calibration_dataset_without_the_model_s_inputs_is_refused(tmp_path):
    np.savez(tmp_path / "calib.npz", frames=np.zeros((4, 200, 28), dtype=np.float32))
    with pytest.raises(ConfigError, match=r"arrays are \['frames'\].*\['window'\]"):
        export_model("contact", "tiny", tmp_path, int8=True, calibration=tmp_path / "calib.npz")


def test_hrc_export_cli_writes_a_model_directory_and_prints_the_agreement(tmp_path):
    out = str(tmp_path / "m")
    args = ["export", "--model", "contact", "--variant", "tiny", "--out", out, "--int8"]
    proc = subprocess.run(
        [sys.executable, "-m", "hrc", *args, "--calibration-samples", "8"],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr
    assert "top-1 agreement" in proc.stdout
    manifest = load_manifest(tmp_path / "m/contact/tiny/model.int8.json")
    assert manifest.quantization["calibration"]["samples"] == 8
    assert json.loads((tmp_path / "m/contact/tiny/model.json").read_text())["variant"] == "tiny"
    assert json.loads((tmp_path / "m/repository.json").read_text())["default"] == {
        "contact": "tiny"
    }


def test_hrc_export_cli_reports_an_unknown_variant_in_one_line_and_fails(tmp_path):
    args = ["export", "--model", "safety", "--variant", "huge", "--out", str(tmp_path)]
    proc = subprocess.run(
        [sys.executable, "-m", "hrc", *args],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 1
    assert "ConfigError: model 'safety' has no variant 'huge'" in proc.stderr
    assert not any(tmp_path.iterdir())


def test_fp32_export_removes_an_older_int8_pair_quantised_from_another_file(tmp_path):
    export_model("contact", "tiny", tmp_path, int8=True, calibration_samples=4, held_out_samples=4)
    assert model_path(tmp_path, "contact", "model.int8.json").is_file()
    export_model("contact", "tiny", tmp_path)
    assert sorted(p.name for p in (tmp_path / "contact/tiny").iterdir()) == [
        "model.json",
        "model.onnx",
    ]


def test_an_export_becomes_the_default_only_when_the_model_has_none_or_when_asked(tmp_path):
    export_model("contact", "tiny", tmp_path)
    export_model("contact", "full", tmp_path)
    assert Repository.open(tmp_path).defaults == {"contact": "tiny"}
    export_model("contact", "full", tmp_path, default=True)
    assert Repository.open(tmp_path).defaults == {"contact": "full"}


def test_an_export_into_the_old_flat_layout_is_refused_with_the_conversion(tmp_path):
    (tmp_path / "contact.json").write_text("{}")
    with pytest.raises(ConfigError, match=f"hrc models convert {tmp_path}"):
        export_model("contact", "tiny", tmp_path)


def test_export_refuses_min_conv_channels_without_int8(tmp_path):
    import argparse

    from edge.errors import ConfigError
    from hrc.commands import export

    parser = argparse.ArgumentParser()
    export.register(parser.add_subparsers())
    args = parser.parse_args(
        ["export", "--model", "fusion", "--out", str(tmp_path), "--int8-min-conv-channels", "0"]
    )
    with pytest.raises(ConfigError, match="only used with --int8"):
        args.func(args)
