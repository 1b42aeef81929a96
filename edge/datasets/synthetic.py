"""Recordings of the synthetic cell (``edge.sources.synthetic``) in the twin's format, and a
small dataset of them with an ``index.json`` like ``hrc twin dataset`` writes.

For tests and smoke runs of the training code where no twin recordings exist; never the
data the shipped models learn from. The wire messages are exactly what the cell publishes
(``shared.wire`` payloads, seqs numbered per key from 0, times from 0); the labels follow
the twin's labels schema: a frame carries the timeline's action (``action_id`` = its segment) and a
**stand-in** safety state (the synthetic cell has no geometry for P2's states: ``fail``
without a body, else by action: guiding -> ``interaction``, leaving -> ``observation``,
station changing -> ``passing``, otherwise none); a telemetry batch carries the contact of
its last sample and the contact's onset.
"""

from __future__ import annotations

import json
from pathlib import Path

from edge.datasets.index import seed_ranges
from edge.datasets.recording import Label, RecordingWriter
from edge.inference.manifest import sha256_file
from edge.sources.synthetic import SyntheticCell, camera_ids
from shared.calibration import Calibration
from shared.vocab import Action, ContactType, SafetyState
from shared.wire import Frame, JointSamples, encode_calibration, encode_frame, encode_joints

__all__ = ["STAND_IN_SAFETY", "write_synthetic_dataset", "write_synthetic_recording"]

STAND_IN_SAFETY: dict[Action, SafetyState | None] = {
    Action.ROBOT_GUIDING: SafetyState.INTERACTION,
    Action.ROBOT_LEAVING: SafetyState.OBSERVATION,
    Action.STATION_CHANGING: SafetyState.PASSING,
    Action.PART_PICKING: None,
    Action.BRACKET_FIXING: None,
}


def write_synthetic_recording(
    path: str | Path,
    *,
    seed: int,
    duration_s: float,
    cameras: int = 2,
    size: tuple[int, int] = (320, 180),
    cell: str = "synthetic",
) -> Path:
    """Record ``duration_s`` of the seed's synthetic cell (``cameras`` cameras, one robot)."""
    path = Path(path)
    source = SyntheticCell(
        cell=cell,
        cameras=camera_ids("cam", cameras) if cameras else [],
        robot="robot",
        seed=seed,
        duration_s=duration_s,
        size=size,
    )
    telemetry = source.telemetry
    assert telemetry is not None  # a robot was asked for
    subject = f"S{seed:05d}"
    seqs: dict[str, int] = {}
    meta = {
        "cell": cell,
        "seed": str(seed),
        "subject": subject,
        "scenario": "synthetic",
        "source": "synthetic",
    }
    with RecordingWriter(path, cell=cell, metadata=meta) as rec:
        for item in source.schedule():
            seq = seqs.get(item.key, 0)
            message = item.message
            if isinstance(message, Calibration):
                rec.write_wire(item.key, item.at, encode_calibration(message))
                continue
            seqs[item.key] = seq + 1
            if isinstance(message, Frame):
                frame = Frame(
                    seq=seq,
                    t=message.t,
                    rgb=message.rgb,
                    bodies=message.bodies,
                    depth=message.depth,
                    calibration_id=message.calibration_id,
                )
                rec.write_wire(item.key, frame.t, encode_frame(frame))
                segment = source.timeline.segment_at(frame.t)
                index = source.timeline.segments.index(segment)
                safety = STAND_IN_SAFETY[segment.action] if frame.bodies else SafetyState.FAIL
                rec.write_label(
                    Label(
                        item.key,
                        seq,
                        frame.t,
                        subject,
                        action=segment.action.value,
                        action_id=index,
                        safety=safety,
                    )
                )
            elif isinstance(message, JointSamples):
                samples = JointSamples(
                    seq=seq,
                    t=message.t,
                    tau_j=message.tau_j,
                    tau_ext=message.tau_ext,
                    q=message.q,
                    dq=message.dq,
                )
                t = float(samples.t[-1])
                rec.write_wire(item.key, t, encode_joints(samples))
                contact = telemetry.contact_at(t)
                onset = None
                if contact is not ContactType.NO_CONTACT:
                    onset = next(
                        e.start for e in telemetry.events_until(t) if e.start <= t <= e.end
                    )
                rec.write_label(
                    Label(item.key, seq, t, subject, contact=contact, contact_onset=onset)
                )
    return path


def _split(seeds: list[int], seed: int) -> str:
    k = seeds.index(seed)
    train = round(0.7 * len(seeds))
    validation = train + max(round(0.15 * len(seeds)), 1 if len(seeds) > 2 else 0)
    return "train" if k < train else ("validation" if k < validation else "test")


def write_synthetic_dataset(
    out: str | Path,
    seeds: list[int],
    *,
    duration_s: float,
    cameras: int = 2,
    size: tuple[int, int] = (320, 180),
) -> Path:
    """One recording per seed in ``out`` and its ``index.json`` (cross-subject splits by
    seed order 70/15/15 %, the twin's rule; one view, so cross-view is all ``train``)."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    recordings = []
    for seed in seeds:
        name = f"s{seed:05d}_synthetic_v0.mcap"
        write_synthetic_recording(
            out / name, seed=seed, duration_s=duration_s, cameras=cameras, size=size
        )
        recordings.append(
            {
                "file": name,
                "sha256": sha256_file(out / name),
                "seed": seed,
                "subject": f"S{seed:05d}",
                "view": 0,
                "cameras": camera_ids("cam", cameras),
                "scenario": "synthetic",
                "duration": duration_s,
                "split": {"cross_subject": _split(seeds, seed), "cross_view": "train"},
            }
        )
    index = {
        "format": 1,
        "source": "synthetic cell (edge.datasets.synthetic): tests and smoke runs only",
        "subjects": seed_ranges(seeds),
        "recordings": recordings,
    }
    path = out / "index.json"
    path.write_text(json.dumps(index, indent=1) + "\n")
    return path
