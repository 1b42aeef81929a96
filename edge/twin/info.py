"""``hrc twin info FILE``: what a recording holds (needs only ``mcap``, never mujoco)."""

from __future__ import annotations

import json
from collections import Counter
from pathlib import Path

from edge.twin.recording import RecordingReader

__all__ = ["describe", "summarise"]


def summarise(path: str | Path) -> dict:
    """Channels and message counts, label counts, subjects, cameras and contact events."""
    with RecordingReader(path) as reader:
        labels = list(reader.labels())
        frames = [lab for lab in labels if lab.key.endswith("/frame")]
        batches = [lab for lab in labels if lab.key.endswith("/joints")]
        info = reader.info
        contacts = json.loads(reader.metadata.get("hrc.twin.contacts", {}).get("events", "[]"))
        return {
            "file": str(path),
            "seconds": round((reader.end_ns - reader.start_ns) / 1e9, 3),
            "channels": dict(sorted(reader.counts.items())),
            "subjects": sorted({lab.subject for lab in labels if lab.subject}),
            "cameras": [c for c in info.get("camera_ids", "").split(",") if c],
            "scenario": info.get("scenario"),
            "seed": info.get("seed"),
            "view": info.get("view"),
            "actions": dict(Counter(str(lab.action) for lab in frames or batches)),
            "safety": dict(Counter(str(lab.safety) for lab in frames)),
            "contact": dict(Counter(str(lab.contact) for lab in batches)),
            "action_instances": len({lab.action_id for lab in labels if lab.action_id is not None}),
            "contact_events": contacts,
        }


def describe(summary: dict) -> str:
    """The summary as text lines for a terminal."""
    lines = [
        f"{summary['file']}: {summary['seconds']} s, scenario {summary['scenario']}, "
        f"seed {summary['seed']}, view {summary['view']}"
    ]
    lines.append(f"subjects: {', '.join(summary['subjects']) or '-'}")
    lines.append(f"cameras: {', '.join(summary['cameras']) or '- (telemetry only)'}")
    lines.append("channels:")
    lines += [f"  {topic}: {count}" for topic, count in summary["channels"].items()]
    for name in ("actions", "safety", "contact"):
        counts = sorted(summary[name].items(), key=lambda kv: -kv[1])
        lines.append(f"{name}: " + (", ".join(f"{k}={v}" for k, v in counts) or "-"))
    lines.append(f"action instances: {summary['action_instances']}")
    kinds = Counter(e["contact"] for e in summary["contact_events"])
    lines.append(
        "contact events: " + (", ".join(f"{k}={v}" for k, v in sorted(kinds.items())) or "none")
    )
    return "\n".join(lines)
