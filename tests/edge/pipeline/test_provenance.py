"""Provenance: the predictor names the models whose outputs a prediction carries,
as the loaded manifests record them, on real ONNX sessions."""

from __future__ import annotations

import onnx
import pytest

from edge.errors import ManifestError
from edge.inference.manifest import Manifest, load_manifest, sha256_file
from edge.inference.models import MODEL_NAMES, ModelSet, model_ref
from edge.metrics import EdgeMetrics
from edge.pipeline.contact import ContactMonitor
from edge.pipeline.predictor import Predictor
from edge.settings import DEFAULT_CONTACT_THRESHOLDS
from shared.messages import ModelRef
from shared.vocab import ModelName
from tests.edge.pipeline.test_contact import samples
from tests.edge.pipeline.test_predictor import request
from tests.edge.support.onnx_models import model_path, write_model_dir


def _int8_copies(directory):
    """``model.int8.json`` beside each fp32 manifest, naming its own ONNX file (the same
    graph with another doc string, so other bytes and another sha256, as a quantised file)."""
    for name in MODEL_NAMES:
        fp32 = load_manifest(model_path(directory, name))
        graph = onnx.load(model_path(directory, name, fp32.onnx_file))
        graph.doc_string = "int8 stand-in"
        onnx.save(graph, model_path(directory, name, "model.int8.onnx"))
        int8 = fp32.model_copy(
            update={
                "onnx_file": "model.int8.onnx",
                "onnx_sha256": sha256_file(model_path(directory, name, "model.int8.onnx")),
                "precision": "int8",
            }
        )
        model_path(directory, name, "model.int8.json").write_text(int8.model_dump_json())


@pytest.fixture(scope="module")
def model_dir(tmp_path_factory):
    directory = write_model_dir(tmp_path_factory.mktemp("models"))
    _int8_copies(directory)
    return directory


def _expected(directory, suffix=".json") -> dict[ModelName, ModelRef]:
    out = {}
    for name in MODEL_NAMES:
        path = model_path(directory, name, f"model{suffix}")
        manifest = Manifest.model_validate_json(path.read_text())
        actual = sha256_file(path.parent / manifest.onnx_file)  # the file, not only its claim
        assert actual == manifest.onnx_sha256
        out[ModelName(name)] = ModelRef(
            name=name,
            version=f"{manifest.variant}-v{manifest.architecture_version}-{manifest.precision}",
            sha256=actual[:12],
        )
    return out


def _contact(models: ModelSet, *, telemetry: bool) -> ContactMonitor:
    monitor = ContactMonitor(
        models.contact,
        mean=models.shapes.contact.mean,
        std=models.shapes.contact.std,
        thresholds=list(DEFAULT_CONTACT_THRESHOLDS),
        window=models.shapes.contact.window,
        stride=10,
        capacity=1000,
        max_age_s=1e9,  # the samples' times are synthetic; never stale in this test
        metrics=EdgeMetrics(),
        expected=[("cell-1", "robot-1")],
    )
    if telemetry:
        monitor.on_samples("cell-1", "robot-1", samples(200))
        monitor.run_due()
    return monitor


@pytest.mark.parametrize(("precision", "suffix"), [("fp32", ".json"), ("int8", ".int8.json")])
def test_a_prediction_names_exactly_the_loaded_files_of_the_models_that_made_it(
    model_dir, precision, suffix
):
    models = ModelSet.load(model_dir, precision=precision)
    expected = _expected(model_dir, suffix)
    predictor = Predictor(models, contact=_contact(models, telemetry=True),
                          metrics=EdgeMetrics(), edge_id="edge-9", boot=1)  # fmt: skip
    seen, blind = predictor.run([request("a", 15), request("b", 15, bodies=False)])
    assert seen.action is not None and seen.contact is not None
    assert seen.models == [expected[ModelName.FUSION], expected[ModelName.SAFETY],
                           expected[ModelName.CONTACT]]  # fmt: skip
    assert all(m.version.endswith(f"-{precision}") for m in seen.models)
    # nobody in view: fail is a rule, no fusion/safety; the contact still came from the net
    assert blind.action is None and blind.models == [expected[ModelName.CONTACT]]


def test_int8_and_fp32_name_different_files(model_dir):
    fp32 = ModelSet.load(model_dir).refs
    int8 = ModelSet.load(model_dir, precision="int8").refs
    assert [r.name for r in fp32] == [r.name for r in int8] == list(ModelName)
    assert not {r.sha256 for r in fp32} & {r.sha256 for r in int8}


def test_unknown_contact_names_no_contact_model(model_dir):
    models = ModelSet.load(model_dir)
    predictor = Predictor(models, contact=_contact(models, telemetry=False),
                          metrics=EdgeMetrics(), edge_id="edge-9", boot=1)  # fmt: skip
    (p,) = predictor.run([request("a", 15)])
    assert p.contact is None and p.contact_unknown is not None
    assert [m.name for m in p.models] == [ModelName.FUSION, ModelName.SAFETY]


def test_the_refs_are_fixed_at_load_not_read_again_per_tick(model_dir):
    models = ModelSet.load(model_dir)
    loaded = models.fusion.ref
    predictor = Predictor(models, contact=None, metrics=EdgeMetrics(), edge_id="e", boot=1)
    # a manifest object changed after load (it never is) does not reach the wire
    models.fusion.manifest = models.fusion.manifest.model_copy(update={"onnx_sha256": "f" * 64})
    (p,) = predictor.run([request("a", 15)])
    assert p.model(ModelName.FUSION) == loaded


def test_a_manifest_whose_sha256_cannot_be_named_is_refused(model_dir):
    manifest = load_manifest(model_path(model_dir, "fusion"))
    with pytest.raises(ManifestError, match="cannot name this model"):
        model_ref(manifest.model_copy(update={"onnx_sha256": "NOT-HEX" * 8}))
