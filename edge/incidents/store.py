"""The incident directory: one MCAP file per incident, a size cap and a retention.

A file is a twin-format recording (``edge.twin.recording``: profile ``hrc``, the ``hrc.twin``
metadata record naming the cell) without wire channels or labels, whose JSON channels (one
JSON Schema each, what Foxglove reads) are

- ``hrc/{cell}/guard``: the guard messages the edge published (``shared.guard``),
- ``hrc/{cell}/edge/{edge}/prediction``: its predictions (``shared.messages.Prediction``),
- ``hrc/{cell}/instruction``: the cloud's instructions for the cell as the uplink's ingest
  replies carried them (``shared.messages.Instruction``; each seq once),

log time = when the edge saw the message (Unix ns), and a metadata record ``hrc.incident``
(the trigger, its time, the window). Files are written as ``NAME.part`` and renamed, so a
listing never sees half a file. ``enforce`` removes files past the retention and then the
oldest until the directory is under its cap.
"""

from __future__ import annotations

import json
import shutil
import time
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from edge.errors import RecordingError
from edge.twin.recording import RecordingReader

__all__ = [
    "INCIDENT_METADATA",
    "IncidentInfo",
    "enforce",
    "incident_name",
    "list_incidents",
    "read_info",
    "resolve",
    "summary",
]

#: The metadata record of an incident file (str -> str, as MCAP requires).
INCIDENT_METADATA = "hrc.incident"
SUFFIX = ".mcap"
PART = ".part"
#: A ``.part`` file older than this is a write that died with its process.
_PART_STALE_S = 300.0


def incident_name(trigger_at: float, cell: str, trigger: str) -> str:
    """``20261222T160501.123Z_cell-1_guard.mcap``: sorts by time; the cell and what set it off."""
    stamp = datetime.fromtimestamp(trigger_at, UTC).strftime("%Y%m%dT%H%M%S.%f")[:-3]
    return f"{stamp}Z_{cell}_{trigger}{SUFFIX}"


@dataclass(frozen=True)
class IncidentInfo:
    """What ``hrc incidents list`` shows of one file (its ``hrc.incident`` record)."""

    path: Path
    cell: str
    edge_id: str
    trigger: str  # guard | instruction
    reason: str  # the triggering message's reason or command
    trigger_at: float  # Unix seconds
    start: float
    end: float
    truncated: bool  # ended by incidents_max_s / the byte bound / the edge stopping
    size: int

    @property
    def duration_s(self) -> float:
        return max(0.0, self.end - self.start)

    def to_json(self) -> dict[str, Any]:
        return {
            "file": self.path.name,
            "cell": self.cell,
            "edge_id": self.edge_id,
            "trigger": self.trigger,
            "reason": self.reason,
            "trigger_at": datetime.fromtimestamp(self.trigger_at, UTC).isoformat(),
            "duration_s": round(self.duration_s, 3),
            "truncated": self.truncated,
            "bytes": self.size,
        }


def read_info(path: Path) -> IncidentInfo:
    """The incident record of ``path``; ``RecordingError`` for a file that is not one."""
    with RecordingReader(path) as reader:
        record = reader.metadata.get(INCIDENT_METADATA)
        if record is None:
            raise RecordingError(f"{path}: not an incident file (no {INCIDENT_METADATA} record)")
        try:
            return IncidentInfo(
                path=path,
                cell=record["cell"],
                edge_id=record["edge_id"],
                trigger=record["trigger"],
                reason=record["reason"],
                trigger_at=float(record["trigger_at"]),
                start=float(record["start"]),
                end=float(record["end"]),
                truncated=record["truncated"] == "true",
                size=path.stat().st_size,
            )
        except (KeyError, ValueError) as exc:
            raise RecordingError(f"{path}: incident record {record!r:.200}: {exc}") from None


def list_incidents(
    directory: Path, newest: int | None = None
) -> tuple[list[IncidentInfo], list[str]]:
    """(incidents oldest first, the problems of files that could not be read); only the
    ``newest`` files (by name: the trigger's time) when given."""
    infos, problems = [], []
    if not directory.is_dir():
        return infos, problems
    paths = sorted(directory.glob(f"*{SUFFIX}"))
    for path in paths[-newest:] if newest else paths:
        try:
            infos.append(read_info(path))
        except (RecordingError, OSError) as exc:
            problems.append(str(exc))
    return infos, problems


