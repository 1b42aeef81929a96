"""The two inference backends: same results, same refusals, same errors.

onnxruntime is the reference: the OpenVINO backend must give the same probabilities on the
same exported networks (``export_all``, random weights) within a tolerance per precision:

- fp32 hint: ``FP32_ATOL`` 1e-5. Measured at most 4.5e-8 (tiny and edge variants, batches
  1-3); the headroom is for other CPUs' kernels.
- bf16 hint: ``BF16_ATOL`` 2e-3. bf16 keeps 8 bits of mantissa (relative steps of 2^-8 per
  operation); measured at most 2.0e-4 on probabilities (8 seeds x 3 samples). Untrained
  networks give near-uniform probabilities (the top class about 0.21 of 5), so a looser
  bound like 2e-2 would be 10% of every value and could hide a wrong layer. The argmax must
  agree wherever onnxruntime's top two are more than ``2 * atol`` apart; closer, a flip is
  within the tolerance.
- int8 (the same QDQ graph on both): ``INT8_ATOL`` 2e-3; measured 2.1e-4 (different int8
  kernels and rounding).
"""

from __future__ import annotations

import json
import re
import sys
import time
import urllib.request
from pathlib import Path

import numpy as np
import onnx
import pytest
from onnx import TensorProto, helper, numpy_helper
from pydantic import ValidationError

from edge.errors import ConfigError, ManifestError, ModelError
from edge.inference.manifest import load_manifest, sha256_file
from edge.inference.models import MODEL_NAMES, ModelSet, OnnxModel
from edge.model_contract import ARCHITECTURE_VERSIONS
from edge.settings import EdgeSettings
from shared.errors import MissingExtraError
from shared.wire import JointSamples, encode_frame, encode_joints
from tests.edge.support.cloud_stub import CloudStub
from tests.edge.support.frames import frame
from tests.edge.support.helpers import wait_until
from tests.edge.support.onnx_models import model_path, write_model, write_model_dir
from tests.edge.support.runtime import Edge, frames_key

FP32_ATOL = 1e-5
BF16_ATOL = 2e-3
INT8_ATOL = 2e-3
SETTINGS = {"frames": 15, "skeleton_frames": 50, "max_bodies": 2, "contact_window": 200}
BACKENDS = ["onnxruntime", "openvino"]


def cpu_has_bf16() -> bool:
    import openvino

    return "BF16" in openvino.Core().get_property("CPU", "OPTIMIZATION_CAPABILITIES")


@pytest.fixture(params=BACKENDS)
def backend(request) -> str:
    if request.param == "openvino":
        request.getfixturevalue("openvino_installed")
    return request.param


def load(directory: Path, **kwargs) -> ModelSet:
    """A ``ModelSet`` shaped by the exported manifests (no settings needed)."""
    return ModelSet.load(directory, **kwargs)


def random_inputs(model: OnnxModel, batch: int, seed: int) -> dict[str, np.ndarray]:
    """Random inputs of the manifest's shapes and dtypes (uint8 pixels, float32 otherwise)."""
    rng = np.random.default_rng(seed)
    out = {}
    for spec in model.manifest.inputs:
        shape = [batch, *spec.shape[1:]]
        if spec.dtype == "uint8":
            out[spec.name] = rng.integers(0, 256, shape, dtype=np.uint8)
        else:
            out[spec.name] = rng.normal(0.0, 1.0, shape).astype(np.float32)
    return out


def assert_same_probs(reference: ModelSet, other: ModelSet, atol: float) -> None:
    for name in MODEL_NAMES:
        ref, got = getattr(reference, name), getattr(other, name)
        # batch 1 again after 3: a size seen before still runs on the dynamic batch axis
        for batch in (1, 3, 2, 1):
            inputs = random_inputs(ref, batch, seed=batch)
            a, b = ref.run(**inputs), got.run(**inputs)
            assert b.shape == a.shape == (batch, len(ref.labels))
            np.testing.assert_allclose(b, a, rtol=0, atol=atol, err_msg=f"{name} batch {batch}")
            top = np.sort(a, axis=1)
            clear = top[:, -1] - top[:, -2] > 2 * atol
            assert (a.argmax(axis=1) == b.argmax(axis=1))[clear].all(), name


# --- parity on exported networks ---------------------------------------------------------------
@pytest.mark.parametrize("variant", ["tiny", "edge"])
def test_openvino_fp32_gives_onnxruntimes_probabilities(
    variant, exported_models, openvino_installed
):
    directory = exported_models[variant]
    reference = load(directory)
    models = load(directory, backend="openvino", ov_hint="fp32")
    assert models.describe() == {
        name: f"{variant} arch v{ARCHITECTURE_VERSIONS[name]} fp32 on openvino fp32 UNTRAINED"
        for name in MODEL_NAMES
    }
    assert_same_probs(reference, models, FP32_ATOL)
    # a sample's result does not depend on the others in its batch
    inputs = random_inputs(models.fusion, 3, seed=7)
    together = models.fusion.run(**inputs)
    alone = models.fusion.run(**{k: v[1:2] for k, v in inputs.items()})
    np.testing.assert_allclose(alone[0], together[1], rtol=0, atol=FP32_ATOL)


