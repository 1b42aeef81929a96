"""The predictor on real ONNX sessions: batching, fail without a body, ids, world position."""

from __future__ import annotations

import dataclasses
from datetime import UTC, datetime

import numpy as np
import pytest

from edge.inference.models import ModelSet
from edge.metrics import EdgeMetrics
from edge.pipeline.ingest import FrameEntry, TickRequest
from edge.pipeline.predictor import Predictor, prediction_id
from shared.vocab import SafetyState
from tests.edge.support.frames import calibration, frame
from tests.edge.support.onnx_models import write_model_dir


@pytest.fixture(scope="module")
def models(tmp_path_factory):
    directory = write_model_dir(tmp_path_factory.mktemp("models"))
    return ModelSet.load(directory)


def predictor(models, metrics=None) -> Predictor:
    return Predictor(
        models, contact=None, metrics=metrics or EdgeMetrics(), edge_id="edge-9", boot=7
    )


def request(camera: str, n: int, *, bodies: bool = True, tick: int = 0, cal=None) -> TickRequest:
    frames = [frame(i, 1000.0 + i / 30, bodies=bodies) for i in range(n)]
    entries = [FrameEntry(f.seq, f.t, f.rgb, f.bodies, f.calibration_id) for f in frames]
    return TickRequest(
        cell="cell-1",
        camera=camera,
        tick=tick,
        frames=entries,
        skeletons=[f.bodies for f in frames],
        calibration=cal,
        due_at=0.0,
    )


def _count(metrics, model):
    return metrics.registry.get_sample_value("hrc_edge_inference_seconds_count", {"model": model})


def test_cameras_due_together_run_as_one_batch_per_model(models):
    metrics = EdgeMetrics()
    out = predictor(models, metrics).run([request("a", 60), request("b", 30), request("c", 2)])
    assert [p.camera_id for p in out] == ["a", "b", "c"]
    assert _count(metrics, "fusion") == 1
    assert _count(metrics, "safety") == 1
    for p in out:
        assert p.action is not None and p.safety is not None
        assert 0.0 <= p.action.confidence <= 1.0


def test_a_camera_that_sees_nobody_reports_fail_and_no_action(models):
    metrics = EdgeMetrics()
    out = predictor(models, metrics).run([request("a", 20, bodies=False)])
    assert out[0].action is None
    assert out[0].safety.label == SafetyState.FAIL
    assert out[0].safety.confidence == 1.0
    assert _count(metrics, "fusion") is None  # the models were not run


def test_ids_are_deterministic_per_edge_boot_camera_and_tick(models):
    p = predictor(models)
    first = p.run([request("a", 15, tick=4)])[0]
    again = p.run([request("a", 15, tick=4)])[0]
    assert first.id == again.id == "edge-9:7:cell-1:a:4"
    assert prediction_id("e", 8, "cell-1", "a", 4) != prediction_id("e", 7, "cell-1", "a", 4)
    long = prediction_id("e" * 64, 1, "c" * 64, "k" * 64, 3, "0123abcd")
    assert len(long) <= 128


def test_ids_of_two_runs_differ_by_their_nonce_even_with_the_same_edge_and_boot(models):
    # A wiped spool starts boot at 1 again; two boxes may share an edge_id.
    runs = [
        Predictor(models, contact=None, metrics=EdgeMetrics(), edge_id="e", boot=1, nonce=n)
        for n in ("1a2b3c4d", "9f8e7d6c")
    ]
    first, second = (p.run([request("a", 15, tick=0)])[0].id for p in runs)
    assert first != second
    assert first == "e:1.1a2b3c4d:cell-1:a:0"


def test_captured_at_is_the_newest_frame_time(models):
    out = predictor(models).run([request("a", 15)])[0]
    assert out.captured_at == datetime.fromtimestamp(1000.0 + 14 / 30, UTC)


def test_the_operator_position_is_spine_base_through_camera_to_world(models):
    r = request("a", 15, cal=calibration(offset=(1.0, 2.0, 3.0)))
    out = predictor(models).run([r])[0]
    spine_base = np.asarray(r.frames[-1].bodies[0].joints[0], np.float64)
    expected = spine_base + np.array([1.0, 2.0, 3.0])
    assert out.operator_position == pytest.approx(tuple(expected), abs=1e-5)


