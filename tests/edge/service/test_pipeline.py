"""The edge's two-stage tick (prepare -> bounded handoff -> inference), in-process over real
zenoh and onnxruntime: the same predictions as the serial worker, a bounded handoff that
blocks rather than drops, order per camera, per-camera fail, and stage supervision."""

from __future__ import annotations

import json
import threading
import time

import pytest

from edge.errors import PreprocessError
from edge.pipeline.predictor import InputBuilder, Predictor
from edge.service.runtime import EdgeRuntime
from shared.messages import Prediction
from shared.wire import encode_frame
from tests.edge.support.cloud_stub import CloudStub
from tests.edge.support.frames import frame
from tests.edge.support.onnx_models import write_model_dir
from tests.edge.support.runtime import Edge, frames_key
from tests.polling import wait_until


@pytest.fixture
def cloud():
    stub = CloudStub()
    yield stub
    stub.stop()


def _judged(p: dict) -> tuple:
    """A prediction without its run's nonce: camera, tick, what the models said, when, where."""
    _edge, _run, cell, camera, tick = p["id"].split(":")
    return (cell, camera, int(tick), p["captured_at"], p["action"], p["safety"],
            p["operator_position"])  # fmt: skip


def test_serial_and_pipelined_edges_give_the_same_predictions_for_the_same_frames(tmp_path):
    models = write_model_dir(tmp_path / "models")
    base = time.time()
    got = {}
    for depth in (0, 1):
        stub = CloudStub()
        e = Edge(tmp_path / f"d{depth}", stub, models=models, pipeline_depth=depth,
                 frame_max_skew_s=120.0)  # fmt: skip
        try:
            assert e.runtime.stages == (("worker",) if depth == 0 else ("prepare", "inference"))
            for tick in range(3):
                for i in range(15 * tick, 15 * tick + 15):
                    for camera in ("cam-1", "cam-2"):
                        e.put(frames_key(camera), encode_frame(frame(i, base + i / 30)))
                done = lambda n=2 * tick + 2, c=stub: len(c.received) == n  # noqa: E731
                wait_until(done, what=f"tick {tick}")
            got[depth] = sorted(_judged(p) for p in stub.received)
        finally:
            e.close()
            stub.stop()
    assert len(got[0]) == 6
    assert got[1] == got[0]
    assert all(j[4] is not None for j in got[0])  # the models ran: real labels compared


def test_a_full_handoff_blocks_the_prepare_stage_and_nothing_prepared_is_lost(
    tmp_path, cloud, monkeypatch
):
    """Inference slower than frames arrive: the handoff never holds more than its depth, the
    prepare stage waits (counted), ticks coalesce in the ingest (counted), every prepared
    batch is inferred by the end of ``stop()``, and each camera's ticks stay in order."""
    counts = {"prepared": 0, "inferred": 0, "max_waiting": 0}
    e: Edge | None = None
    prepare, infer, publish = Predictor.prepare, Predictor.infer, EdgeRuntime._publish
    emitted: list[Prediction] = []  # in the order the inference stage hands them on

    def counted_prepare(self, requests):
        batch = prepare(self, requests)
        counts["prepared"] += 1
        return batch

    def slow_infer(self, batch):
        counts["max_waiting"] = max(counts["max_waiting"], e.runtime._handoff.qsize())
        time.sleep(0.2)  # far slower than preparing a take, even on a loaded box
        counts["inferred"] += 1
        return infer(self, batch)

    monkeypatch.setattr(Predictor, "prepare", counted_prepare)
    monkeypatch.setattr(Predictor, "infer", slow_infer)
    monkeypatch.setattr(
        EdgeRuntime, "_publish", lambda self, p: (emitted.append(p), publish(self, p))
    )
    e = Edge(tmp_path, cloud, stride=1)
    try:
        assert e.runtime._handoff.maxsize == 1
        blocked = lambda: e.metric("hrc_edge_pipeline_blocked_seconds_total") > 0  # noqa: E731
        for i in range(600):  # frames until the prepare stage has waited on a full handoff
            for camera in ("cam-1", "cam-2"):
                e.put(frames_key(camera), encode_frame(frame(i, time.time())))
            time.sleep(0.01)
            if blocked() and counts["prepared"] > 3:
                break
        assert blocked()
        assert e.metric("hrc_edge_ticks_skipped_total", camera="cam-1") > 0
    finally:
        e.close()  # drains: what was prepared is inferred before the threads end
    assert counts["max_waiting"] <= 1
    assert counts["prepared"] == counts["inferred"] > 2
    predictions = sum(e.metric("hrc_edge_predictions_total", camera=c) for c in ("cam-1", "cam-2"))
    assert len(cloud.received) + e.runtime.spool.depth >= predictions  # delivered or spooled
    assert len(emitted) == predictions
    for camera in ("cam-1", "cam-2"):
        ticks = [int(p.id.rsplit(":", 1)[1]) for p in emitted if p.camera_id == camera]
        assert ticks == sorted(set(ticks)) and ticks, camera


def test_a_camera_whose_preparation_fails_still_gets_an_explicit_fail_when_pipelined(
    tmp_path, cloud, monkeypatch
):
    prepare = InputBuilder.prepare

    def failing(self, r, **kwargs):
        if r.camera == "cam-bad":
            raise PreprocessError("injected: this camera's inputs cannot be built")
        return prepare(self, r, **kwargs)

    monkeypatch.setattr(InputBuilder, "prepare", failing)
    e = Edge(tmp_path, cloud)
    try:
        assert e.runtime.stages == ("prepare", "inference")
        base = time.time()
        for i in range(15):
            for camera in ("cam-bad", "cam-1"):
                e.put(frames_key(camera), encode_frame(frame(i, base + i / 30)))
        wait_until(lambda: len(cloud.received) == 2, what="both cameras' predictions")
        by_camera = {p["camera_id"]: p for p in cloud.received}
        bad, good = by_camera["cam-bad"], by_camera["cam-1"]
        assert bad["action"] is None and bad["safety"] == {"label": "fail", "confidence": 1.0}
        assert good["action"] is not None and good["safety"]["label"] != "fail"
        assert e.metric("hrc_edge_tick_errors_total", reason="preprocess") == 1
    finally:
        e.close()


def test_a_stalled_inference_stage_fails_health_while_the_waiting_prepare_stage_does_not(
    tmp_path, cloud, monkeypatch
):
    release = threading.Event()
    infer = Predictor.infer

    def hung(self, batch):
        release.wait(30)  # a model call that hangs
        return infer(self, batch)

    monkeypatch.setattr(Predictor, "infer", hung)
    e = Edge(tmp_path, cloud, stall_after_s=2.0, stride=1)  # contact, uplink loop at 1 s
    try:
        base = time.time()
        for i in range(20):  # more ticks than the handoff holds: prepare waits on it
            e.put(frames_key(), encode_frame(frame(i, base + i / 30)))
            time.sleep(0.01)
        wait_until(lambda: e.get("/healthz")[0] == 503, what="/healthz failing on the stall")
        parts = json.loads(e.get("/healthz")[1])["parts"]
        assert parts["inference"].startswith("stalled")
        assert "prepare" not in parts  # blocked on the full handoff, still beating
        checks = json.loads(e.get("/readyz")[1])["checks"]
        assert checks["inference"]["ok"] is False and checks["prepare"]["ok"] is True
        release.set()
        wait_until(lambda: e.get("/healthz")[0] == 200, what="recovered once the call returns")
    finally:
        release.set()
        e.close()
