"""One camera tick -> one ``Prediction``: sampler, pre-processing, fusion + safety, contact.

For each due camera (``edge.pipeline.ingest.TickRequest``):

1. Algorithm 1 (``edge.sampler.select_indices``) picks N of the RGB history and N_s of the
   skeleton history (15 and 50 for the ``full`` fusion model; every size comes from the
   loaded manifests, ``ModelSet.shapes``), on the same tick (DESIGN.md section 5).
2. The model inputs come from ``edge.preprocess.clips``: ``fusion_input`` (the skeleton
   clip float32 [3, N_s, 25, M] with NTU normalisation and bodies ranked by motion; each
   sampled frame cropped around slot 0, "the operator", with P1's alpha = 2 window,
   resized to the fusion model's size, uint8 [3, N, H, W]) and ``safety_clip`` (the newest
   3 frames, 320x180, every skeleton drawn on, uint8 [3, 3, 180, 320]). Images stay uint8:
   the models normalise them in their graphs. Colour pixels of joints come from the frame
   or from the calibration.
3. Only the frames those builders index are decoded (``_DecodedHistory``), through a small
   LRU, so a frame sampled again at the next tick is not decoded again; frames much larger
   than the models need are decoded at 1/2, 1/4 or 1/8 size (``reduction``; JPEG scales in
   the DCT domain, 3-4x faster than a full 1080p decode), their joints' pixels scaled alike.
4. Cameras due together run as one batch per model (fusion, safety).
5. The prediction: top action and safety state with their probabilities, the latest
   contact result of the cell's robot(s) with P2 eq. (1) beside it, the operator's SpineBase
   in world coordinates through the camera's calibration (null without calibration), and
   ``models``: the ``ModelRef`` (name, manifest build, sha256 prefix of the loaded file) of
   each network whose output it carries, fixed when the models were loaded.

No body in the newest frame: the camera cannot see the operator, which is P2's ``fail``
state (blind spot or occlusion). The prediction says safety ``fail`` (confidence 1, a rule,
not the model) and action null, and the models are not run for that camera. The cloud
ignores one camera's ``fail`` while a camera allowed to take over for it sees the cell,
holds the robot otherwise and stops it when no camera sees the cell (docs/cloud.md, step
3); the guard hears every tick's verdict too (``GuardLoop.camera_verdict``): failing toward
stopping, never toward motion (DESIGN.md section 9).

Prediction ids are ``{edge}:{boot}.{nonce}:{cell}:{camera}:{tick}``: fixed once built, so a
retry sends the same id (the cloud dedups); ``boot`` (persisted in the spool, bumped at every
start) orders runs for a human, and ``nonce`` (random per run, 8 hex digits) keeps ids unique
when the spool was wiped (boot starts again at 1) or two boxes share an ``edge_id``, so the
cloud never drops a new prediction as a duplicate of an old one.
"""

from __future__ import annotations

import collections
import dataclasses
import hashlib
import logging
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from datetime import UTC, datetime

import numpy as np

from edge.errors import EdgeError, PreprocessError
from edge.images import decode_rgb
from edge.inference.models import ModelSet
from edge.inference.shapes import ModelShapes
from edge.metrics import EdgeMetrics
from edge.model_contract import SAFETY_FRAMES, SAFETY_HEIGHT, SAFETY_WIDTH
from edge.pipeline.contact import ContactMonitor, ContactReading
from edge.pipeline.ingest import FrameEntry, TickRequest
from edge.pipeline.live import LiveCapture, TickView
from edge.preprocess.clips import FusionInput, fusion_input, safety_clip
from edge.preprocess.projection import operator_position
from edge.sampler import select_indices
from shared.calibration import Calibration
from shared.errors import HrcError
from shared.messages import ActionEstimate, Prediction, SafetyEstimate, Separation
from shared.vocab import Action, SafetyState
from shared.wire import Body, WireError

