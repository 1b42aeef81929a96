"""Whether the cell's cameras see it (DESIGN.md section 8, "Cameras of one cell").

Pure rules, no I/O. A camera is *working* when its latest safety state is fresh (captured
within ``stale_after``, server clock) and not ``fail``; *failing* when it is fresh and
``fail``; *silent* when it never reported a state or its latest one is stale.

- **Blind**: no camera of the cell is working (every one seen is failing or silent, or none
  reported a state): nothing sees the cell, so it stops.
- **Uncovered**: an *expected* camera (the cells file's ``cameras``) that is failing or
  silent while no camera allowed to take over for it (``takeover``) is working: what it
  should see is unknown, so the cell holds at least. A cell that configures no cameras
  expects none: one working camera covers every other, as before.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

from cloud.cells import Observed
from shared.vocab import SafetyState

__all__ = ["Coverage", "coverage"]


@dataclass(frozen=True)
class Coverage:
    """Whether the cell is blind or partly unseen, and the cameras that cause it."""

    #: no camera works: the cell stops
    blind: bool
    #: blind: every camera seen or expected; otherwise the expected cameras failing or
    #: silent that no allowed working camera covers (the cell holds); sorted
    faults: tuple[str, ...]


def coverage(
    cameras: Mapping[str, Observed[SafetyState]],
    expected: tuple[str, ...],
    takeover: Mapping[str, tuple[str, ...]],
    now: float,
    stale_after: float,
) -> Coverage:
    """The cell's coverage at ``now`` (module doc); ``takeover[c]``: the cameras that may
    take over for camera ``c``."""
    working = {
        cam
        for cam, o in cameras.items()
        if now < o.at + stale_after and o.value is not SafetyState.FAIL
    }
    if not working:
        return Coverage(True, tuple(sorted(set(cameras) | set(expected))))
    uncovered = [
        cam
        for cam in expected
        if cam not in working and not any(t in working for t in takeover.get(cam, ()))
    ]
    return Coverage(False, tuple(sorted(uncovered)))
