"""What ``hrc sim`` runs: build a source by name, open one zenoh session, publish it.

Kept apart from the command so that the command stays argument parsing only and other code
(``hrc demo``, tests) can start the same sources in-process.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from pathlib import Path
from typing import Literal

from pydantic import ValidationError

from edge.errors import SourceError
from edge.sources.publish import PublishStats, Source, publish
from edge.zenoh_config import ZenohSettings, close_session, open_session
from shared.calibration import Calibration

__all__ = ["SourceKind", "build_source", "load_calibration", "run_source"]

SourceKind = Literal["ntu", "kinect", "synthetic", "azure", "replay"]


def load_calibration(path: str | Path) -> Calibration:
    """A ``shared.calibration.Calibration`` from a JSON file; ``SourceError`` if unusable."""
    path = Path(path)
    try:
        return Calibration.model_validate_json(path.read_text())
    except OSError as exc:
        raise SourceError(f"{path}: cannot read the calibration: {exc}") from exc
    except ValidationError as exc:
        raise SourceError(f"{path}: not a valid calibration: {exc}") from exc


def build_source(
    kind: SourceKind,
    *,
    cell: str | None,
    camera: str | None,
    path: str | Path | None = None,
    video: str | Path | None = None,
    size: tuple[int, int] | None = None,
    calibration: Calibration | None = None,
    cameras: int = 1,
    robot: str | None = None,
    seed: int = 0,
    duration_s: float | None = None,
    depth: bool = False,
    device_id: int = 0,
    black_after_s: float | None = None,
    black_cameras: tuple[str, ...] = (),
) -> Source:
    """The named source; ``path`` is the recording (``ntu``: ``.skeleton``, ``kinect``: CSV).

    ``ntu`` finds ``<name>_rgb.avi`` beside the skeleton when ``video`` is not given.
    """
    if kind == "replay":
        from edge.sources.mcap_replay import RecordingReplay

        if path is None:
            raise SourceError("replay: an MCAP recording is required")
        return RecordingReplay(path)
    if cell is None or camera is None:
        raise SourceError(f"{kind}: --cell and --camera are required")
    if kind == "ntu":
        from edge.sources.ntu_replay import DEFAULT_SIZE, NtuReplay, video_for

        if path is None:
            raise SourceError("ntu: a .skeleton file is required")
        return NtuReplay(
            path,
            cell=cell,
            camera=camera,
            video=video if video is not None else video_for(path),
            size=size or DEFAULT_SIZE,
            calibration=calibration,
        )
    if kind == "kinect":
        from edge.sources.kinect_csv import DEFAULT_SIZE as KINECT_SIZE
        from edge.sources.kinect_csv import KinectCsvReplay

        if path is None:
            raise SourceError("kinect: a CSV file is required")
        return KinectCsvReplay(
            path, cell=cell, camera=camera, size=size or KINECT_SIZE, calibration=calibration
        )
    if kind == "synthetic":
        from edge.sources.synthetic import SyntheticCell, camera_ids

        if cameras < 0 or (cameras == 0 and robot is None):
            raise SourceError("synthetic: give at least one camera or a robot")
        ids = camera_ids(camera, cameras) if cameras else []
        unknown = sorted(set(black_cameras) - set(ids))
        if unknown:
            raise SourceError(
                f"synthetic: --black-camera {unknown[0]!r} is not one of {', '.join(ids)}"
            )
        return SyntheticCell(
            cell=cell,
            cameras=ids,
            robot=robot,
            seed=seed,
            duration_s=duration_s,
            size=size or (640, 360),
            depth=depth,
            black_after_s=black_after_s,
            black_cameras=frozenset(black_cameras or ids),
        )
    if kind == "azure":
        from edge.sources.azure_kinect import AzureKinectSource, open_pyk4a

        return AzureKinectSource(
            open_pyk4a(device_id), cell=cell, camera=camera, calibration=calibration
        )
    raise SourceError(f"source: expected ntu, kinect, synthetic, azure or replay, got {kind!r}")


def run_source(
    source: Source,
    zenoh_settings: ZenohSettings,
    *,
    realtime: bool = True,
    loop: bool = False,
    count: int | None = None,
    wait_subscribers_s: float = 0.0,
    block_frames: bool = False,
    stop: threading.Event | None = None,
    calibration_every_s: float = 1.0,
    on_start: Callable[[float], None] | None = None,
    on_put=None,
) -> PublishStats:
    """Open a session from ``zenoh_settings``, publish ``source`` on it, close the session."""
    session = open_session(zenoh_settings.build())
    try:
        return publish(
            session,
            source,
            realtime=realtime,
            loop=loop,
            count=count,
            stop=stop,
            wait_subscribers_s=wait_subscribers_s,
            block_frames=block_frames,
            calibration_every_s=calibration_every_s,
            on_start=on_start,
            on_put=on_put,
        )
    finally:
        close_session(session)
