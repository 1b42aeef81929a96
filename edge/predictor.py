"""One camera tick -> one ``Prediction``: sampler, pre-processing, fusion + safety, contact.

For each due camera (``edge.ingest.TickRequest``):

1. Algorithm 1 (``edge.sampler.select_indices``) picks N = 15 of the RGB history and
   N_s = 50 of the skeleton history, on the same tick (DESIGN.md section 5).
2. The skeleton clip: ``edge.preprocess.skeleton.skeleton_tensor`` ([3, N_s, 25, M], NTU
   normalisation, bodies ranked by motion). Slot 0 is "the operator": the body cropped for
   the visual stream and located in the world.
3. Per sampled frame, decoded once and cached on the frame (later ticks reuse it): the
   operator's crop (P1: alpha = 2, ``edge.preprocess.crop``) resized to the fusion model's
   size; for the newest 3 frames also the 320x180 frame with every skeleton drawn on it
   (``edge.preprocess.draw``, P2's safety input). Joints' colour pixels come from the frame
   (``pixels``) or, when absent, from the camera's calibration (P1 eq. 9 / P2 eq. 7-8);
   with neither, the crop is the centred full-height fallback window.
4. Cameras due together run as one batch per model (fusion, safety).
5. The prediction: top action and safety state with their probabilities, the latest
   contact result of the cell's robot(s) with P2 eq. (1) beside it, the operator's SpineBase
   in world coordinates through the camera's calibration (null without calibration).

No body in the newest frame: the camera cannot see the operator, which is P2's ``fail``
state (blind spot or occlusion). The prediction says safety ``fail`` (confidence 1, a rule,
not the model) and action null, and the models are not run for that camera. The cloud
ignores one camera's ``fail`` while another sees the cell, and otherwise slows the robot:
failing toward caution, never toward motion (DESIGN.md section 9).

Prediction ids are ``{edge}:{boot}:{cell}:{camera}:{tick}``: deterministic, so a retry
sends the same id (the cloud dedups), and ``boot`` (persisted in the spool, bumped at every
start) keeps a restarted edge from reusing the ids of an earlier run.
"""

from __future__ import annotations

import hashlib
import logging
import time
from collections.abc import Callable
from dataclasses import dataclass
from datetime import UTC, datetime

import numpy as np

from edge.contact import ContactMonitor
from edge.inference import ModelSet
from edge.ingest import FrameEntry, TickRequest
from edge.metrics import EdgeMetrics
from edge.preprocess.crop import crop_person, crop_window, fallback_window
from edge.preprocess.draw import SAFETY_FRAMES, draw_skeletons
from edge.preprocess.errors import PreprocessError
from edge.preprocess.normalise import normalise_frames
from edge.preprocess.projection import operator_position, project_to_color
from edge.preprocess.skeleton import choose_bodies, skeleton_tensor
from edge.sampler import select_indices
from edge.sources.images import decode_rgb
from shared.calibration import Calibration
from shared.messages import ActionEstimate, Prediction, SafetyEstimate
from shared.vocab import Action, SafetyState
from shared.wire import Body, WireError

__all__ = ["Predictor", "prediction_id"]

log = logging.getLogger(__name__)
_MAX_ID = 128


def prediction_id(edge: str, boot: int, cell: str, camera: str, tick: int) -> str:
    """The idempotency key of one tick's prediction (see the module doc)."""
    pid = f"{edge}:{boot}:{cell}:{camera}:{tick}"
    if len(pid) <= _MAX_ID:
        return pid
    # Ids are at most 64 characters each, so only extreme names get here: keep it unique.
    digest = hashlib.sha256(f"{cell}/{camera}".encode()).hexdigest()[:16]
    return f"{edge}:{boot}:{digest}:{tick}"


@dataclass
class _Prepared:
    request: TickRequest
    rgb: np.ndarray | None = None  # [3, N, H, W]
    skeleton: np.ndarray | None = None  # [3, N_s, 25, M]
    safety: np.ndarray | None = None  # [3, 3, 180, 320]
    operator: Body | None = None


