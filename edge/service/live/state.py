"""The live view's JSON (``GET /live/api/state``): everything but the pictures.

Built on the viewer's thread from references: the ingest's newest frame per camera
(``Ingest.latest``), the last tick per camera and the contact decisions
(``edge.pipeline.live.LiveCapture``), and a copy of each robot's newest telemetry
(``RobotBuffer.recent_tau_ext``). Ages are the edge's own monotonic clock (seconds since
the edge received or computed it), so a frozen camera shows a growing age whatever the
sensor's clock says; ``stale_s`` is where the page marks a camera or robot stale.

``tau_ext`` is reduced to at most ``points`` buckets per joint, each with its minimum and
maximum, so a 5 ms spike of a 200 Hz stream stays visible in the chart.

With the guard (``guard``, the edge's ``GuardLoop``): ``guard`` lists each cell's last
separation verdict (level, speed scale, distances, the closest pair in the world frame), and
a calibrated camera's ``frame.separation`` the robot's capsules and the closest pair in its
display pixels (``overlay.camera_overlay``), for the page to draw over the frame.
"""

from __future__ import annotations

import time
from typing import Any
from urllib.parse import urlencode

import numpy as np

from edge.pipeline.contact import ContactMonitor
from edge.pipeline.ingest import Ingest, LatestFrame
from edge.pipeline.live import ContactDecision, LiveCapture, TickView
from edge.service.live.images import LiveImages, display_geometry, display_skeletons
from edge.service.live.overlay import camera_overlay, guard_json
from shared.vocab import Action, ContactType, SafetyState

__all__ = ["LiveState"]

_ACTIONS = [a.value for a in Action]
_STATES = [s.value for s in SafetyState]
_CONTACTS = [c.value for c in ContactType]


def _url(kind: str, cell: str, camera: str, version: int) -> str:
    return f"/live/image/{kind}?" + urlencode({"cell": cell, "camera": camera, "v": version})


def _labelled(labels: list[str], probs: np.ndarray | tuple[float, ...] | None) -> list | None:
    if probs is None:
        return None
    return [{"label": k, "p": round(float(p), 4)} for k, p in zip(labels, probs, strict=True)]


def _round(values: np.ndarray, digits: int = 3) -> list:
    return [None if not np.isfinite(v) else round(float(v), digits) for v in values]


