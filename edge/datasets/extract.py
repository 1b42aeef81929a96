"""One pass over a recording through the edge's own input path: the model inputs of every
tick the edge would run, with the ground truth of its newest frame.

The recorded wire payloads go, in file order, into a real ``edge.pipeline.ingest.Ingest``
(the same decoding, bounded histories, calibrations and tick stride as ``hrc edge``); every
tick it makes due is turned into model inputs by ``edge.pipeline.predictor.InputBuilder``
(Algorithm 1, JPEG decode with the runtime's size reduction, person crop, skeleton
normalisation, safety overlay: what ``Predictor`` feeds the models). Telemetry batches go
into a ``edge.pipeline.contact.RobotBuffer`` of the runtime's kind; every ``contact_stride``
samples (the contact thread's schedule) the last W rows are a window, raw (the trainer
normalises them with ``normalise_window`` and the statistics it writes into the manifest).

Each sample keeps the label message of its newest frame or batch (labels follow the message
they label in the file) and where it came from (recording, camera, time, action instance
and the share of that instance observed at the tick: P1's early-prediction axis).
Ticks whose newest frame shows nobody are not samples: the edge answers them with the
``fail`` rule, not a model (counted in ``Extracted.counts["no_body"]``).
Torch-free.
"""

from __future__ import annotations

import logging
import math
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from edge.datasets.recording import Label, RecordingReader, WireMessage
from edge.errors import EdgeError
from edge.inference.shapes import ModelShapes
from edge.metrics import EdgeMetrics
from edge.pipeline.contact import RobotBuffer
from edge.pipeline.ingest import Ingest, TickRequest
from edge.pipeline.predictor import InputBuilder
from edge.sampler import history_needed
from shared.errors import KeyExprError
from shared.keys import Stream, camera_frame_key, parse_key
from shared.wire import WireError, decode_joints

__all__ = ["CONTACT_STRIDE", "Extracted", "extract"]

log = logging.getLogger(__name__)

#: The edge's default contact stride (samples between two contact runs, ``HRC_CONTACT_STRIDE``).
CONTACT_STRIDE = 10


@dataclass
class Extracted:
    """What one recording gave: per model, stacked inputs and one metadata dict per sample."""

    fusion_rgb: list[np.ndarray] = field(default_factory=list)
    fusion_skeleton: list[np.ndarray] = field(default_factory=list)
    fusion_meta: list[dict[str, Any]] = field(default_factory=list)
    safety_frames: list[np.ndarray] = field(default_factory=list)
    safety_meta: list[dict[str, Any]] = field(default_factory=list)
    contact_rows: list[np.ndarray] = field(default_factory=list)
    contact_meta: list[dict[str, Any]] = field(default_factory=list)
    counts: Counter[str] = field(default_factory=Counter)


def _meta(label: Label, camera: str | None, t: float) -> dict[str, Any]:
    return {
        "t": round(t, 6),
        "camera": camera,
        "subject": label.subject,
        "action": label.action,
        "action_id": label.action_id,
        "safety": None if label.safety is None else label.safety.value,
        "contact": None if label.contact is None else label.contact.value,
        "contact_onset": label.contact_onset,
    }