def resolve(directory: Path, name: str) -> Path:
    """A file of ``directory`` by its name, a unique prefix of it, or a path;
    ``FileNotFoundError`` saying what is there otherwise."""
    given = Path(name)
    if given.is_file():
        return given
    matches = sorted(p for p in directory.glob(f"{name}*") if p.name.endswith(SUFFIX))
    if len(matches) == 1:
        return matches[0]
    if not matches:
        raise FileNotFoundError(f"no incident {name!r} in {directory} (hrc incidents list)")
    raise FileNotFoundError(
        f"{name!r} names {len(matches)} incidents in {directory}: "
        f"{', '.join(p.name for p in matches[:5])}"
    )


@dataclass(frozen=True)
class Removed:
    path: Path
    why: str  # age | size | part


def enforce(
    directory: Path, *, max_bytes: int, retention_s: float, now: float | None = None
) -> list[Removed]:
    """Remove the files older than ``retention_s`` (by modification time), then the oldest
    until the files take at most ``max_bytes``; stale ``.part`` files of a dead writer too."""
    now = time.time() if now is None else now
    removed: list[Removed] = []
    files = []
    for path in directory.glob("*"):
        try:
            stat = path.stat()
        except OSError:  # removed meanwhile
            continue
        if path.name.endswith(PART):
            if now - stat.st_mtime > _PART_STALE_S:
                path.unlink(missing_ok=True)
                removed.append(Removed(path, "part"))
        elif path.name.endswith(SUFFIX):
            files.append((stat.st_mtime, path.name, path, stat.st_size))
    files.sort()
    kept = []
    for mtime, _, path, size in files:
        if now - mtime > retention_s:
            path.unlink(missing_ok=True)
            removed.append(Removed(path, "age"))
        else:
            kept.append((path, size))
    total = sum(size for _, size in kept)
    for path, size in kept:
        if total <= max_bytes:
            break
        path.unlink(missing_ok=True)
        removed.append(Removed(path, "size"))
        total -= size
    return removed


def _describe(topic: str, data: bytes) -> str:
    """One line of a recorded message (``hrc incidents show``)."""
    try:
        obj = json.loads(data)
    except ValueError:
        return f"{len(data)} bytes (not JSON)"
    if topic.endswith("/guard"):
        sep = obj.get("separation_m")
        sep_text = "-" if sep is None else f"{sep:.2f} m"
        return (
            f"guard {obj.get('level')} speed {obj.get('speed_scale')} separation {sep_text} "
            f"({obj.get('reason')})"
        )
    if topic.endswith("/instruction"):
        command = obj.get("command") or {}
        return (
            f"instruction seq {obj.get('seq')} {obj.get('safety_level')} "
            f"{command.get('kind')} speed {command.get('speed_scale')}"
        )
    action = (obj.get("action") or {}).get("label")
    safety = (obj.get("safety") or {}).get("label")
    contact = (obj.get("contact") or {}).get("label")
    return f"prediction {obj.get('camera_id')}: action {action} safety {safety} contact {contact}"


def summary(path: Path, around_s: float = 2.0) -> dict[str, Any]:
    """The incident record, the messages per channel, and each message within ``around_s`` of
    the trigger (``t`` in seconds from the trigger)."""
    info = read_info(path)
    with RecordingReader(path) as reader:
        around = [
            {
                "t": round(record.t - info.trigger_at, 3),
                "topic": record.topic,
                "what": _describe(record.topic, record.data),
            }
            for record in reader.records()
            if abs(record.t - info.trigger_at) <= around_s
        ]
        return {
            **info.to_json(),
            "channels": dict(sorted(reader.counts.items())),
            "schemas": {topic: name for topic, (name, _) in sorted(reader.schemas.items())},
            "around_s": around_s,
            "around": around,
        }


def export(path: Path, to: Path) -> Path:
    """Copy ``path`` to ``to`` (a directory or a file name); the copy's path."""
    target = to / path.name if to.is_dir() else to
    shutil.copyfile(path, target)
    return target