@pytest.mark.parametrize("variant", ["tiny", "edge"])
def test_openvino_bf16_stays_within_the_bf16_tolerance_or_is_refused_without_bf16(
    variant, exported_models, openvino_installed
):
    directory = exported_models[variant]
    if not cpu_has_bf16():
        with pytest.raises(ConfigError, match="no bf16 support"):
            load(directory, backend="openvino", ov_hint="bf16")
        return
    models = load(directory, backend="openvino", ov_hint="bf16")
    assert models.fusion.backend == "openvino bf16"
    assert_same_probs(load(directory), models, BF16_ATOL)


def test_openvino_runs_the_int8_models(exported_models, openvino_installed):
    directory = exported_models["tiny"]
    reference = load(directory, precision="int8")
    models = load(directory, precision="int8", backend="openvino")
    assert models.describe() == {
        name: f"tiny arch v{ARCHITECTURE_VERSIONS[name]} int8 on openvino fp32 UNTRAINED"
        for name in MODEL_NAMES
    }
    assert_same_probs(reference, models, INT8_ATOL)


def test_bf16_is_refused_on_a_cpu_without_bf16(tmp_path, openvino_installed, monkeypatch):
    import edge.inference.openvino as ov_backend

    # simulates the hardware: OpenVINO's report of a CPU without bf16 (AVX2 only)
    monkeypatch.setattr(ov_backend, "cpu_capabilities", lambda core: ["FP32", "INT8", "BIN"])
    with pytest.raises(ConfigError, match=r"no bf16 support .*use the fp32 hint"):
        ModelSet.load(write_model_dir(tmp_path), **SETTINGS, backend="openvino", ov_hint="bf16")


# --- the same refusals and errors on both backends -------------------------------------------
def test_the_input_guard_is_the_same_on_both_backends(tmp_path, backend):
    models = ModelSet.load(write_model_dir(tmp_path), **SETTINGS, backend=backend)
    assert models.contact.session.backend == backend
    probs = models.contact.run(window=np.ones((3, 200, 28), np.float32))
    assert (probs.argmax(axis=1) == 4).all()  # positive mean -> last class (test graph)
    with pytest.raises(ModelError, match=r"got shape \[1, 100, 28\], expected \['B', 200, 28\]"):
        models.contact.run(window=np.zeros((1, 100, 28), np.float32))
    with pytest.raises(ModelError, match="got dtype float64, expected float32"):
        models.contact.run(window=np.zeros((1, 200, 28)))
    with pytest.raises(ModelError, match="input 'skeleton' missing"):
        models.fusion.run(rgb=np.zeros((1, 3, 15, 64, 32), np.uint8))
    with pytest.raises(ModelError, match="input 'rgb': got dtype float32, expected uint8"):
        models.fusion.run(
            rgb=np.zeros((1, 3, 15, 64, 32), np.float32),
            skeleton=np.zeros((1, 3, 50, 25, 2), np.float32),
        )
    with pytest.raises(ModelError, match="got batch 2"):
        models.fusion.run(
            rgb=np.zeros((1, 3, 15, 64, 32), np.uint8),
            skeleton=np.zeros((2, 3, 50, 25, 2), np.float32),
        )
    with pytest.raises(ModelError, match="got an empty batch"):
        models.contact.run(window=np.zeros((0, 200, 28), np.float32))


def test_a_mismatching_manifest_is_refused_on_both_backends(tmp_path, backend):
    write_model_dir(tmp_path, architecture_versions={"contact": 9})
    with pytest.raises(ManifestError, match="contact/test: architecture version is 9"):
        ModelSet.load(tmp_path, **SETTINGS, backend=backend)
    write_model_dir(tmp_path, window=100)
    with pytest.raises(ConfigError, match="contact_window 200"):
        ModelSet.load(tmp_path, **SETTINGS, backend=backend)


def test_a_graph_whose_input_names_differ_from_its_manifest_is_refused(tmp_path, backend):
    write_model_dir(tmp_path)
    write_model(tmp_path, "contact", {"x": [200, 28]}, ["a", "b", "c", "d", "e"], {})
    manifest = json.loads(model_path(tmp_path, "contact").read_text())
    good = json.loads(
        load_manifest(model_path(write_model_dir(tmp_path / "good"), "contact")).model_dump_json()
    )
    good["onnx_sha256"] = manifest["onnx_sha256"]  # the manifest is right, the graph is not
    model_path(tmp_path, "contact").write_text(json.dumps(good))
    with pytest.raises(ManifestError, match=r"the ONNX graph has inputs \['x'\]"):
        ModelSet.load(tmp_path, **SETTINGS, backend=backend)


