"""Dataset samples are what the edge runtime feeds its models, with the right ground truth."""

from __future__ import annotations

import math

import numpy as np
import pytest

from edge.datasets.extract import extract
from edge.datasets.recording import Label, RecordingError, RecordingReader, WireMessage
from edge.metrics import EdgeMetrics
from edge.pipeline.contact import ContactMonitor, normalise_window
from edge.pipeline.ingest import Ingest
from edge.pipeline.predictor import Predictor
from edge.sampler import history_needed
from edge.sources.synthetic import SyntheticCell, camera_ids
from shared.keys import Stream, parse_key
from shared.vocab import ContactType
from shared.wire import decode_frame, decode_joints
from tests.edge.datasets.conftest import SECONDS


def _items(path):
    with RecordingReader(path) as reader:
        return reader.cell, list(reader.items())


def test_every_wire_message_is_followed_by_its_label(recording):
    _, items = _items(recording)
    wire = [i for i in items if isinstance(i, WireMessage)]
    frames = [w for w in wire if parse_key(w.key).stream is Stream.FRAME]
    assert len(frames) == 2 * SECONDS * 30
    for k, item in enumerate(items[:-1]):
        if isinstance(item, WireMessage) and parse_key(item.key).stream is not Stream.CALIBRATION:
            label = items[k + 1]
            assert isinstance(label, Label) and label.key == item.key
            seq = (decode_frame if "frame" in item.key else decode_joints)(item.data).seq
            assert label.seq == seq


def test_a_file_that_is_not_a_recording_is_refused(tmp_path):
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(b"not mcap at all")
    with pytest.raises(RecordingError, match=r"bad\.mcap"):
        extract(bad, None)  # type: ignore[arg-type]


def test_fusion_and_safety_samples_equal_the_predictors_inputs_on_the_same_messages(
    recording, models
):
    got = extract(recording, models.shapes)
    cell, items = _items(recording)
    shapes = models.shapes
    ingest = Ingest(
        metrics=EdgeMetrics(),
        contact=None,
        cells=[cell],
        rgb_history=history_needed(shapes.fusion.frames),
        skeleton_history=history_needed(shapes.fusion.skeleton_frames),
        stride=shapes.fusion.frames,
        max_skew_s=math.inf,  # the recording's times are not this machine's clock
    )
    predictor = Predictor(models, contact=None, metrics=EdgeMetrics(), edge_id="e", boot=1)
    rgb, skeleton, safety = [], [], []
    labels = {(i.key, i.seq): i for i in items if isinstance(i, Label)}
    for item in items:
        if isinstance(item, WireMessage):
            stream = parse_key(item.key).stream
            if stream is Stream.CALIBRATION:
                ingest.on_calibration(item.key, item.data)
            elif stream is Stream.FRAME:
                ingest.on_frame(item.key, item.data)
                for request in ingest.take_due():
                    prepared = predictor._prepare(request)
                    if prepared.rgb is None:
                        continue
                    rgb.append(prepared.rgb)
                    skeleton.append(prepared.skeleton)
                    if labels[(item.key, request.frames[-1].seq)].safety is not None:
                        safety.append(prepared.safety)
    assert len(got.fusion_meta) == len(rgb) > 100
    np.testing.assert_array_equal(np.stack(got.fusion_rgb), np.stack(rgb))
    np.testing.assert_array_equal(np.stack(got.fusion_skeleton), np.stack(skeleton))
    assert len(got.safety_meta) == len(safety) > 50
    np.testing.assert_array_equal(np.stack(got.safety_frames), np.stack(safety))
    assert got.counts["no_body"] > 0  # the operator walks out of a camera's view sometimes


def test_each_fusion_sample_carries_the_action_of_its_newest_frame(recording, models):
    got = extract(recording, models.shapes, safety=False, contact=False)
    truth = SyntheticCell(cell="c", cameras=camera_ids("cam", 2), robot="r", seed=3)
    for meta in got.fusion_meta:
        assert meta["action"] == truth.timeline.action_at(meta["t"]).value
        assert 0.0 < meta["observed"] <= 1.0
    shares = [m["observed"] for m in got.fusion_meta]
    assert min(shares) < 0.2 and max(shares) > 0.8


def test_contact_windows_give_what_the_contact_monitor_computes(recording, models):
    got = extract(recording, models.shapes, fusion=False, safety=False)
    shapes = models.shapes
    monitor = ContactMonitor(
        models.contact,
        mean=shapes.contact.mean,
        std=shapes.contact.std,
        thresholds=[1.0] * 7,
        window=shapes.contact.window,
        stride=10,
        capacity=2000,
        max_age_s=60.0,
        metrics=EdgeMetrics(),
    )
    cell, items = _items(recording)
    confidences = []
    for item in items:
        if isinstance(item, WireMessage) and parse_key(item.key).stream is Stream.JOINTS:
            monitor.on_samples(cell, "robot", decode_joints(item.data))
            monitor.run_due()
            result = monitor.result(cell, "robot")
            if result is not None and result.estimate is not None:
                confidences.append(result.estimate.confidence)
    windows = np.stack(
        [normalise_window(r, shapes.contact.mean, shapes.contact.std) for r in got.contact_rows]
    )
    probs = models.contact.run(window=windows)
    assert len(confidences) == len(probs)
    np.testing.assert_allclose(probs.max(axis=1), confidences, rtol=1e-6)
    kinds = {m["contact"] for m in got.contact_meta}
    assert ContactType.NO_CONTACT.value in kinds and len(kinds) > 1
    for meta in got.contact_meta:
        if meta["contact"] != "no_contact":
            assert meta["contact_onset"] <= meta["t"]


def test_no_contact_windows_are_subsampled_and_contact_windows_all_kept(recording, models):
    every = extract(recording, models.shapes, fusion=False, safety=False)
    fourth = extract(recording, models.shapes, fusion=False, safety=False, negative_every=4)

    def count(got, contact: bool) -> int:
        return sum((m["contact"] != "no_contact") == contact for m in got.contact_meta)

    assert count(fourth, True) == count(every, True) > 0
    assert count(fourth, False) == -(-count(every, False) // 4)
