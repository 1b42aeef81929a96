"""The live view's pictures: decoded, drawn and JPEG-encoded on a viewer's request only.

- ``frame``: a camera's newest frame, decoded at a reduced size (at least ``DISPLAY_WIDTH``
  wide when the frame is larger: 1080p is shown at 960 x 540, JPEG scaling in the DCT
  domain), every body's skeleton drawn on it with the pipeline's own drawing
  (``edge.preprocess.draw``, thicker lines).
- ``crop``: the person crop of the newest frame Algorithm 1 picked at the last tick, as the
  fusion model got it (its input size, unscaled).
- ``strip``: the N crops of the last tick side by side, oldest first (Algorithm 1's picks).
- ``safety``: the safety model's clip of the last tick, its frames side by side.

A frame the state named stays reachable by its seq for the next few refreshes
(``remember``, up to ``REMEMBERED`` per camera), so the picture a viewer asks for is the
frame the state described even when the camera's history (8 frames for the tiny networks,
a quarter of a second) has moved on meanwhile.

Each picture is made once per version (frame seq or tick) and kept in a small in-memory
cache, so that several viewers and refreshes cost one encoding; the cache holds one entry
per camera and kind, at most ``cache_bytes`` in all (oldest out first). At most ``renders``
pictures are made at a time; a request that cannot start within ``wait_s`` is refused
(``LiveBusy``, HTTP 503), counted. Nothing is written to disk.
"""

from __future__ import annotations

import collections
import threading
import time
from collections.abc import Callable

import numpy as np

from edge.errors import LiveBusy
from edge.images import decode_rgb, encode_rgb, reduced_size
from edge.metrics import EdgeMetrics
from edge.pipeline.ingest import Ingest, LatestFrame
from edge.pipeline.live import LiveCapture
from edge.preprocess.clips import skeletons_2d
from edge.preprocess.draw import Skeleton2D, draw_skeletons

__all__ = [
    "DISPLAY_WIDTH",
    "KINDS",
    "LiveImages",
    "display_geometry",
    "display_skeletons",
]

#: Frames wider than twice this are decoded at 1/2, 1/4 or 1/8, down to at least this width.
DISPLAY_WIDTH = 640
KINDS = ("frame", "crop", "strip", "safety")
#: Frames per camera kept for the state's picture requests (references, not copies).
REMEMBERED = 4
_QUALITY = 85
_GAP = 2  # pixels between the pictures of a strip