__all__ = [
    "InputBuilder",
    "Predictor",
    "PreparedBatch",
    "PreparedTick",
    "prediction_id",
    "tick_fusion_input",
    "tick_safety_input",
]

log = logging.getLogger(__name__)
_MAX_ID = 128
_FAIL = SafetyEstimate(label=SafetyState.FAIL, confidence=1.0)


def prediction_id(edge: str, boot: int, cell: str, camera: str, tick: int, nonce: str = "") -> str:
    """The idempotency key of one tick's prediction (see the module doc)."""
    run = f"{boot}.{nonce}" if nonce else str(boot)
    pid = f"{edge}:{run}:{cell}:{camera}:{tick}"
    if len(pid) <= _MAX_ID:
        return pid
    # Ids are at most 64 characters each, so only extreme names get here: keep it unique.
    digest = hashlib.sha256(f"{cell}/{camera}".encode()).hexdigest()[:16]
    return f"{edge}:{run}:{digest}:{tick}"


@dataclass
class PreparedTick:
    """One tick's model inputs as the edge feeds them (None where the models do not run:
    nobody in the newest frame)."""

    request: TickRequest
    rgb: np.ndarray | None = None  # uint8 [3, N, H, W]
    skeleton: np.ndarray | None = None  # float32 [3, N_s, 25, M]
    safety: np.ndarray | None = None  # uint8 [3, 3, 180, 320]
    operator: Body | None = None
    fusion: FusionInput | None = None


@dataclass
class PreparedBatch:
    """The ticks of one take, prepared (``Predictor.prepare``) and waiting for the models."""

    ticks: list[PreparedTick]
    prepare_s: float = 0.0  # seconds the prepare stage spent on them

    @property
    def cameras(self) -> list[str]:
        return [p.request.camera for p in self.ticks]