def _pixels(body: Body, calibration: Calibration | None) -> np.ndarray | None:
    """The body's joints in colour-image pixels, from the frame or through the calibration."""
    if body.pixels is not None:
        return np.asarray(body.pixels, dtype=np.float64)
    if calibration is None:
        return None
    return project_to_color(np.asarray(body.joints, dtype=np.float64), calibration)


class Predictor:
    """Turns due ticks into predictions; runs on the worker thread only (not thread-safe)."""

    def __init__(
        self,
        models: ModelSet,
        *,
        contact: ContactMonitor | None,
        metrics: EdgeMetrics,
        edge_id: str,
        boot: int,
        frames: int,
        skeleton_frames: int,
        max_bodies: int,
    ) -> None:
        self.models = models
        self.contact = contact
        self.metrics = metrics
        self.edge_id = edge_id
        self.boot = boot
        self.frames = frames
        self.skeleton_frames = skeleton_frames
        self.max_bodies = max_bodies
        self._actions = list(Action)
        self._states = list(SafetyState)

    # --- the tick ------------------------------------------------------------------------------
    def run(self, requests: list[TickRequest]) -> list[Prediction]:
        """One prediction per request, in request order."""
        started = time.perf_counter()
        prepared = [self._prepare(r) for r in requests]
        seen = [p for p in prepared if p.rgb is not None]
        actions: list[ActionEstimate | None] = [None] * len(prepared)
        states: list[SafetyEstimate | None] = [
            SafetyEstimate(label=SafetyState.FAIL, confidence=1.0)
        ] * len(prepared)
        if seen:
            fusion = self._timed(
                "fusion",
                lambda: self.models.fusion.run(
                    rgb=np.stack([p.rgb for p in seen]),
                    skeleton=np.stack([p.skeleton for p in seen]),
                ),
            )
            safety = self._timed(
                "safety", lambda: self.models.safety.run(frames=np.stack([p.safety for p in seen]))
            )
            rows = {id(p): i for i, p in enumerate(seen)}
            for k, p in enumerate(prepared):
                i = rows.get(id(p))
                if i is None:
                    continue
                a, s = int(np.argmax(fusion[i])), int(np.argmax(safety[i]))
                actions[k] = ActionEstimate(label=self._actions[a], confidence=_prob(fusion[i][a]))
                states[k] = SafetyEstimate(label=self._states[s], confidence=_prob(safety[i][s]))
        out = [self._prediction(p, actions[k], states[k]) for k, p in enumerate(prepared)]
        self.metrics.tick_seconds.observe(time.perf_counter() - started)
        return out

    def _timed(self, model: str, call: Callable[[], np.ndarray]) -> np.ndarray:
        started = time.perf_counter()
        try:
            return call()
        finally:
            self.metrics.inference_seconds.labels(model=model).observe(
                time.perf_counter() - started
            )

    def _prediction(
        self, p: _Prepared, action: ActionEstimate | None, safety: SafetyEstimate | None
    ) -> Prediction:
        r = p.request
        newest = r.frames[-1]
        contact, threshold = (None, None)
        if self.contact is not None:
            contact, threshold = self.contact.latest(r.cell)
        position = None
        if p.operator is not None and r.calibration is not None:
            try:
                world = operator_position(p.operator.joints, p.operator.tracked, r.calibration)
            except PreprocessError as exc:
                log.warning("operator position of %s/%s: %s", r.cell, r.camera, exc)
                world = None
            if world is not None and np.isfinite(world).all():
                position = (float(world[0]), float(world[1]), float(world[2]))
        self.metrics.ticks.labels(r.camera).inc()
        self.metrics.predictions.labels(r.camera).inc()
        return Prediction(
            id=prediction_id(self.edge_id, self.boot, r.cell, r.camera, r.tick),
            cell_id=r.cell,
            camera_id=r.camera,
            edge_id=self.edge_id,
            captured_at=datetime.fromtimestamp(newest.t, UTC),
            action=action,
            safety=safety,
            contact=contact,
            operator_position=position,
            contact_threshold=threshold,
        )

    # --- pre-processing ---------------------------------------------------------------------
    def _prepare(self, r: TickRequest) -> _Prepared:
        prepared = _Prepared(request=r)
        if not r.frames[-1].bodies:
            return prepared  # nobody in view: safety fail, no model run (module doc)
        started = time.perf_counter()
        skel_idx = select_indices(len(r.skeletons), self.skeleton_frames)
        sampled_bodies = [r.skeletons[i] for i in skel_idx]
        ids = choose_bodies(sampled_bodies, self.max_bodies)
        axes = r.calibration.camera_axes if r.calibration is not None else "kinect_v2"
        prepared.skeleton = skeleton_tensor(
            sampled_bodies, max_bodies=self.max_bodies, bodies=ids, camera_axes=axes
        )
        operator_id = ids[0] if ids else None
        prepared.operator = _find(r.frames[-1].bodies, operator_id) or r.frames[-1].bodies[0]

        height, width = self.models.fusion_size
        rgb_idx = select_indices(len(r.frames), self.frames)
        newest = set(range(max(0, len(r.frames) - SAFETY_FRAMES), len(r.frames)))
        crops = []
        for i in rgb_idx:
            crops.append(self._frame(r, i, operator_id, width, height, i in newest)["crop"])
        overlays = []
        for i in sorted(newest):
            overlays.append(self._frame(r, i, operator_id, width, height, True)["overlay"])
        while len(overlays) < SAFETY_FRAMES:  # warm-up: fewer than 3 frames yet
            overlays.insert(0, overlays[0])
        m = self.models
        prepared.rgb = normalise_frames(
            crops, mean=m.fusion_mean, std=m.fusion_std, scale=m.fusion_scale
        )
        prepared.safety = normalise_frames(
            overlays, mean=m.safety_mean, std=m.safety_std, scale=m.safety_scale
        )
        self.metrics.preprocess_seconds.observe(time.perf_counter() - started)
        return prepared

    def _frame(
        self,
        r: TickRequest,
        index: int,
        operator_id: str | None,
        width: int,
        height: int,
        overlay: bool,
    ) -> dict:
        """The cached crop (and overlay) of one frame; decodes the image at most once per need."""
        entry: FrameEntry = r.frames[index]
        cache = entry.cache
        crop_key = ("crop", operator_id, width, height)
        if crop_key in cache and (not overlay or "overlay" in cache):
            return {"crop": cache[crop_key], "overlay": cache.get("overlay")}
        image = self._decode(r, entry)
        skeletons = []
        operator_px = None
        for body in entry.bodies:
            px = _pixels(body, r.calibration)
            if px is None:
                continue
            skeletons.append((px, np.asarray(body.tracked)))
            if body.id == operator_id or operator_px is None:
                operator_px = (px, np.asarray(body.tracked))
        if crop_key not in cache:
            img_h, img_w = image.shape[:2]
            window = None
            if operator_px is not None:
                try:
                    window = crop_window(*operator_px)
                except PreprocessError:
                    window = None  # no usable joint in this frame
            if window is None:
                window = fallback_window(img_w, img_h)
            cache[crop_key], _ = crop_person(image, window, width=width, height=height)
        if overlay and "overlay" not in cache:
            cache["overlay"] = draw_skeletons(image, skeletons)
        return {"crop": cache[crop_key], "overlay": cache.get("overlay")}

    def _decode(self, r: TickRequest, entry: FrameEntry) -> np.ndarray:
        try:
            image = decode_rgb(entry.rgb)
        except WireError as exc:
            # Counted once per frame; the frame then stands in as black pixels.
            if "bad" not in entry.cache:
                entry.cache["bad"] = True
                self.metrics.frames_dropped.labels(reason="bad_image").inc()
                log.warning("frame %s of %s/%s: %s", entry.seq, r.cell, r.camera, exc)
            return np.zeros((entry.rgb.height, entry.rgb.width, 3), np.uint8)
        self.metrics.images_decoded.labels(r.camera).inc()
        return image


def _find(bodies: tuple[Body, ...], body_id: str | None) -> Body | None:
    for body in bodies:
        if body.id == body_id:
            return body
    return None


def _prob(value: float) -> float:
    return float(np.clip(value, 0.0, 1.0))