class LiveState:
    """Builds the state; safe to call from several HTTP threads."""

    def __init__(
        self,
        ingest: Ingest,
        capture: LiveCapture,
        contact: ContactMonitor | None,
        images: LiveImages,
        *,
        edge_id: str,
        seconds: float = 5.0,
        sample_rate_hz: float = 200.0,
        points: int = 250,
        stale_s: float = 2.0,
        guard: Any | None = None,
    ) -> None:
        self.ingest = ingest
        self.capture = capture
        self.contact = contact
        self.images = images
        self.edge_id = edge_id
        self.seconds = seconds
        self.samples = max(1, round(seconds * sample_rate_hz))
        self.points = points
        self.stale_s = stale_s
        #: ``latest(cell)`` and ``robot_capsules(cell)`` (``edge.pipeline.guard.GuardLoop``)
        self.guard = guard

    def state(self) -> dict[str, Any]:
        now = time.monotonic()
        ticks = self.capture.ticks()
        frames = {(x.cell, x.camera): x for x in self.ingest.latest()}
        keys = sorted(set(frames) | set(ticks))
        guard = self._guard({cell for cell, _ in keys})
        cameras = []
        for key in keys:
            frame, tick = frames.get(key), ticks.get(key)
            cameras.append(
                {
                    "cell": key[0],
                    "camera": key[1],
                    "frame": None if frame is None else self._frame(frame, now, guard),
                    "tick": None if tick is None else self._tick(tick, now),
                }
            )
        return {
            "edge": self.edge_id,
            "now": time.time(),
            "seconds": self.seconds,
            "stale_s": self.stale_s,
            "cameras": cameras,
            "robots": self._robots(now),
            "guard": [
                guard_json(cell, at, result, now)
                for cell, (at, result, _) in sorted(guard.items())
                if result is not None
            ],
        }

    # --- the guard --------------------------------------------------------------------------
    def _guard(self, cells: set[str]) -> dict[str, tuple[float, Any, list]]:
        """cell -> (when, the guard's last result or None, its robots' capsules)."""
        if self.guard is None:
            return {}
        out = {}
        for cell in sorted(cells | set(self.guard.latest_cells())):
            latest = self.guard.latest(cell)
            capsules = self.guard.robot_capsules(cell)
            if latest is None and not capsules:
                continue
            at, result = latest if latest is not None else (None, None)
            out[cell] = (at, result, capsules)
        return out

    # --- cameras ----------------------------------------------------------------------------
    def _frame(
        self, latest: LatestFrame, now: float, guard: dict[str, tuple[float, Any, list]]
    ) -> dict[str, Any]:
        entry = latest.frame
        self.images.remember(latest)  # the picture this names can be made when asked for
        width, height = entry.rgb.width, entry.rgb.height
        _, dw, dh = display_geometry(width, height)
        skeletons = display_skeletons(latest)
        return {
            "seq": entry.seq,
            "captured_at": entry.t,
            "age_s": round(now - latest.received_at, 3),
            "size": [width, height],
            "encoding": entry.rgb.encoding,
            "bodies": len(entry.bodies),
            "calibrated": latest.calibration is not None,
            "display": [dw, dh],
            # [x, y] per joint in display pixels, null where not drawn (untracked, unknown)
            "skeletons": [
                [
                    [round(float(x), 1), round(float(y), 1)]
                    if state >= 1 and np.isfinite(x) and np.isfinite(y)
                    else None
                    for (x, y), state in zip(px, tracked, strict=True)
                ]
                for px, tracked in skeletons
            ],
            "image": _url("frame", latest.cell, latest.camera, entry.seq),
            # the robot's capsules and the closest pair in display pixels (null: no guard
            # for the cell, or the camera is not calibrated)
            "separation": self._overlay(latest, (dw, dh), guard.get(latest.cell)),
        }

    @staticmethod
    def _overlay(latest: LatestFrame, display: tuple[int, int], guard) -> dict[str, Any] | None:
        if guard is None or latest.calibration is None:
            return None
        _, result, capsules = guard
        return camera_overlay(latest.calibration, display, capsules, result)

    def _tick(self, view: TickView, now: float) -> dict[str, Any]:
        p = view.prediction
        ran = view.crops is not None
        return {
            "tick": view.tick,
            "age_s": round(now - view.at, 3),
            "prediction_id": p.id,
            "captured_at": p.captured_at.timestamp(),
            "history": view.history,
            "picked": [
                {"index": i, "seq": s}
                for i, s in zip(view.picked_indices, view.picked_seqs, strict=True)
            ],
            "skeleton_history": view.skeleton_history,
            "skeleton_picked": list(view.skeleton_indices),
            "bodies": list(view.body_ids),
            "action": None if p.action is None else p.action.model_dump(mode="json"),
            "safety": None if p.safety is None else p.safety.model_dump(mode="json"),
            "action_probs": _labelled(_ACTIONS, view.action_probs),
            "safety_probs": _labelled(_STATES, view.safety_probs),
            "contact": None if p.contact is None else p.contact.model_dump(mode="json"),
            "contact_threshold": p.contact_threshold,
            "operator_position": p.operator_position,
            "images": {
                kind: _url(kind, view.cell, view.camera, view.tick) if ran else None
                for kind in ("crop", "strip", "safety")
            },
        }

    # --- robots -----------------------------------------------------------------------------
    def _robots(self, now: float) -> list[dict[str, Any]]:
        if self.contact is None:
            return []
        out = []
        for (cell, robot), buffer in sorted(self.contact.buffers().items()):
            times, tau = buffer.recent_tau_ext(self.samples)
            decisions = self.capture.contact(cell, robot, self.seconds)
            out.append(
                {
                    "cell": cell,
                    "robot": robot,
                    "thresholds": _round(self.contact.thresholds),
                    "tau_ext": self._series(times, tau),
                    "decisions": [self._decision(d, now) for d in decisions],
                    "latest": self._latest(decisions, now),
                }
            )
        return out

    def _series(self, times: np.ndarray, tau: np.ndarray) -> dict[str, Any]:
        """Per joint, ``min``/``max`` of each bucket over ``t`` (seconds before the newest
        sample, robot clock)."""
        if len(times) == 0:
            empty: list[list] = [[] for _ in range(tau.shape[1])]
            return {"t": [], "min": empty, "max": [list(e) for e in empty], "samples": 0}
        edges = np.linspace(0, len(times), min(self.points, len(times)) + 1).astype(int)
        starts, ends = edges[:-1], edges[1:]
        rel = times - times[-1]
        t = [(rel[a] + rel[b - 1]) / 2 for a, b in zip(starts, ends, strict=True)]
        lo = np.minimum.reduceat(tau, starts, axis=0)
        hi = np.maximum.reduceat(tau, starts, axis=0)
        return {
            "t": _round(np.asarray(t)),
            "min": [_round(lo[:, j], 2) for j in range(tau.shape[1])],
            "max": [_round(hi[:, j], 2) for j in range(tau.shape[1])],
            "samples": len(times),
        }

    @staticmethod
    def _decision(d: ContactDecision, now: float) -> dict[str, Any]:
        return {
            "age_s": round(now - d.received, 3),
            "label": d.label,
            "confidence": d.confidence,
            "threshold": d.threshold,
        }

    def _latest(self, decisions: list[ContactDecision], now: float) -> dict[str, Any] | None:
        if not decisions:
            return None
        d = decisions[-1]
        return {**self._decision(d, now), "probs": _labelled(_CONTACTS, d.probs)}