class InputBuilder:
    """A tick's model inputs from its ``TickRequest``: the frames the sampler picks decoded
    (LRU per camera, reduced when large), crops, skeleton clip and the safety overlay. The
    one path the predictor and training (``edge.datasets``) take. Not thread-safe."""

    def __init__(
        self,
        shapes: ModelShapes,
        metrics: EdgeMetrics,
        *,
        decoded_cache: int | None = None,
        decode_reduce: int | None = None,
    ) -> None:
        self.shapes = shapes
        self.metrics = metrics
        self.decode_reduce = decode_reduce
        # Per camera: enough for one tick's frames (N sampled + the newest for safety).
        self.decoded_cache = decoded_cache or shapes.fusion.frames + shapes.safety.frames
        self._decoded: dict[tuple[str, str], collections.OrderedDict[int, FrameEntry]] = {}

    def reduction(self, entry: FrameEntry) -> int:
        """Decode frames at 1/f of their size when they are much larger than the models need:
        the largest f in 1, 2, 4, 8 that keeps the image at least four fusion crops high (a
        person a quarter of the frame high keeps full resolution) and at least the safety
        input high. A fixed ``decode_reduce`` overrides it (1: always full size)."""
        w, h = entry.rgb.width, entry.rgb.height
        if self.decode_reduce is not None:
            f = self.decode_reduce
        else:
            need = max(4 * self.shapes.fusion.height, self.shapes.safety.height)
            f = next((f for f in (8, 4, 2) if h // f >= need), 1)
        while f > 1 and min(w, h) < 8 * f:
            f //= 2
        return f

    def forget(self, cell: str, camera: str) -> None:
        """Drop a camera's decoded frames (its slot expired)."""
        self._decoded.pop((cell, camera), None)

    def _bodies_at_scale(self, entry: FrameEntry) -> tuple[Body, ...]:
        """The frame's bodies with their colour pixels in the reduced image's coordinates."""
        f = self.reduction(entry)
        if f == 1 or not any(b.pixels is not None for b in entry.bodies):
            return entry.bodies
        key = ("bodies", f)
        if key not in entry.cache:
            entry.cache[key] = tuple(
                b
                if b.pixels is None
                else dataclasses.replace(b, pixels=(np.asarray(b.pixels) + 0.5) / f - 0.5)
                for b in entry.bodies
            )
        return entry.cache[key]

    def prepare(self, r: TickRequest, *, safety: bool = True) -> PreparedTick:
        """The inputs of one tick (``safety=False`` skips the safety clip, for callers that
        only need the fusion input). ``PreprocessError`` when a frame cannot be used."""
        prepared = PreparedTick(request=r)
        if not r.frames[-1].bodies:
            return prepared  # nobody in view: safety fail, no model run (module doc)
        _check_joints(r.skeletons)  # every frame's bodies: the RGB history is a suffix
        started = time.perf_counter()
        f, s = self.shapes.fusion, self.shapes.safety
        images = _DecodedHistory(r, self)
        bodies = [self._bodies_at_scale(entry) for entry in r.frames]
        fusion = tick_fusion_input(
            images,
            bodies,
            r.skeletons,
            frames=f.frames,
            skeleton_frames=f.skeleton_frames,
            persons=f.persons,
            size=(f.height, f.width),
            calibration=r.calibration,
        )
        if safety:
            prepared.safety = tick_safety_input(
                images, bodies, frames=s.frames, size=(s.height, s.width), calibration=r.calibration
            )
        prepared.rgb, prepared.skeleton = fusion.rgb, fusion.skeleton
        prepared.fusion = fusion
        operator_id = fusion.body_ids[0] if fusion.body_ids else None
        prepared.operator = _find(r.frames[-1].bodies, operator_id) or r.frames[-1].bodies[0]
        self.metrics.preprocess_seconds.observe(time.perf_counter() - started)
        return prepared


class Predictor:
    """Turns due ticks into predictions. ``run`` (or ``prepare`` and ``forget``) on one
    thread, ``infer`` on one thread, that one or another (see ``run``)."""

    def __init__(
        self,
        models: ModelSet,
        *,
        contact: ContactMonitor | None,
        metrics: EdgeMetrics,
        edge_id: str,
        boot: int,
        nonce: str = "",
        decoded_cache: int | None = None,
        decode_reduce: int | None = None,
        live: LiveCapture | None = None,
        separation: Callable[[str], Separation | None] | None = None,
        on_models: Callable[[int, float], None] | None = None,
    ) -> None:
        self.models = models
        #: Told (videos, model seconds) of every batch the models ran (``edge.pipeline.keepup``).
        self.on_models = on_models
        #: The live view's capture; None (the default) records nothing.
        self.live = live
        #: The cell's separation now (the guard's monitor, ``edge.pipeline.guard``); None: the
        #: predictions carry none.
        self.separation = separation
        self.inputs = InputBuilder(
            models.shapes, metrics, decoded_cache=decoded_cache, decode_reduce=decode_reduce
        )
        self.contact = contact
        self.metrics = metrics
        self.edge_id = edge_id
        self.boot = boot
        self.nonce = nonce
        self._actions = list(Action)
        self._states = list(SafetyState)
        # Provenance, fixed at load: the contact result comes from the monitor's model.
        self._fusion_ref = models.fusion.ref
        self._safety_ref = models.safety.ref
        self._contact_ref = contact.model.ref if contact is not None else None

    def forget(self, cell: str, camera: str) -> None:
        """Drop a camera's decoded frames (its slot expired)."""
        self.inputs.forget(cell, camera)

    # --- the tick ------------------------------------------------------------------------------
    def run(self, requests: list[TickRequest]) -> list[Prediction]:
        """``infer(prepare(requests))``: one prediction per request, in request order; never
        raises for one camera's data.

        Bad numbers never become labels (DESIGN.md section 9): a camera whose pre-processing
        fails (an undecodable image, joints beyond ``MAX_JOINT_M``, any error building its
        inputs) or whose model outputs are not finite gets an explicit ``fail`` prediction
        (safety ``fail`` with confidence 1, action null), counted as
        ``tick_errors{reason}`` (``preprocess``, ``non_finite``); the other cameras of the
        batch keep theirs. A model call that raises fails every camera of that batch
        (``tick_errors{reason="model"}``).

        The two halves may run on two threads (``edge.service.runtime``, pipeline depth >= 1):
        ``prepare`` only on one (it owns the decode LRU), ``infer`` only on another."""
        return self.infer(self.prepare(requests))

    def prepare(self, requests: list[TickRequest]) -> PreparedBatch:
        """Stage 1 of a tick: every request's inputs (decode, crops, skeleton clip, safety
        clip), or an explicit ``fail`` for a camera whose inputs cannot be built."""
        started = time.perf_counter()
        ticks = [self._prepare_or_fail(r) for r in requests]
        return PreparedBatch(ticks, time.perf_counter() - started)

    def infer(self, batch: PreparedBatch) -> list[Prediction]:
        """Stage 2 of a tick: one call per model for the batch, then the predictions (in the
        batch's order)."""
        started = time.perf_counter()
        prepared = batch.ticks
        seen = [p for p in prepared if p.rgb is not None]
        actions: list[ActionEstimate | None] = [None] * len(prepared)
        states: list[SafetyEstimate] = [_FAIL] * len(prepared)
        probs: list[tuple[np.ndarray, np.ndarray] | None] = [None] * len(prepared)
        if seen:
            models_started = time.perf_counter()
            try:
                fusion = self._timed(
                    "fusion",
                    lambda: self.models.fusion.run(
                        rgb=np.stack([p.rgb for p in seen]),
                        skeleton=np.stack([p.skeleton for p in seen]),
                    ),
                )
                safety = self._timed(
                    "safety",
                    lambda: self.models.safety.run(frames=np.stack([p.safety for p in seen])),
                )
            except EdgeError as exc:
                self.metrics.tick_errors.labels(reason="model").inc(len(seen))
                log.error("models failed for %s: %s", [p.request.camera for p in seen], exc)
                seen = []
            else:
                if self.on_models is not None:
                    self.on_models(len(seen), time.perf_counter() - models_started)
            rows = {id(p): i for i, p in enumerate(seen)}
            for k, p in enumerate(prepared):
                i = rows.get(id(p))
                if i is None:
                    continue
                if not (np.isfinite(fusion[i]).all() and np.isfinite(safety[i]).all()):
                    self.metrics.tick_errors.labels(reason="non_finite").inc()
                    log.error(
                        "tick %d of %s: non-finite model outputs", p.request.tick, p.request.camera
                    )
                    continue
                a, s = int(np.argmax(fusion[i])), int(np.argmax(safety[i]))
                probs[k] = (fusion[i], safety[i])
                actions[k] = ActionEstimate(label=self._actions[a], confidence=_prob(fusion[i][a]))
                states[k] = SafetyEstimate(label=self._states[s], confidence=_prob(safety[i][s]))
        out = [self._prediction(p, actions[k], states[k]) for k, p in enumerate(prepared)]
        # The tick's own work (both stages), not the time it waited between them.
        self.metrics.tick_seconds.observe(batch.prepare_s + time.perf_counter() - started)
        if self.live is not None:
            for p, prediction, pair in zip(prepared, out, probs, strict=True):
                self.live.record_tick(_tick_view(p, prediction, pair))
        return out

    def _prepare_or_fail(self, r: TickRequest) -> PreparedTick:
        """The camera's model inputs, or no inputs (an explicit ``fail``) when they cannot be
        built; a bug is logged with its trace, and still only fails this camera."""
        try:
            return self._prepare(r)
        except (HrcError, ValueError) as exc:
            self.metrics.tick_errors.labels(reason="preprocess").inc()
            log.error("tick %d of %s/%s: fail: %s", r.tick, r.cell, r.camera, exc)
        except Exception:
            self.metrics.tick_errors.labels(reason="preprocess").inc()
            log.exception("tick %d of %s/%s: fail: pre-processing raised", r.tick, r.cell, r.camera)
        return PreparedTick(request=r)

    def _timed(self, model: str, call: Callable[[], np.ndarray]) -> np.ndarray:
        started = time.perf_counter()
        try:
            return call()
        finally:
            self.metrics.inference_seconds.labels(model=model).observe(
                time.perf_counter() - started
            )

    def _prediction(
        self, p: PreparedTick, action: ActionEstimate | None, safety: SafetyEstimate
    ) -> Prediction:
        r = p.request
        newest = r.frames[-1]
        contact = ContactReading.no_telemetry()
        if self.contact is not None:
            contact = self.contact.latest(r.cell)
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
        # Only the networks that gave this prediction's outputs: no body or bad outputs mean
        # no fusion/safety (fail is then a rule), an unknown contact means no contact model.
        models = []
        if action is not None:
            models += [self._fusion_ref, self._safety_ref]
        if contact.estimate is not None and self._contact_ref is not None:
            models.append(self._contact_ref)
        return Prediction(
            id=prediction_id(self.edge_id, self.boot, r.cell, r.camera, r.tick, self.nonce),
            cell_id=r.cell,
            camera_id=r.camera,
            edge_id=self.edge_id,
            captured_at=datetime.fromtimestamp(newest.t, UTC),
            action=action,
            safety=safety,
            contact=contact.estimate,
            contact_unknown=contact.unknown,
            operator_position=position,
            contact_threshold=contact.threshold,
            models=models,
            separation=self._separation(r.cell),
        )

    def _separation(self, cell: str) -> Separation | None:
        if self.separation is None:
            return None
        try:
            return self.separation(cell)
        except Exception:  # the prediction goes out without it; the guard channel has its own
            log.exception("separation of %s for the prediction failed", cell)
            return None

    # --- pre-processing (InputBuilder) ------------------------------------------------------
    def reduction(self, entry: FrameEntry) -> int:
        return self.inputs.reduction(entry)

    def _prepare(self, r: TickRequest) -> PreparedTick:
        return self.inputs.prepare(r)


def tick_fusion_input(
    images: Sequence[np.ndarray],
    bodies: Sequence[Sequence[Body]],
    skeletons: Sequence[Sequence[Body]],
    *,
    frames: int,
    skeleton_frames: int,
    persons: int,
    size: tuple[int, int],
    calibration: Calibration | None,
) -> FusionInput:
    """The fusion input of one tick: Algorithm 1 picks ``frames`` (N) of the RGB history and
    ``skeleton_frames`` (N_s) of the skeleton history, then ``fusion_input`` crops (``size``
    is (height, width)) and builds the skeleton clip of ``persons`` (M) bodies: ``rgb`` uint8
    [3, N, H, W] (the model normalises it), ``skeleton`` float32 [3, N_s, 25, M] (NTU
    normalisation). The one path the predictor, int8 calibration
    (``edge.train.calibration_data``) and training take."""
    height, width = size
    return fusion_input(
        images,
        bodies,
        skeletons,
        rgb_indices=select_indices(len(images), frames),
        skeleton_indices=select_indices(len(skeletons), skeleton_frames),
        width=width,
        height=height,
        calibration=calibration,
        persons=persons,
    )


def tick_safety_input(
    images: Sequence[np.ndarray],
    bodies: Sequence[Sequence[Body]],
    *,
    frames: int = SAFETY_FRAMES,
    size: tuple[int, int] = (SAFETY_HEIGHT, SAFETY_WIDTH),
    calibration: Calibration | None,
) -> np.ndarray:
    """The safety input of one tick: the newest ``frames`` frames of the history (the oldest
    repeated while fewer exist), resized to ``size`` (height, width), skeletons drawn on:
    uint8 ``[3, frames, height, width]`` (P2: [3, 3, 180, 320]; the model normalises it)."""
    newest = list(range(len(images)))[-frames:]
    newest = [newest[0]] * (frames - len(newest)) + newest  # warm-up: repeat
    return safety_clip(
        [images[i] for i in newest],
        [bodies[i] for i in newest],
        calibration=calibration,
        width=size[1],
        height=size[0],
    )


class _DecodedHistory(Sequence[np.ndarray]):
    """A camera's RGB history as pixels, decoded on first access (only the sampled frames
    are). Decoded pixels stay on the frame while it is in its camera's LRU of
    ``decoded_cache`` frames (default N + 3, one tick's worth), so a frame sampled again at
    the next tick is not decoded twice; the LRU bounds the memory (a 1080p frame is 6 MB).
    A frame that cannot be decoded is counted once (``frames_dropped{reason="bad_image"}``)
    and raises ``PreprocessError``: the camera's tick is a ``fail``, never a guess from a
    black image."""

    def __init__(self, request: TickRequest, builder: InputBuilder) -> None:
        self._r = request
        self._p = builder

    def __len__(self) -> int:
        return len(self._r.frames)

    def __getitem__(self, index):  # ints only, as the builders use
        entry: FrameEntry = self._r.frames[index]
        lru = self._p._decoded.setdefault((self._r.cell, self._r.camera), collections.OrderedDict())
        pixels = entry.cache.get("pixels")
        if pixels is not None:
            lru.move_to_end(id(entry))
            return pixels
        pixels = entry.cache["pixels"] = self._decode(entry)
        lru[id(entry)] = entry  # the LRU holds the entry, so its id stays unique meanwhile
        while len(lru) > self._p.decoded_cache:
            _, old = lru.popitem(last=False)
            old.cache.pop("pixels", None)
        return pixels

    def _decode(self, entry: FrameEntry) -> np.ndarray:
        r, metrics = self._r, self._p.metrics
        try:
            image = decode_rgb(entry.rgb, self._p.reduction(entry))
        except WireError as exc:
            if "bad" not in entry.cache:
                entry.cache["bad"] = True
                metrics.frames_dropped.labels(reason="bad_image").inc()
                log.warning("frame %s of %s/%s: %s", entry.seq, r.cell, r.camera, exc)
            raise PreprocessError(f"frame {entry.seq}: undecodable image: {exc}") from exc
        metrics.images_decoded.labels(r.camera).inc()
        return image


def _tick_view(
    p: PreparedTick, prediction: Prediction, probs: tuple[np.ndarray, np.ndarray] | None
) -> TickView:
    """References to what the tick made, for the live view (no pixel is copied here)."""
    r, fusion = p.request, p.fusion
    picked = fusion.rgb_indices if fusion is not None else ()
    return TickView(
        cell=r.cell,
        camera=r.camera,
        tick=r.tick,
        at=time.monotonic(),
        history=len(r.frames),
        picked_seqs=tuple(r.frames[i].seq for i in picked),
        picked_indices=picked,
        skeleton_history=len(r.skeletons),
        skeleton_indices=fusion.skeleton_indices if fusion is not None else (),
        crops=p.rgb,
        safety=p.safety,
        body_ids=fusion.body_ids if fusion is not None else (),
        action_probs=None if probs is None else probs[0],
        safety_probs=None if probs is None else probs[1],
        prediction=prediction,
    )


#: Metres: a joint farther than this from the camera is not a person in a factory cell
#: (depth sensors reach about 10 m); such a skeleton is a sensor or encoding error.
MAX_JOINT_M = 20.0


def _check_joints(skeletons: Sequence[Sequence[Body]]) -> None:
    joints = [b.joints for bodies in skeletons for b in bodies]
    if joints:
        worst = float(np.abs(np.stack(joints)).max())
        if worst > MAX_JOINT_M:
            raise PreprocessError(f"a joint {worst:.1f} m from the camera (at most {MAX_JOINT_M})")


def _find(bodies: tuple[Body, ...], body_id: str | None) -> Body | None:
    for body in bodies:
        if body.id == body_id:
            return body
    return None


def _prob(value: float) -> float:
    return float(np.clip(value, 0.0, 1.0))
