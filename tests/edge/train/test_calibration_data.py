"""int8 calibration inputs from the synthetic cell: shapes, ground truth, and the runtime's path."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from edge.errors import ConfigError
from edge.inference.manifest import load_manifest
from edge.inference.models import ModelSet
from edge.metrics import EdgeMetrics
from edge.nets.registry import MODELS as MODEL_ENTRIES
from edge.nets.registry import net_spec
from edge.pipeline.contact import ContactMonitor
from edge.pipeline.ingest import FrameEntry, TickRequest
from edge.pipeline.predictor import Predictor
from edge.sampler import history_needed
from edge.sources.synthetic import FPS
from edge.train.calibration_data import (
    calibration_ticks,
    cell_set,
    synthetic_cell,
    synthetic_cell_inputs,
    write_npz,
)
from edge.train.export import export_model
from edge.train.quantize import load_dataset
from shared.vocab import Action, ContactType
from tests.edge.support.onnx_models import model_path

VARIANTS = [
    (name, variant)
    for name in sorted(MODEL_ENTRIES)
    for variant in sorted(MODEL_ENTRIES[name].load().VARIANTS)
]
NAMES = {"fusion": ("rgb", "skeleton"), "safety": ("frames",), "contact": ("window",)}
TAU_EXT = slice(7, 14)  # window columns of tau_ext (P2 eq. 2-6 order)


@pytest.mark.parametrize(("name", "variant"), VARIANTS)
def test_cell_inputs_have_the_manifest_shapes_and_dtypes_and_are_finite_varied_samples(
    name, variant
):
    spec = net_spec(name, variant)
    example = spec.example_inputs(batch=1)
    data = synthetic_cell_inputs(name, spec, 5, seed=0)
    assert tuple(data) == NAMES[name]
    for key, array in data.items():
        assert array.shape == (5, *example[key].shape[1:])
        assert array.dtype == example[key].numpy().dtype  # uint8 images, float32 otherwise
        assert array.dtype == (np.uint8 if key in ("rgb", "frames") else np.float32)
        assert np.isfinite(array).all()
        assert np.count_nonzero(array) > 0.1 * array.size
        assert not np.array_equal(array[0], array[1])  # ticks differ


def test_ticks_are_labelled_by_the_cell_s_ground_truth_and_cover_every_action_and_contacts():
    for seed in (0, 1):
        cell = synthetic_cell(seed)
        ticks = calibration_ticks(cell, 16, seed)
        assert len(ticks) == 16
        assert [t.action for t in ticks[:5]] == list(Action)  # round robin over the actions
        assert {t.action for t in ticks} == set(Action)
        for tick in ticks:
            assert tick.t >= 2.0
            assert cell.timeline.action_at(tick.t) is tick.action
            assert cell.telemetry.contact_at(tick.t) is tick.contact
            assert cell.body(tick.camera, tick.t) is not None  # the edge would run the models
        touching = [t for t in ticks if t.contact is not ContactType.NO_CONTACT]
        assert len(touching) >= 3  # every robot-guiding tick, and incidental ones
        assert {t.camera for t in ticks} == {0, 1}


def test_contact_windows_of_ticks_during_a_contact_carry_the_external_torque():
    data = cell_set("contact", net_spec("contact", "full"), 16, seed=0)
    peaks = np.abs(data.inputs["window"][:, :, TAU_EXT]).max(axis=(1, 2))
    touching = np.array([t.contact is not ContactType.NO_CONTACT for t in data.ticks])
    # Sensor noise is 0.15 N m; contacts are 5-30 N m at their peak.
    assert (peaks[touching] > 2.0).all()
    contacts = int(touching.sum())
    assert (
        data.source == f"synthetic cell seed 0, 16 ticks (5 actions, {contacts} during a contact)"
    )


def test_the_same_seed_gives_the_same_set_and_another_seed_another():
    spec = net_spec("safety", "tiny")
    a, b, c = (synthetic_cell_inputs("safety", spec, 3, seed=s)["frames"] for s in (4, 4, 5))
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)


def test_a_manifest_of_another_model_is_refused():
    with pytest.raises(ConfigError, match=r"'safety'.*'fusion'"):
        synthetic_cell_inputs("safety", net_spec("fusion", "tiny"), 2, seed=0)


# --- the same inputs as the edge runtime builds ---------------------------------------------
def _with_statistics(directory: Path, out: Path) -> Path:
    """The tiny fp32 models with a non-trivial contact mean/std in its manifest (the ONNX
    files and their sha256 are unchanged), so both paths must read the same keys. (The
    images' mean/std are in the graphs, which both paths share.)"""
    shutil.copytree(directory, out)
    path = model_path(out, "contact")
    manifest = json.loads(path.read_text())
    manifest["preprocessing"]["mean"] = [0.1 * (i % 5) for i in range(28)]
    manifest["preprocessing"]["std"] = [0.5 + 0.1 * (i % 3) for i in range(28)]
    path.write_text(json.dumps(manifest))
    return out


@pytest.fixture(scope="module")
def runtime_models(tiny_exports, tmp_path_factory) -> tuple[Path, ModelSet]:
    directory = _with_statistics(tiny_exports[0], tmp_path_factory.mktemp("stats") / "m")
    models = ModelSet.load(directory)
    assert (models.shapes.fusion.frames, models.shapes.fusion.skeleton_frames) == (4, 12)
    return directory, models


def _request(cell, camera: int, last: int, rgb_len: int, skeleton_len: int) -> TickRequest:
    """What the edge's ingest hands the worker after receiving frames 0..last of a camera."""
    frames = [cell.frame(camera, i / FPS) for i in range(max(0, last - rgb_len + 1), last + 1)]
    skeletons = [
        cell.frame(camera, i / FPS).bodies for i in range(max(0, last - skeleton_len + 1), last + 1)
    ]
    return TickRequest(
        cell="calibration",
        camera=cell.cameras[camera].id,
        tick=0,
        frames=[FrameEntry(f.seq, f.t, f.rgb, f.bodies, f.calibration_id) for f in frames],
        skeletons=skeletons,
        calibration=cell.cameras[camera].calibration,
        due_at=0.0,
    )


def test_fusion_and_safety_samples_equal_what_the_predictor_feeds_for_the_same_frames(
    runtime_models,
):
    directory, models = runtime_models
    fusion = cell_set("fusion", load_manifest(model_path(directory, "fusion")), 6, seed=0)
    safety = cell_set("safety", load_manifest(model_path(directory, "safety")), 6, seed=0)
    assert fusion.ticks == safety.ticks
    predictor = Predictor(models, contact=None, metrics=EdgeMetrics(), edge_id="e", boot=1)
    cell = synthetic_cell(0)
    for i in (0, 3, 5):  # both cameras among them
        tick = fusion.ticks[i]
        request = _request(cell, tick.camera, tick.frame, history_needed(4), history_needed(12))
        prepared = predictor._prepare(request)
        np.testing.assert_array_equal(fusion.inputs["rgb"][i], prepared.rgb)
        np.testing.assert_array_equal(fusion.inputs["skeleton"][i], prepared.skeleton)
        np.testing.assert_array_equal(safety.inputs["frames"][i], prepared.safety)


def test_contact_windows_give_what_the_contact_monitor_computes_on_the_same_telemetry(
    runtime_models,
):
    directory, models = runtime_models
    data = cell_set("contact", load_manifest(model_path(directory, "contact")), 5, seed=0)
    cell = synthetic_cell(0)
    for i, tick in enumerate(data.ticks):
        monitor = ContactMonitor(
            models.contact,
            mean=models.shapes.contact.mean,
            std=models.shapes.contact.std,
            thresholds=[1.0] * 7,
            window=200,
            stride=10,
            capacity=2000,
            max_age_s=10.0,
            metrics=EdgeMetrics(),
        )
        newest = tick.frame * 200 // 30
        for first in range(newest - 599, newest + 1, 10):  # batches of 10, as the robot sends
            monitor.on_samples("calibration", "robot", cell.telemetry.samples(first, 10))
        assert monitor.run_due() == 1
        result = monitor.result("calibration", "robot")
        assert result.sample_time == pytest.approx(newest / 200)
        probs = models.contact.run(window=data.inputs["window"][i : i + 1])[0]
        assert result.estimate.label == list(ContactType)[int(np.argmax(probs))]
        assert result.estimate.confidence == float(probs.max())


# --- export ---------------------------------------------------------------------------------
def test_int8_exports_record_the_synthetic_cell_as_calibration_and_another_seed_as_held_out(
    tiny_exports,
):
    _, results = tiny_exports
    for name, result in results.items():
        report = result.int8.quantization
        assert report["calibration"]["source"].startswith("synthetic cell seed 0, 32 ticks (5 ")
        assert report["calibration"]["samples"] == 32
        assert report["held_out"]["source"].startswith("synthetic cell seed 1, 32 ticks (5 ")
        assert 0.0 <= report["top1_agreement"] <= 1.0, name


def test_a_written_cell_set_is_a_calibration_file_that_export_accepts(tmp_path):
    data = synthetic_cell_inputs("contact", net_spec("contact", "tiny"), 8, seed=0)
    path = write_npz(tmp_path / "sets" / "contact.npz", data)
    np.testing.assert_array_equal(
        load_dataset(path, {"window": (200, 28)})["window"], data["window"]
    )
    result = export_model("contact", "tiny", tmp_path / "m", int8=True, calibration=path)
    assert result.int8.quantization["calibration"] == {"source": str(path), "samples": 6}


def test_random_calibration_stays_available_on_request_and_an_unknown_generator_is_refused(
    tmp_path,
):
    result = export_model(
        "contact",
        "tiny",
        tmp_path,
        int8=True,
        generator="random",
        calibration_samples=4,
        held_out_samples=4,
    )
    assert result.int8.quantization["calibration"]["source"] == "random synthetic seed 0"
    with pytest.raises(ConfigError, match=r"'noise'.*\('cell', 'random'\)"):
        export_model("contact", "tiny", tmp_path, int8=True, generator="noise")