def test_a_corrupt_onnx_file_is_a_model_error_with_the_cause_kept(tmp_path, backend):
    write_model_dir(tmp_path)
    model_path(tmp_path, "contact", "model.onnx").write_bytes(b"not an onnx file")
    manifest = json.loads(model_path(tmp_path, "contact").read_text())
    manifest["onnx_sha256"] = sha256_file(model_path(tmp_path, "contact", "model.onnx"))
    model_path(tmp_path, "contact").write_text(json.dumps(manifest))
    with pytest.raises(ModelError, match=f"contact: {backend} cannot load") as info:
        ModelSet.load(tmp_path, **SETTINGS, backend=backend)
    assert info.value.__cause__ is not None


def _batch_of_two_only(directory: Path) -> Path:
    """A graph that fails at run time for a batch of 3: it adds a [2, 5] constant, which
    broadcasts against batches of 1 and 2 only."""
    shape = numpy_helper.from_array(np.zeros((2, 5), np.float32), "two_rows")
    graph = helper.make_graph(
        [
            helper.make_node("ReduceMean", ["window"], ["m"], axes=[1], keepdims=0),
            helper.make_node("Slice", ["m", "start", "stop", "axis"], ["five"]),
            helper.make_node("Add", ["five", "two_rows"], ["flat"]),
            helper.make_node("Softmax", ["flat"], ["probs"], axis=1),
        ],
        "batch_one",
        [helper.make_tensor_value_info("window", TensorProto.FLOAT, ["B", 200, 28])],
        [helper.make_tensor_value_info("probs", TensorProto.FLOAT, ["B", 5])],
        initializer=[
            shape,
            numpy_helper.from_array(np.array([0], np.int64), "start"),
            numpy_helper.from_array(np.array([5], np.int64), "stop"),
            numpy_helper.from_array(np.array([1], np.int64), "axis"),
        ],
    )
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)])
    model.ir_version = 8
    onnx.save(model, model_path(directory, "contact", "model.onnx"))
    manifest = json.loads(model_path(directory, "contact").read_text())
    manifest["onnx_sha256"] = sha256_file(model_path(directory, "contact", "model.onnx"))
    model_path(directory, "contact").write_text(json.dumps(manifest))
    return directory


def test_a_backend_failure_at_run_time_is_a_model_error_with_the_cause_kept(tmp_path, backend):
    models = ModelSet.load(write_model_dir(tmp_path), **SETTINGS, backend=backend)
    session = models.contact.session  # below the input guard: the backend itself refuses
    with pytest.raises(ModelError, match=f"contact: {backend} failed") as info:
        session.run({"nope": np.zeros((1, 200, 28), np.float32)}, ["probs"])
    assert info.value.__cause__ is not None
    with pytest.raises(ModelError, match=r"(?s)contact: .*\b100\b"):
        session.run({"window": np.zeros((1, 100, 28), np.float32)}, ["probs"])


def test_an_output_without_one_row_per_sample_is_a_model_error(tmp_path, backend):
    """onnxruntime refuses the broadcast at run time; OpenVINO (fp32 hint) returned the
    [2, 5] result for a batch of 3 here, which the output check catches."""
    directory = _batch_of_two_only(write_model_dir(tmp_path))
    models = ModelSet.load(directory, **SETTINGS, backend=backend)
    assert models.contact.run(window=np.ones((2, 200, 28), np.float32)).shape == (2, 5)
    with pytest.raises(
        ModelError,
        match=r"contact: (onnxruntime failed|output probs has shape \[2, 5\], expected \[3, 5\])",
    ):
        models.contact.run(window=np.ones((3, 200, 28), np.float32))


def test_without_openvino_the_openvino_backend_is_a_missing_extra_error_naming_the_extra(
    tmp_path, monkeypatch
):
    models = write_model_dir(tmp_path)
    monkeypatch.setitem(sys.modules, "openvino", None)  # `import openvino` now fails
    with pytest.raises(MissingExtraError, match=r"pip install -e '\.\[openvino\]'") as info:
        ModelSet.load(models, **SETTINGS, backend="openvino")
    assert isinstance(info.value.__cause__, ImportError)
    assert ModelSet.load(models, **SETTINGS).contact.backend == "onnxruntime"  # the fallback


