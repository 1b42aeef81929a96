"""The JSON the dashboard's pages show, assembled from the hub, the store and the engine.

Predictions appear as their wire form plus ``received_at`` and ``applied``; instructions as
their wire form. Fields this module does not know (added to the messages later) pass
through unchanged, so the page can show what newer data carries.

Latency (the cell view's chart): an instruction's ``latency_ms`` is measured from its
*trigger*, the newest prediction it rests on: ``receive`` = issued_at - received_at (the
cloud's own time), ``capture`` = issued_at - captured_at (edge, network and cloud, on two
clocks: an edge clock offset shows here). Rows whose trigger is the same as the previous
row's were derived by time (a deadline, a rules change), not by a prediction; the page
leaves them out of the chart.
"""

from __future__ import annotations

import logging
from collections import Counter, OrderedDict
from collections.abc import Iterable, Mapping, Sequence
from datetime import UTC, datetime, timedelta
from typing import Any

from fastapi.concurrency import run_in_threadpool

from cloud.clock import server_now
from cloud.dashboard import queries
from cloud.errors import StoreError
from cloud.store import PredictionRecord, Store
from shared.messages import Instruction
from shared.vocab import ContactType, SafetyState

log = logging.getLogger(__name__)

__all__ = [
    "Resolver",
    "edges_of",
    "examples_diff",
    "prediction_json",
    "rules_diff",
    "versions_with_diffs",
]


def prediction_json(record: PredictionRecord) -> dict[str, Any]:
    data = record.prediction.model_dump(mode="json")
    data["received_at"] = record.received_at.isoformat()
    data["applied"] = record.applied
    return data


def _ids_of(inst: Instruction) -> set[str]:
    ids = set(inst.basis.prediction_ids)
    ids.update(c.prediction_id for c in inst.basis.cameras.values() if c.prediction_id)
    return ids


class Resolver:
    """Instructions with the predictions they rest on, read from the store in one query per
    call (worker thread) and kept in a bounded cache (``cache_size`` predictions, least
    recently used go first)."""

    def __init__(self, store: Store, cache_size: int = 4096) -> None:
        self._store = store
        self._cache: OrderedDict[str, PredictionRecord] = OrderedDict()
        self._size = cache_size

    async def records(self, ids: Iterable[str]) -> dict[str, PredictionRecord]:
        wanted = set(ids)
        found = {i: self._cache[i] for i in wanted if i in self._cache}
        missing = wanted - found.keys()
        if missing:
            try:
                fetched = await run_in_threadpool(queries.predictions_by_id, self._store, missing)
            except StoreError as exc:
                # the page shows the instructions without these predictions ("not loaded")
                log.warning("dashboard: predictions not read: %s", exc)
                fetched = {}
            found.update(fetched)
            for pid, record in fetched.items():
                self._cache[pid] = record
        for pid in found:
            if pid in self._cache:
                self._cache.move_to_end(pid)
        while len(self._cache) > self._size:
            self._cache.popitem(last=False)
        return found

    async def rows(self, instructions: Sequence[Instruction]) -> dict[str, Any]:
        """``{"rows": [{"instruction", "trigger", "latency_ms"}], "predictions": {id: ...}}``"""
        ids: set[str] = set()
        for inst in instructions:
            ids |= _ids_of(inst)
        records = await self.records(ids)
        rows = []
        for inst in instructions:
            mine = [records[i] for i in inst.basis.prediction_ids if i in records]
            trigger = max(mine, key=lambda r: r.received_at, default=None)
            latency = None
            if trigger is not None:
                latency = {
                    "receive": (inst.issued_at - trigger.received_at).total_seconds() * 1000,
                    "capture": (inst.issued_at - trigger.prediction.captured_at).total_seconds()
                    * 1000,
                }
            rows.append(
                {
                    "instruction": inst.model_dump(mode="json"),
                    "trigger": trigger.prediction.id if trigger else None,
                    "latency_ms": latency,
                }
            )
        return {"rows": rows, "predictions": {i: prediction_json(r) for i, r in records.items()}}


def edges_of(records: Iterable[PredictionRecord]) -> list[dict[str, Any]]:
    """The edges seen in ``records`` (a cell's recent predictions): per edge its cameras,
    how many of the records, the newest receive time and, for that prediction, receive -
    capture in ms (network and edge time plus the edge's clock offset)."""
    edges: dict[str, dict[str, Any]] = {}
    for r in records:
        p = r.prediction
        e = edges.setdefault(
            p.edge_id, {"edge_id": p.edge_id, "cameras": set(), "predictions": 0, "newest": r}
        )
        e["cameras"].add(p.camera_id)
        e["predictions"] += 1
        if r.received_at > e["newest"].received_at:
            e["newest"] = r
    out = []
    for e in sorted(edges.values(), key=lambda e: e["edge_id"]):
        newest: PredictionRecord = e.pop("newest")
        delay = (newest.received_at - newest.prediction.captured_at).total_seconds() * 1000
        out.append(
            {
                **e,
                "cameras": sorted(e["cameras"]),
                "last_received_at": newest.received_at.isoformat(),
                "capture_to_receive_ms": delay,
            }
        )
    return out


def rules_diff(
    old: Mapping[str, Mapping[str, str]] | None, new: Mapping[str, Mapping[str, str]]
) -> list[dict[str, str | None]]:
    """The cells of the CDM table that differ, in vocabulary order (every cell when there
    is no previous version)."""
    diff = []
    for c in ContactType:
        for s in SafetyState:
            before = old.get(c.value, {}).get(s.value) if old is not None else None
            after = new.get(c.value, {}).get(s.value)
            if before != after:
                diff.append({"contact": c.value, "state": s.value, "old": before, "new": after})
    return diff


def _example_key(e: Mapping[str, Any]) -> tuple:
    return (tuple(sorted(e["features"].items())), e["decision"])


def examples_diff(
    old: Sequence[Mapping[str, Any]] | None, new: Sequence[Mapping[str, Any]]
) -> dict[str, list]:
    """Examples added and removed (as multisets: a repeated example counts each time)."""
    before = Counter(_example_key(e) for e in old or ())
    after = Counter(_example_key(e) for e in new)

    def listed(counts: Counter) -> list[dict[str, Any]]:
        return [
            {"features": dict(features), "decision": decision}
            for (features, decision), n in sorted(counts.items())
            for _ in range(n)
        ]

    return {"added": listed(after - before), "removed": listed(before - after)}


def versions_with_diffs(
    versions: Sequence[queries.VersionRecord],
    changes: Iterable[queries.ChangeRecord],
    kind: str,
    diff,
) -> list[dict[str, Any]]:
    """Versions newest first, each with who stored it (``built-in`` for version 1 when no
    change names it) and its ``diff`` to the version before it in ``versions`` (None for
    the oldest one listed)."""
    actors = {c.version: c.actor for c in changes if c.kind == kind}
    out = []
    for i, v in enumerate(versions):
        previous = versions[i + 1].body if i + 1 < len(versions) else None
        out.append(
            {
                "version": v.version,
                "created_at": v.created_at.isoformat(),
                "actor": actors.get(v.version, "built-in" if v.version == 1 else "unknown"),
                "diff": diff(previous, v.body) if previous is not None else None,
            }
        )
    return out


def since(minutes: float) -> datetime:
    """``minutes`` ago on the server's clock (the one instructions are stamped with)."""
    return datetime.fromtimestamp(server_now(), UTC) - timedelta(minutes=minutes)
