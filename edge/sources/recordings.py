"""Where the real recordings live (``../shared/data`` beside the repository; see its README).

They are real data nobody on this team made, used by the tests, the demo's third camera and
the benchmarks; they are never copied into the repository. The folder is, in this order:
``HRC_RECORDINGS`` when set; else ``<repo>/../shared/data``; else ``/work/shared/data``
(where the build machines keep it, for a clone checked out somewhere else, e.g. ``/tmp``).
A caller whose file is missing gets a ``SourceError`` naming every place it looked.
"""

from __future__ import annotations

import os
from pathlib import Path

from edge.errors import SourceError

__all__ = ["KINECT_CSV", "NTU_SKELETON", "NTU_VIDEO", "recording", "recordings_dir"]

_REPO = Path(__file__).resolve().parents[2]
_CANDIDATES = (_REPO.parent / "shared" / "data", Path("/work/shared/data"))

NTU_SKELETON = "ntu/S001C001P001R001A001.skeleton"
NTU_VIDEO = "ntu/S001C001P001R001A001_rgb.avi"
KINECT_CSV = "kinect/Ges01_wavehand.csv"


def _places() -> list[Path]:
    env = os.environ.get("HRC_RECORDINGS")
    return [Path(env)] if env else list(_CANDIDATES)


def recordings_dir() -> Path:
    """The first recordings folder that exists (the first candidate when none does)."""
    places = _places()
    return next((p for p in places if p.is_dir()), places[0])


def recording(name: str) -> Path:
    """The path of one recording, e.g. ``recording(NTU_SKELETON)``; ``SourceError`` if absent."""
    for place in _places():
        if (place / name).is_file():
            return place / name
    raise SourceError(
        f"recording {name!r} not found in {[str(p) for p in _places()]} "
        "(set HRC_RECORDINGS to the folder that holds ntu/ and kinect/)"
    )