class _Pass:
    def __init__(
        self,
        cell: str,
        shapes: ModelShapes,
        *,
        fusion: bool,
        safety: bool,
        contact: bool,
        stride: int | None,
        negative_every: int,
    ) -> None:
        self.out = Extracted()
        self.want_fusion, self.want_safety, self.want_contact = fusion, safety, contact
        self.negative_every = negative_every
        self.metrics = EdgeMetrics()
        f = shapes.fusion
        self.ingest = Ingest(
            metrics=self.metrics,
            contact=None,
            cells=[cell],
            rgb_history=history_needed(f.frames),
            skeleton_history=history_needed(f.skeleton_frames),
            stride=stride or f.frames,
            # Offline: a recording's frame times are from its own day, not the edge's clock,
            # so the live camera-clock check does not apply (gaps still reset histories).
            max_skew_s=math.inf,
        )
        self.builder = InputBuilder(shapes, self.metrics)
        self.window = shapes.contact.window
        self.buffers: dict[str, RobotBuffer] = {}
        self.since: Counter[str] = Counter()
        self.negatives = 0
        # Ticks and windows wait for the label that follows their newest message.
        self.ticks: dict[tuple[str, int], list[TickRequest]] = {}
        self.windows: dict[tuple[str, int], tuple[np.ndarray, float]] = {}
        self.joints_seq: Counter[str] = Counter()
        self.instances: dict[tuple[str | None, int], list[float]] = {}

    def wire(self, item: WireMessage) -> None:
        try:
            key = parse_key(item.key)
        except KeyExprError:
            self.out.counts["bad_key"] += 1
            return
        if key.stream is Stream.CALIBRATION:
            self.ingest.on_calibration(item.key, item.data)
        elif key.stream is Stream.FRAME and (self.want_fusion or self.want_safety):
            self.ingest.on_frame(item.key, item.data)
            for r in self.ingest.take_due():
                newest = r.frames[-1]
                self.ticks.setdefault((camera_frame_key(r.cell, r.camera), newest.seq), []).append(
                    r
                )
        elif key.stream is Stream.JOINTS and self.want_contact:
            self._joints(item)

    def _joints(self, item: WireMessage) -> None:
        try:
            samples = decode_joints(item.data)
        except WireError:
            self.out.counts["bad_telemetry"] += 1
            return
        buffer = self.buffers.get(item.key)
        if buffer is None:
            buffer = self.buffers[item.key] = RobotBuffer(
                max(self.window, 2000), np.zeros(7, np.float32)
            )
        if samples.t[0] <= buffer.last_t:  # the contact monitor drops these too
            self.out.counts["out_of_order"] += 1
            return
        buffer.append(samples)
        self.since[item.key] += len(samples)
        if self.since[item.key] >= CONTACT_STRIDE:
            self.since[item.key] = 0
            rows, last_t, _ = buffer.take(self.window)
            if rows is not None:
                self.windows[(item.key, samples.seq)] = (rows, last_t)

    def label(self, label: Label) -> None:
        if label.action_id is not None:
            span = self.instances.setdefault((label.key, label.action_id), [label.t, label.t])
            span[0], span[1] = min(span[0], label.t), max(span[1], label.t)
        for r in self.ticks.pop((label.key, label.seq), []):
            self._tick(r, label)
        window = self.windows.pop((label.key, label.seq), None)
        if window is not None and label.contact is not None:
            rows, t = window
            if label.contact.value == "no_contact":
                self.negatives += 1
                if (self.negatives - 1) % self.negative_every:
                    return
            self.out.contact_rows.append(rows)
            self.out.contact_meta.append(_meta(label, None, t))

    def _tick(self, r: TickRequest, label: Label) -> None:
        prepared = self.builder.prepare(r, safety=self.want_safety)
        if prepared.rgb is None:
            self.out.counts["no_body"] += 1
            return
        self.out.counts["ticks"] += 1
        meta = _meta(label, r.camera, r.frames[-1].t)
        if self.want_fusion and label.action is not None:
            self.out.fusion_rgb.append(prepared.rgb)
            self.out.fusion_skeleton.append(prepared.skeleton)
            self.out.fusion_meta.append({**meta, "key": label.key})
        if self.want_safety and label.safety is not None and prepared.safety is not None:
            self.out.safety_frames.append(prepared.safety)
            self.out.safety_meta.append(meta)

    def finish(self, frame_period: float) -> Extracted:
        for m in self.out.fusion_meta:
            start, end = self.instances.get((m.pop("key"), m["action_id"]), (m["t"], m["t"]))
            m["observed"] = round(
                min(1.0, (m["t"] - start + frame_period) / (end - start + frame_period)), 4
            )
        self.out.counts["unlabelled_ticks"] = sum(map(len, self.ticks.values()))
        self.out.counts.update(
            {f"ingest_{k}": v for k, v in (("frames", self.ingest.frames_received),)}
        )
        return self.out


def extract(
    path: str | Path,
    shapes: ModelShapes,
    *,
    fusion: bool = True,
    safety: bool = True,
    contact: bool = True,
    stride: int | None = None,
    negative_every: int = 1,
    frame_period: float = 1 / 30,
) -> Extracted:
    """The samples of one recording (module doc). ``shapes`` are the model-shaped parameters
    as a model directory states them; ``stride`` the frames between ticks (default N, the
    edge's); ``negative_every`` keeps every k-th no-contact window (contact windows all)."""
    if negative_every < 1:
        raise EdgeError(f"negative_every must be >= 1, got {negative_every}")
    with RecordingReader(path) as reader:
        run = _Pass(
            reader.cell,
            shapes,
            fusion=fusion,
            safety=safety,
            contact=contact,
            stride=stride,
            negative_every=negative_every,
        )
        for item in reader.items():
            if isinstance(item, Label):
                run.label(item)
            elif isinstance(item, WireMessage):  # JSON records are no training input
                run.wire(item)
    return run.finish(frame_period)
