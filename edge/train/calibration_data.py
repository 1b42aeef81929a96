"""int8 calibration inputs from the synthetic cell, built exactly as the edge runtime builds them.

A ``SyntheticCell`` (two cameras, one robot, ``seed``) is sampled at ``n`` ticks
(``calibration_ticks``): round robin over P1's five actions, the k-th tick in the k // 5-th
segment of action k % 5 (segments in timeline order, none before ``FIRST_TICK_S``). Inside a
segment with a contact event (every robot-guiding segment, about a quarter of the others) the
tick falls 0.05-0.6 s after the contact starts, so the contact window holds it; otherwise at a
seeded time in the segment's second half. The camera is the first (from tick k % 2) that sees
the operator: a camera that sees nobody gets no model run at the edge either.

Frames and telemetry come straight from the source objects, no zenoh: ``cell.frame`` (the
JPEG the cell publishes, decoded with ``decode_rgb`` as the edge does; at 640x360 the edge
decodes at full size for every fusion variant), ``cell.body`` for skeleton-only history
frames, ``cell.telemetry.samples``. Histories are as long as the edge's ingest keeps them
(``history_needed``), read lazily: only the frames the sampler picks are rendered.

The model inputs go through the runtime's own functions:
``edge.pipeline.predictor.tick_fusion_input`` and ``tick_safety_input`` (Algorithm 1, crop,
skeleton normalisation, overlay; images uint8), ``edge.pipeline.contact.RobotBuffer`` and
``normalise_window`` (the float32 [W, 28] window), with the model-shaped parameters read
from the manifest as the edge reads them (``edge.inference.shapes``). Torch-free.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path

import numpy as np

from edge.errors import ConfigError
from edge.images import decode_rgb
from edge.inference.manifest import Manifest, TensorSpec
from edge.inference.shapes import ContactShape, FusionShape, SafetyShape
from edge.nets.registry import NetSpec
from edge.pipeline.contact import RobotBuffer, normalise_window
from edge.pipeline.predictor import tick_fusion_input, tick_safety_input
from edge.sampler import history_needed
from edge.sources.synthetic import FPS, SyntheticCell, camera_ids
from edge.sources.synthetic_motion import Segment
from edge.sources.synthetic_robot import RATE_HZ
from shared.vocab import Action, ContactType
from shared.wire import Body

__all__ = [
    "FIRST_TICK_S",
    "CellSet",
    "Tick",
    "calibration_ticks",
    "cell_set",
    "spec_manifest",
    "synthetic_cell",
    "synthetic_cell_inputs",
    "tick_inputs",
    "write_npz",
]

#: No tick before this: the longest contact window (W = 300 at 200 Hz) and the RGB history
#: of N = 15 (60 frames) are full by then.
FIRST_TICK_S = 2.0
_CAMERAS = 2
_MAX_SEGMENTS = 10_000  # five actions appear within a few dozen segments; this only bounds it
_ACTIONS = tuple(Action)


@dataclass(frozen=True)
class Tick:
    """One calibration tick: the newest camera frame's index (t = frame / FPS), the camera
    that sees the operator, and the ground truth at that time."""

    frame: int
    camera: int
    action: Action
    contact: ContactType

    @property
    def t(self) -> float:
        return self.frame / FPS


def synthetic_cell(seed: int) -> SyntheticCell:
    """The cell calibration samples: two cameras, one robot, endless."""
    return SyntheticCell(
        cell="calibration",
        cameras=camera_ids("cam", _CAMERAS),
        robot="robot",
        seed=seed,
        duration_s=None,
    )


def _tick_in(cell: SyntheticCell, seg: Segment, rng: np.random.Generator, k: int) -> Tick | None:
    telemetry = cell.telemetry
    if telemetry is None:
        raise ConfigError("calibration needs a synthetic cell with a robot")
    events = [e for e in telemetry.events_until(seg.end) if seg.start <= e.start < seg.end]
    if events:
        e = events[0]
        t = e.start + float(rng.uniform(0.05, min(0.6, e.end - e.start)))
    else:
        t = float(rng.uniform(seg.start + 0.5 * (seg.end - seg.start), seg.end))
    frame = int(t * FPS)
    t = frame / FPS
    if t < FIRST_TICK_S or not seg.start <= t < seg.end:
        return None
    for c in ((k + i) % _CAMERAS for i in range(_CAMERAS)):
        if cell.body(c, t) is not None:
            return Tick(frame, c, seg.action, telemetry.contact_at(t))
    return None


def calibration_ticks(cell: SyntheticCell, n: int, seed: int) -> list[Tick]:
    """``n`` ticks across ``cell``'s timeline, every action in turn (module doc)."""
    if n < 1:
        raise ConfigError(f"calibration needs at least 1 tick, got {n}")
    rng = np.random.default_rng([seed, 7])  # its own stream: the cell's are untouched
    per_action = -(-n // len(_ACTIONS))
    found: dict[Action, list[Tick]] = {a: [] for a in _ACTIONS}
    t = 0.0
    for _ in range(_MAX_SEGMENTS):
        if all(len(v) >= per_action for v in found.values()):
            break
        seg = cell.timeline.segment_at(t)
        t = seg.end
        if len(found[seg.action]) < per_action:
            tick = _tick_in(cell, seg, rng, sum(map(len, found.values())))
            if tick is not None:
                found[seg.action].append(tick)
    else:
        raise ConfigError(f"no {per_action} ticks per action in {_MAX_SEGMENTS} segments")
    return [found[a][j] for j in range(per_action) for a in _ACTIONS][:n]


class _History:
    """The ``length`` frames of one camera up to ``last`` (oldest first), as the edge's
    ingest holds them: ``images`` decodes a frame on first access, ``bodies`` per frame."""

    def __init__(self, cell: SyntheticCell, camera: int, last: int, length: int) -> None:
        self._cell, self._camera = cell, camera
        self._first = max(0, last - length + 1)
        self._count = last - self._first + 1
        self._images: dict[int, np.ndarray] = {}
        self._bodies: dict[int, tuple[Body, ...]] = {}
        self.images = _Lazy(self._count, self._image)
        self.bodies = _Lazy(self._count, self._body)

    def _image(self, i: int) -> np.ndarray:
        if i not in self._images:
            frame = self._cell.frame(self._camera, (self._first + i) / FPS)
            self._images[i] = decode_rgb(frame.rgb)
        return self._images[i]

    def _body(self, i: int) -> tuple[Body, ...]:
        if i not in self._bodies:
            body = self._cell.body(self._camera, (self._first + i) / FPS)
            self._bodies[i] = (body,) if body is not None else ()
        return self._bodies[i]


class _Lazy(Sequence):
    """A sequence of ``count`` items made by ``get(i)`` when indexed (ints only, as the
    runtime's input builders index)."""

    def __init__(self, count: int, get) -> None:
        self._count, self._get = count, get

    def __len__(self) -> int:
        return self._count

    def __getitem__(self, i):
        if not -self._count <= i < self._count:
            raise IndexError(i)
        return self._get(i % self._count)


def _fusion(cell: SyntheticCell, tick: Tick, m: Manifest) -> dict[str, np.ndarray]:
    f = FusionShape.of(m)
    rgb = _History(cell, tick.camera, tick.frame, history_needed(f.frames))
    skeletons = _History(cell, tick.camera, tick.frame, history_needed(f.skeleton_frames))
    out = tick_fusion_input(
        rgb.images,
        rgb.bodies,
        skeletons.bodies,
        frames=f.frames,
        skeleton_frames=f.skeleton_frames,
        persons=f.persons,
        size=(f.height, f.width),
        calibration=cell.cameras[tick.camera].calibration,
    )
    return {"rgb": out.rgb, "skeleton": out.skeleton}


def _safety(cell: SyntheticCell, tick: Tick, m: Manifest) -> dict[str, np.ndarray]:
    s = SafetyShape.of(m)
    history = _History(cell, tick.camera, tick.frame, s.frames)
    frames = tick_safety_input(
        history.images,
        history.bodies,
        frames=s.frames,
        size=(s.height, s.width),
        calibration=cell.cameras[tick.camera].calibration,
    )
    return {"frames": frames}


def _contact(cell: SyntheticCell, tick: Tick, m: Manifest) -> dict[str, np.ndarray]:
    if cell.telemetry is None:
        raise ConfigError("calibration needs a synthetic cell with a robot")
    shape = ContactShape.of(m)
    window = shape.window
    newest = tick.frame * int(RATE_HZ) // int(FPS)  # the last sample at or before the tick
    if newest + 1 < window:
        raise ConfigError(f"tick at {tick.t:.2f} s has fewer than W={window} samples before it")
    buffer = RobotBuffer(window, np.zeros(7, np.float32))
    buffer.append(cell.telemetry.samples(newest - window + 1, window))
    rows, _, _ = buffer.take(window)
    if rows is None:
        raise ConfigError(f"the telemetry buffer holds fewer than W={window} samples")
    return {"window": normalise_window(rows, shape.mean, shape.std)}


_BUILDERS = {"fusion": _fusion, "safety": _safety, "contact": _contact}


def spec_manifest(spec: NetSpec) -> Manifest:
    """The manifest ``spec`` would be exported with (its preprocessing, inputs and labels;
    no ONNX file): what the edge would read its model-shaped parameters from."""
    example = spec.example_inputs(batch=1)
    return Manifest(
        name=spec.name,
        variant=spec.variant,
        architecture_version=spec.architecture_version,
        inputs=[
            TensorSpec(name=k, shape=["B", *v.shape[1:]], dtype=str(v.numpy().dtype))
            for k, v in example.items()
        ],
        outputs=[],
        labels=spec.entry.labels,
        preprocessing=spec.preprocessing(),
        onnx_file="(not exported)",
        onnx_sha256="",
        opset=0,
        created_at=datetime.now(UTC),
    )


def _as_manifest(model_name: str, manifest_or_spec: Manifest | NetSpec) -> Manifest:
    """The manifest whose preprocessing is fed; a NetSpec stands for its unexported manifest."""
    if isinstance(manifest_or_spec, Manifest):
        manifest = manifest_or_spec
    else:
        manifest = spec_manifest(manifest_or_spec)
    if manifest.name != model_name or model_name not in _BUILDERS:
        raise ConfigError(
            f"calibration inputs for model {model_name!r} asked with a manifest of "
            f"{manifest.name!r}; expected one of {sorted(_BUILDERS)} and matching names"
        )
    return manifest


def tick_inputs(cell: SyntheticCell, tick: Tick, manifest: Manifest) -> dict[str, np.ndarray]:
    """One sample (no batch axis) per input of ``manifest``'s model at ``tick``."""
    return _BUILDERS[manifest.name](cell, tick, manifest)


@dataclass(frozen=True)
class CellSet:
    """A calibration set: ``inputs`` [n, *per-sample shape] of each input's dtype and the
    ticks it is made of."""

    inputs: dict[str, np.ndarray]
    ticks: tuple[Tick, ...]
    seed: int

    @property
    def source(self) -> str:
        actions = len({t.action for t in self.ticks})
        contacts = sum(t.contact is not ContactType.NO_CONTACT for t in self.ticks)
        return (
            f"synthetic cell seed {self.seed}, {len(self.ticks)} ticks "
            f"({actions} actions, {contacts} during a contact)"
        )


def cell_set(model_name: str, manifest_or_spec: Manifest | NetSpec, n: int, seed: int) -> CellSet:
    """``n`` ticks of the seed's synthetic cell as ``model_name``'s inputs, checked against
    the manifest's input shapes (``ConfigError`` naming both on a mismatch)."""
    manifest = _as_manifest(model_name, manifest_or_spec)
    cell = synthetic_cell(seed)
    ticks = calibration_ticks(cell, n, seed)
    samples = [tick_inputs(cell, tick, manifest) for tick in ticks]
    inputs = {spec.name: np.stack([s[spec.name] for s in samples]) for spec in manifest.inputs}
    for spec in manifest.inputs:
        built = inputs[spec.name]
        if list(built.shape[1:]) != list(spec.shape[1:]) or built.dtype != np.dtype(spec.dtype):
            raise ConfigError(
                f"{manifest.name}/{manifest.variant}: the edge builds {spec.name!r} as "
                f"{built.dtype} {list(built.shape[1:])}, the manifest says {spec.dtype} "
                f"{spec.shape[1:]}"
            )
    return CellSet(inputs=inputs, ticks=tuple(ticks), seed=seed)


def synthetic_cell_inputs(
    model_name: str, manifest_or_spec: Manifest | NetSpec, n: int, seed: int
) -> dict[str, np.ndarray]:
    """``n`` samples per input name of ``model_name`` (fusion: rgb, skeleton; safety: frames;
    contact: window) from the seed's synthetic cell, [n, *per-sample shape] of each input's
    dtype (uint8 images, float32 skeleton and window)."""
    return cell_set(model_name, manifest_or_spec, n, seed).inputs


def write_npz(path: Path, inputs: dict[str, np.ndarray]) -> Path:
    """Write ``inputs`` as the ``.npz`` that ``hrc export --int8 --calibration`` reads."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("wb") as fh:
        np.savez(fh, **inputs)
    return path