def test_without_calibration_there_is_no_position(models):
    assert predictor(models).run([request("a", 15)])[0].operator_position is None


def test_a_sampled_frame_decoded_at_one_tick_is_not_decoded_again_at_the_next(models):
    metrics = EdgeMetrics()
    p = predictor(models, metrics)
    r = request("a", 60)
    p.run([r])
    first = metrics.registry.get_sample_value("hrc_edge_images_decoded_total", {"camera": "a"})
    p.run([r])
    second = metrics.registry.get_sample_value("hrc_edge_images_decoded_total", {"camera": "a"})
    assert first > 0
    assert second == first


def _big_request(width=1920, height=1080) -> TickRequest:
    """Frames of a bright person-sized box on grey, the body's pixels inside the box."""
    import cv2

    from edge.images import encode_rgb
    from shared.wire import Body

    img = np.full((height, width, 3), 60, np.uint8)
    cv2.rectangle(img, (900, 300), (1100, 900), (250, 200, 40), -1)
    image = encode_rgb(img, quality=95)
    rng = np.random.default_rng(1)
    pixels = np.stack([rng.uniform(920, 1080, 25), rng.uniform(320, 880, 25)], 1)
    joints = rng.normal(0, 0.2, (25, 3)) + np.array([0, 0, 2.5])
    body = Body(id="op", joints=joints, tracked=np.full(25, 2, np.uint8), pixels=pixels)
    entries = [FrameEntry(i, 1000.0 + i / 30, image, (body,), None) for i in range(15)]
    return TickRequest("cell-1", "big", 0, entries, [(body,)] * 15, None, 0.0)


def test_large_frames_are_decoded_reduced_and_give_the_same_crop(models):
    full = predictor(models)
    full.inputs.decode_reduce = 1
    auto = predictor(models)
    r = _big_request()
    assert auto.reduction(r.frames[0]) == 4  # 1080 / 4 >= 4 crops of 64 rows
    assert full.reduction(r.frames[0]) == 1
    a = full._prepare(_big_request())
    b = auto._prepare(_big_request())
    # The images reach the models as uint8 pixels (the graphs normalise them).
    assert (a.rgb.dtype, a.safety.dtype, a.skeleton.dtype) == (np.uint8, np.uint8, np.float32)
    assert a.rgb.shape == (3, 15, 64, 32) and a.safety.shape == (3, 3, 180, 320)
    # Same crop and overlay up to resampling: mean difference of a few grey levels.
    assert np.abs(a.rgb.astype(np.int16) - b.rgb).mean() < 3.0
    assert np.abs(a.safety.astype(np.int16) - b.safety).mean() < 3.0
    assert a.rgb.std() > 25  # the crop really holds the bright box, not padding


def test_small_frames_are_decoded_at_full_size(models):
    r = request("a", 3)
    assert predictor(models).reduction(r.frames[0]) == 1


def _errors(metrics, reason):
    return metrics.registry.get_sample_value("hrc_edge_tick_errors_total", {"reason": reason})


def _is_fail(p) -> bool:
    return p.action is None and p.safety.label == SafetyState.FAIL and p.safety.confidence == 1.0


def test_a_camera_whose_preprocessing_fails_gets_fail_and_the_others_still_predict(models):
    metrics = EdgeMetrics()
    good = request("good", 15)
    broken = request("broken", 15)
    broken = TickRequest(**{**broken.__dict__, "skeletons": []})  # nothing to sample from
    out = predictor(models, metrics).run([broken, good])
    assert [p.camera_id for p in out] == ["broken", "good"]
    assert _is_fail(out[0])
    assert out[1].action is not None and out[1].safety.label != SafetyState.FAIL
    assert _errors(metrics, "preprocess") == 1


def _with_frame(r: TickRequest, index: int, **changes) -> TickRequest:
    frames = list(r.frames)
    frames[index] = dataclasses.replace(frames[index], **changes)
    return TickRequest(**{**r.__dict__, "frames": frames})