def test_hrc_edge_backend_flags_reach_the_models_and_refuse_in_one_line(tmp_path):
    from tests.edge.service.test_cli import run_edge

    # a package named openvino that cannot be imported, ahead of the installed one
    (tmp_path / "shadow" / "openvino").mkdir(parents=True)
    (tmp_path / "shadow" / "openvino" / "__init__.py").write_text(
        "raise ImportError('simulated: no openvino here')\n"
    )
    args = ["--models", str(write_model_dir(tmp_path / "models")), "--cloud-url", "http://c:9"]
    args += ["--spool", str(tmp_path / "spool"), "--http-port", "0", "--frames", "15"]
    args.append("--allow-untrained")
    env = {"HRC_CLOUD_TOKEN": "t", "PYTHONPATH": str(tmp_path / "shadow")}
    result = run_edge(*args, "--backend", "openvino", "--ov-hint", "bf16", env=env)
    assert result.returncode == 1
    assert "hrc edge: MissingExtraError: the openvino backend needs the openvino extra" in (
        result.stderr
    )
    assert "simulated: no openvino here" in result.stderr
    assert "pip install -e '.[openvino]'" in result.stderr
    result = run_edge(*args, "--ov-hint", "bf16", env=env)
    assert result.returncode == 1
    assert "ov_hint bf16 is given, but the backend is onnxruntime" in result.stderr


def test_an_unknown_backend_is_a_config_error(tmp_path):
    with pytest.raises(ConfigError, match=r"backend is 'tensorrt', expected one of"):
        ModelSet.load(write_model_dir(tmp_path), **SETTINGS, backend="tensorrt")


# --- settings ----------------------------------------------------------------------------------
def test_the_backend_and_hint_come_from_the_environment(monkeypatch, tmp_path):
    monkeypatch.setenv("HRC_BACKEND", "openvino")
    monkeypatch.setenv("HRC_OV_HINT", "bf16")
    s = EdgeSettings(models=tmp_path, cloud_url="http://c", cloud_token="t")
    assert (s.backend, s.ov_hint) == ("openvino", "bf16")


def test_a_bf16_hint_without_the_openvino_backend_is_refused(tmp_path):
    settings = EdgeSettings(models=tmp_path, cloud_url="http://c", cloud_token="t")
    assert (settings.backend, settings.ov_hint) == ("onnxruntime", "fp32")
    with pytest.raises(ValidationError, match="ov_hint bf16 is given, but the backend is"):
        EdgeSettings(models=tmp_path, cloud_url="http://c", cloud_token="t", ov_hint="bf16")


# --- the runtime end to end ------------------------------------------------------------------
def test_the_edge_runtime_runs_on_openvino_end_to_end(
    tmp_path, exported_models, openvino_installed
):
    hint = "bf16" if cpu_has_bf16() else "fp32"
    cloud = CloudStub()
    edge = Edge(
        tmp_path,
        cloud,
        models=exported_models["tiny"],
        frames=4,
        skeleton_frames=12,
        backend="openvino",
        ov_hint=hint,
    )
    try:
        t = 1000.0 + np.arange(220) / 200.0
        calm = np.zeros((220, 7), np.float32)
        samples = JointSamples(seq=0, t=t, tau_j=calm, tau_ext=calm, q=calm, dq=calm)
        edge.put("hrc/cell-1/robot/panda/joints", encode_joints(samples))
        wait_until(
            lambda: edge.metric("hrc_edge_contact_runs_total", robot="panda") >= 1,
            what="a contact run on openvino",
        )
        for tick in range(2):  # a tick every N = 4 frames; each waits for its prediction
            for i in range(4 * tick, 4 * tick + 4):
                edge.put(frames_key(), encode_frame(frame(i, time.time())))
            wait_until(lambda n=tick + 1: len(cloud.received) == n, what=f"prediction {tick}")
        got = cloud.received[0]
        assert got["action"]["label"] in {
            "part_picking",
            "bracket_fixing",
            "station_changing",
            "robot_guiding",
            "robot_leaving",
        }
        assert got["contact"] is not None
        assert edge.metric("hrc_edge_tick_errors_total", reason="ModelError") == 0

        with urllib.request.urlopen(edge.runtime.health.url + "/readyz", timeout=5) as resp:
            ready = json.loads(resp.read())
        assert ready["ready"] is True
        assert all(
            text.endswith(f"on openvino {hint} UNTRAINED")
            for text in ready["checks"]["models"]["detail"].values()
        )
        with urllib.request.urlopen(edge.runtime.health.url + "/metrics", timeout=5) as resp:
            metrics = resp.read().decode()
        info = [line for line in metrics.splitlines() if line.startswith("hrc_edge_model_info{")]
        assert len(info) == 3
        assert all(
            re.search(f'backend="openvino".*hint="{hint}"', line)
            or re.search(f'hint="{hint}".*backend="openvino"', line)
            for line in info
        )
    finally:
        edge.close()
        cloud.stop()