def display_geometry(width: int, height: int) -> tuple[int, int, int]:
    """(reduction, display width, display height) of a ``width`` x ``height`` frame."""
    small = min(width, height)
    f = next((f for f in (8, 4, 2) if width // f >= DISPLAY_WIDTH and small >= 8 * f), 1)
    dw, dh = reduced_size(width, height, f)
    return f, dw, dh


def display_skeletons(latest: LatestFrame) -> list[Skeleton2D]:
    """The newest frame's skeletons (bodies with known pixels) in display pixels."""
    _, dw, dh = display_geometry(latest.frame.rgb.width, latest.frame.rgb.height)
    return _skeletons_for(latest, dw, dh)


def _skeletons_for(latest: LatestFrame, width: int, height: int) -> list[Skeleton2D]:
    """The frame's skeletons in the pixels of an image of ``width`` x ``height``."""
    entry = latest.frame
    w0, h0 = entry.rgb.width, entry.rgb.height
    sx, sy = width / w0, height / h0
    return [
        (np.stack([(px[:, 0] + 0.5) * sx - 0.5, (px[:, 1] + 0.5) * sy - 0.5], axis=1), tracked)
        for px, tracked in skeletons_2d(entry.bodies, latest.calibration, (w0, h0))
    ]


def _side_by_side(frames: list[np.ndarray]) -> np.ndarray:
    """(H, W, 3) pictures of one height next to each other, a white gap between."""
    h = frames[0].shape[0]
    gap = np.full((h, _GAP, 3), 255, np.uint8)
    parts: list[np.ndarray] = []
    for k, frame in enumerate(frames):
        if k:
            parts.append(gap)
        parts.append(frame)
    return np.ascontiguousarray(np.concatenate(parts, axis=1))


def _clip_frames(clip: np.ndarray) -> list[np.ndarray]:
    """uint8 [3, T, H, W] -> T pictures (H, W, 3)."""
    return [clip[:, t].transpose(1, 2, 0) for t in range(clip.shape[1])]


class LiveImages:
    """Makes and caches the pictures; safe to call from several HTTP threads."""

    def __init__(
        self,
        ingest: Ingest,
        capture: LiveCapture,
        metrics: EdgeMetrics,
        *,
        renders: int = 2,
        wait_s: float = 2.0,
        cache_bytes: int = 16 * 1024 * 1024,
    ) -> None:
        self.ingest = ingest
        self.capture = capture
        self.metrics = metrics
        self.wait_s = wait_s
        self.cache_bytes = cache_bytes
        self._renders = threading.BoundedSemaphore(renders)
        self._cache: collections.OrderedDict[tuple[str, str, str], tuple[object, bytes]] = (
            collections.OrderedDict()
        )
        self._lock = threading.Lock()
        self._named: dict[tuple[str, str], collections.OrderedDict[int, LatestFrame]] = {}

    def remember(self, latest: LatestFrame) -> None:
        """Keep a frame the state names, so that its picture can be made when asked for."""
        with self._lock:
            named = self._named.setdefault((latest.cell, latest.camera), collections.OrderedDict())
            named[latest.frame.seq] = latest
            named.move_to_end(latest.frame.seq)
            while len(named) > REMEMBERED:
                named.popitem(last=False)

    def _frame_of(self, cell: str, camera: str, seq: int | None) -> LatestFrame | None:
        if seq is not None:
            with self._lock:
                named = self._named.get((cell, camera), {}).get(seq)
            if named is not None:
                return named
        return self.ingest.frame_of(cell, camera, seq)

    def picture(
        self, kind: str, cell: str, camera: str, version: int | None = None
    ) -> bytes | None:
        """The JPEG of ``kind`` for a camera, None when there is nothing to show (no frame
        yet, no tick yet, or a tick whose models did not run). A ``frame`` is the one of seq
        ``version`` while it is remembered or in the history, else the newest.
        Raises ``LiveBusy`` and, for a frame that cannot be decoded, ``WireError``."""
        if kind == "frame":
            latest = self._frame_of(cell, camera, version)
            if latest is None:
                return None
            return self._cached(kind, cell, camera, latest.frame.seq, lambda: _frame(latest))
        view = self.capture.tick(cell, camera)
        if view is None:
            return None
        array = view.safety if kind == "safety" else view.crops
        if array is None:
            return None  # nobody in view at that tick: the models did not run
        make = _MAKERS[kind]
        return self._cached(kind, cell, camera, view.tick, lambda: make(array))

    def _cached(
        self, kind: str, cell: str, camera: str, version: object, make: Callable[[], np.ndarray]
    ) -> bytes:
        key = (kind, cell, camera)
        with self._lock:
            hit = self._cache.get(key)
        if hit is not None and hit[0] == version:
            return hit[1]
        if not self._renders.acquire(timeout=self.wait_s):
            self.metrics.live_refused.labels(reason="busy").inc()
            raise LiveBusy(f"the live view is making {kind} pictures for other requests")
        try:
            started = time.perf_counter()
            data = encode_rgb(make(), "jpeg", quality=_QUALITY).data
            self.metrics.live_render_seconds.labels(kind=kind).observe(
                time.perf_counter() - started
            )
        finally:
            self._renders.release()
        with self._lock:
            self._cache.pop(key, None)
            self._cache[key] = (version, data)
            total = sum(len(v[1]) for v in self._cache.values())
            while total > self.cache_bytes and len(self._cache) > 1:
                _, (_, old) = self._cache.popitem(last=False)
                total -= len(old)
        return data


def _frame(latest: LatestFrame) -> np.ndarray:
    entry = latest.frame
    f, dw, dh = display_geometry(entry.rgb.width, entry.rgb.height)
    pixels = decode_rgb(entry.rgb, f)  # cv2 may round a side up: draw_skeletons resizes
    h0, w0 = pixels.shape[:2]
    thick = max(1, round(dw / 320))
    return draw_skeletons(
        pixels,
        _skeletons_for(latest, w0, h0),
        width=dw,
        height=dh,
        thickness=thick,
        radius=2 * thick,
    )


def _newest_crop(crops: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(crops[:, -1].transpose(1, 2, 0))


def _all_frames(clip: np.ndarray) -> np.ndarray:
    return _side_by_side(_clip_frames(clip))


#: kind -> picture from the tick's array (crops for crop and strip, the clip for safety)
_MAKERS: dict[str, Callable[[np.ndarray], np.ndarray]] = {
    "crop": _newest_crop,
    "strip": _all_frames,
    "safety": _all_frames,
}