def test_an_undecodable_image_gives_fail_never_a_guess_from_a_black_frame(models):
    metrics = EdgeMetrics()
    r = request("torn", 15)
    torn = dataclasses.replace(r.frames[-1].rgb, encoding="raw", data=b"\x00" * 100)
    out = predictor(models, metrics).run([_with_frame(r, -1, rgb=torn), request("ok", 15)])
    assert _is_fail(out[0])
    assert not _is_fail(out[1])
    assert (
        metrics.registry.get_sample_value("hrc_edge_frames_dropped_total", {"reason": "bad_image"})
        == 1
    )


def test_with_a_live_capture_each_tick_leaves_its_picks_crops_and_probabilities(models):
    from edge.pipeline.live import LiveCapture
    from edge.sampler import select_indices

    capture = LiveCapture()
    p = Predictor(models, contact=None, metrics=EdgeMetrics(), edge_id="e", boot=1, live=capture)
    out = p.run([request("a", 60, tick=3), request("b", 20, bodies=False)])
    seen, blind = capture.tick("cell-1", "a"), capture.tick("cell-1", "b")
    n, ns = models.shapes.fusion.frames, models.shapes.fusion.skeleton_frames
    assert seen.tick == 3 and seen.prediction is out[0]
    assert seen.picked_indices == tuple(select_indices(60, n))  # Algorithm 1's, in time order
    assert seen.picked_seqs == tuple(select_indices(60, n))  # request() numbers frames 0..59
    assert seen.skeleton_indices == tuple(select_indices(60, ns))
    assert seen.crops.shape == (3, n, models.shapes.fusion.height, models.shapes.fusion.width)
    assert seen.safety.shape[:2] == (3, 3)
    assert seen.action_probs.sum() == pytest.approx(1.0, abs=1e-5)
    assert out[0].action.confidence == pytest.approx(float(seen.action_probs.max()))
    # nobody in view: the view says so (no crops, no probabilities), the prediction fail
    assert blind.crops is None and blind.action_probs is None
    assert blind.prediction.safety.label == SafetyState.FAIL


def test_without_a_live_capture_the_predictor_records_nothing(models):
    p = predictor(models)
    assert p.live is None
    assert len(p.run([request("a", 15)])) == 1  # and nothing else to look at


def test_joints_beyond_a_physical_range_give_fail(models):
    metrics = EdgeMetrics()
    r = request("far", 15)
    far = dataclasses.replace(r.frames[5].bodies[0], joints=r.frames[5].bodies[0].joints * 100)
    skeletons = list(r.skeletons)
    skeletons[5] = (far,)
    bad = TickRequest(**{**r.__dict__, "skeletons": skeletons})
    out = predictor(models, metrics).run([bad, request("ok", 15)])
    assert _is_fail(out[0]) and not _is_fail(out[1])
    assert _errors(metrics, "preprocess") == 1


def test_non_finite_model_outputs_give_fail_not_a_label(tmp_path):
    broken = ModelSet.load(write_model_dir(tmp_path, nan_models=("fusion",)))
    metrics = EdgeMetrics()
    out = predictor(broken, metrics).run([request("a", 15), request("b", 15)])
    assert all(_is_fail(p) for p in out)
    assert _errors(metrics, "non_finite") == 2


def test_expected_telemetry_that_is_missing_makes_the_prediction_say_contact_unknown(models):
    from edge.pipeline.contact import ContactMonitor
    from shared.vocab import ContactUnknown

    contact = ContactMonitor(
        models.contact,
        mean=models.shapes.contact.mean,
        std=models.shapes.contact.std,
        thresholds=[25.0] * 7,
        window=models.shapes.contact.window,
        stride=10,
        capacity=2000,
        max_age_s=1.0,
        metrics=EdgeMetrics(),
        expected=[("cell-1", "robot-1")],
    )
    p = Predictor(models, contact=contact, metrics=EdgeMetrics(), edge_id="edge-9", boot=7)
    out = p.run([request("a", 15)])[0]
    assert out.contact is None
    assert out.contact_unknown == ContactUnknown.MISSING
    assert out.contact_threshold is None
