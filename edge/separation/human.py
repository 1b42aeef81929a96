"""A skeleton as capsules, and whether the skeleton is plausible at all.

Bones of the 25-joint NTU / Kinect skeleton (``shared.skeleton.NTU_EDGES``) become capsules
with a radius per body part (``HumanRadii``: rounded-up adult half-thicknesses with clothing;
docs/separation.md has the table); the head is a sphere about joint 3 (Head); each hand also
gets a capsule from the hand joint to the hand tip (the fingers, which NTU's bones reach only
through the thumb). A capsule with an inferred end (tracking state 1) is flagged
``inferred``: the monitor gives it the larger measurement uncertainty ``Z_d``.

A joint that is not tracked (state 0) has no position. Its bones are dropped and the body is
"partly unknown": each tracked neighbour of the missing joints gets a *reach sphere* whose
radius is the part's radius plus the longest chain of missing bones hanging from it (the
subject's own median bone lengths, else the anthropometric maximum), so the missing limb is
inside it wherever it is. Fewer than ``min_joints`` located joints is implausible.

Implausible (``Implausible(reason)``, never a distance): a non-finite joint, a located joint
outside the cell's bounds (a box in world coordinates), a bone between two tracked joints
whose length is off the subject's running median (``BoneLengths``, per camera and body) by
more than ``max(rel * median, abs)``, or, before there is a median, outside the
anthropometric range of that bone.
"""

from __future__ import annotations

import functools
from collections import deque
from dataclasses import dataclass, field

import numpy as np

from shared.skeleton import NTU_EDGES, NUM_JOINTS, Joint

__all__ = [
    "BONES",
    "BONE_PARTS",
    "DEFAULT_BOUNDS",
    "BoneLengths",
    "HumanCapsules",
    "HumanParams",
    "HumanRadii",
    "Implausible",
    "body_capsules",
    "bone_lengths",
    "check_plausible",
]

J = Joint
#: The world box a person can be in (m): generous; a cell configures its own.
DEFAULT_BOUNDS: tuple[tuple[float, float, float], tuple[float, float, float]] = (
    (-10.0, -10.0, -0.5),
    (10.0, 10.0, 3.0),
)

# Every capsule bone: NTU's edges plus hand -> hand tip on each side.
BONES: tuple[tuple[int, int], ...] = (
    *NTU_EDGES,
    (int(J.HAND_LEFT), int(J.HAND_TIP_LEFT)),
    (int(J.HAND_RIGHT), int(J.HAND_TIP_RIGHT)),
)
_PART_OF_JOINTS = {
    frozenset({J.SPINE_BASE, J.SPINE_MID}): "torso",
    frozenset({J.SPINE_MID, J.SPINE_SHOULDER}): "torso",
    frozenset({J.NECK, J.SPINE_SHOULDER}): "neck",
    frozenset({J.HEAD, J.NECK}): "neck",
}
for _side in ("LEFT", "RIGHT"):
    _s = _side.lower()
    _PART_OF_JOINTS.update(
        {
            frozenset({J[f"SHOULDER_{_side}"], J.SPINE_SHOULDER}): f"shoulder_{_s}",
            frozenset({J[f"SHOULDER_{_side}"], J[f"ELBOW_{_side}"]}): f"upper_arm_{_s}",
            frozenset({J[f"ELBOW_{_side}"], J[f"WRIST_{_side}"]}): f"forearm_{_s}",
            frozenset({J[f"WRIST_{_side}"], J[f"HAND_{_side}"]}): f"hand_{_s}",
            frozenset({J[f"HAND_TIP_{_side}"], J[f"THUMB_{_side}"]}): f"hand_{_s}",
            frozenset({J[f"THUMB_{_side}"], J[f"HAND_{_side}"]}): f"hand_{_s}",
            frozenset({J[f"HAND_{_side}"], J[f"HAND_TIP_{_side}"]}): f"hand_{_s}",
            frozenset({J[f"HIP_{_side}"], J.SPINE_BASE}): f"pelvis_{_s}",
            frozenset({J[f"HIP_{_side}"], J[f"KNEE_{_side}"]}): f"thigh_{_s}",
            frozenset({J[f"KNEE_{_side}"], J[f"ANKLE_{_side}"]}): f"shin_{_s}",
            frozenset({J[f"ANKLE_{_side}"], J[f"FOOT_{_side}"]}): f"foot_{_s}",
        }
    )
#: The body part of each bone in ``BONES`` (``upper_arm_left``, ``torso``, ...).
BONE_PARTS: tuple[str, ...] = tuple(_PART_OF_JOINTS[frozenset(b)] for b in BONES)


def _kind(part: str) -> str:
    """``upper_arm_left`` -> ``upper_arm``."""
    return part.rsplit("_", 1)[0] if part.endswith(("_left", "_right")) else part


#: Anthropometric bone length ranges (m) by kind: wide (children excluded, 1.4-2.1 m adults,
#: and the Kinect's joint placement, whose spine and shoulder joints are not anatomical).
#: Short bones have no lower bound: noise shortens them, and a short one hides nothing.
_LENGTH_RANGE = {
    "torso": (0.0, 0.50),
    "neck": (0.0, 0.30),
    "shoulder": (0.0, 0.35),
    "upper_arm": (0.15, 0.45),
    "forearm": (0.12, 0.40),
    "hand": (0.0, 0.25),
    "pelvis": (0.0, 0.25),
    "thigh": (0.25, 0.62),
    "shin": (0.25, 0.62),
    "foot": (0.0, 0.30),
}


@dataclass(frozen=True)
class HumanRadii:
    """Capsule radius (m) per body part (docs/separation.md, with sources)."""

    head: float = 0.11  # a sphere about the Head joint
    neck: float = 0.06
    torso: float = 0.13
    shoulder: float = 0.07
    upper_arm: float = 0.055
    forearm: float = 0.045
    hand: float = 0.05
    pelvis: float = 0.11
    thigh: float = 0.08
    shin: float = 0.06
    foot: float = 0.10  # the heel behind and below the ankle joint, the toes beyond Foot

    def of(self, part: str) -> float:
        return float(getattr(self, _kind(part)))


@dataclass(frozen=True)
class HumanParams:
    """How skeletons become capsules and when they are implausible (module docstring)."""

    radii: HumanRadii = field(default_factory=HumanRadii)
    bounds: tuple[tuple[float, float, float], tuple[float, float, float]] = DEFAULT_BOUNDS
    #: Tolerance on a bone's length against the subject's median: max(rel * median, abs).
    #: ``abs`` absorbs the tracker's noise on short bones (both ends' errors add: 1-2 cm per
    #: joint gives 1.5-3 cm on a bone); what it must catch are gross errors (a swapped or
    #: misplaced joint, tens of centimetres).
    bone_tolerance_rel: float = 0.25
    bone_tolerance_abs: float = 0.10
    #: Frames in the running median, and how many are needed before it replaces the ranges.
    median_window: int = 30
    median_min: int = 5
    #: Consecutive rejected frames of one body after which its median restarts (a new person
    #: behind a reused tracker id is consistent with itself, a glitch is not).
    median_reset_after: int = 15
    min_joints: int = 10


@dataclass(frozen=True)
class Implausible:
    """A skeleton that must not give a distance: ``reason`` machine-readable, ``detail`` why."""

    reason: str  # "non_finite", "outside_bounds", "bone_length", "too_few_joints"
    detail: str = ""


@dataclass(frozen=True, eq=False)
class HumanCapsules:
    """One body's capsules in the world frame."""

    segments: np.ndarray  # (K, 2, 3)
    radii: np.ndarray  # (K,)
    parts: tuple[str, ...]  # (K,) body part names ("head", "forearm_left", ...)
    joints: np.ndarray  # (K, 2) joint indices of the ends (a sphere repeats its joint)
    inferred: np.ndarray  # (K,) bool: an end is inferred, or a reach sphere
    reach: np.ndarray  # (K,) bool: a reach sphere around a missing limb


_BONE_INDEX = np.asarray(BONES, dtype=np.intp)


@functools.lru_cache(maxsize=8)
def _bone_radii(radii: HumanRadii) -> np.ndarray:
    return np.array([radii.of(part) for part in BONE_PARTS])


def bone_lengths(joints: np.ndarray) -> np.ndarray:
    """Length (m) of every bone in ``BONES``: ``(len(BONES),)``."""
    return np.linalg.norm(joints[_BONE_INDEX[:, 0]] - joints[_BONE_INDEX[:, 1]], axis=1)


class BoneLengths:
    """One body's running median bone lengths (per camera and tracker id; not thread-safe:
    the monitor holds its lock)."""

    def __init__(self, params: HumanParams) -> None:
        self.params = params
        self._history: deque[np.ndarray] = deque(maxlen=params.median_window)
        self._median: np.ndarray | None = None  # cached until the history changes
        self._rejected = 0

    def median(self) -> np.ndarray | None:
        """Median lengths ``(len(BONES),)`` (NaN for bones never measured), or None."""
        if len(self._history) < self.params.median_min:
            return None
        if self._median is None:
            # np.sort puts NaN last: the median of each column's n valid values is in its
            # first n rows (np.nanmedian goes through masked arrays: 10x slower here).
            ordered = np.sort(np.stack(self._history), axis=0)
            n = (~np.isnan(ordered)).sum(axis=0)
            low = np.take_along_axis(ordered, np.maximum((n - 1) // 2, 0)[None], axis=0)[0]
            high = np.take_along_axis(ordered, np.maximum(n // 2, 0)[None], axis=0)[0]
            self._median = np.where(n > 0, (low + high) / 2, np.nan)
        return self._median

    def check(self, lengths: np.ndarray, measured: np.ndarray) -> Implausible | None:
        """Check ``lengths`` of the bones where ``measured`` (both ends tracked); a plausible
        frame joins the history."""
        p = self.params
        median = self.median()
        bad = None
        if median is not None:
            known = measured & ~np.isnan(median)
            off = np.abs(lengths - median)
            tol = np.maximum(p.bone_tolerance_rel * median, p.bone_tolerance_abs)
            over = known & (off > tol)
            if over.any():
                k = int(np.flatnonzero(over)[0])
                bad = Implausible(
                    "bone_length",
                    f"{BONE_PARTS[k]} {BONES[k]} is {lengths[k]:.3f} m, the subject's median "
                    f"{median[k]:.3f} m (tolerance {tol[k]:.3f} m)",
                )
        unchecked = measured if median is None else measured & np.isnan(median)
        if bad is None and unchecked.any():
            for k in np.flatnonzero(unchecked):
                low, high = _LENGTH_RANGE[_kind(BONE_PARTS[k])]
                if not low <= lengths[k] <= high:
                    bad = Implausible(
                        "bone_length",
                        f"{BONE_PARTS[k]} {BONES[k]} is {lengths[k]:.3f} m, outside the "
                        f"anthropometric range {low}-{high} m",
                    )
                    break
        if bad is None:
            self._rejected = 0
            self._history.append(np.where(measured, lengths, np.nan))
            self._median = None
            return None
        self._rejected += 1
        if self._rejected >= p.median_reset_after and median is not None:
            self._history.clear()
            self._median = None
            self._rejected = 0
        return bad


def check_plausible(
    joints: np.ndarray, tracked: np.ndarray, params: HumanParams
) -> Implausible | None:
    """The checks that need no history: finite, enough joints, inside the bounds."""
    tracked = np.asarray(tracked)
    located = tracked > 0
    if not np.isfinite(joints[located]).all():
        return Implausible("non_finite", "a located joint is NaN or infinite")
    if int(located.sum()) < params.min_joints:
        return Implausible(
            "too_few_joints", f"{int(located.sum())} joints located, fewer than {params.min_joints}"
        )
    low, high = (np.asarray(b, dtype=np.float64) for b in params.bounds)
    outside = located & ((joints < low) | (joints > high)).any(axis=1)
    if outside.any():
        k = int(np.flatnonzero(outside)[0])
        return Implausible(
            "outside_bounds", f"joint {Joint(k).name} at {np.round(joints[k], 3).tolist()}"
        )
    return None


def body_capsules(
    joints: np.ndarray,
    tracked: np.ndarray,
    params: HumanParams,
    lengths: np.ndarray | None = None,
) -> HumanCapsules:
    """Capsules of one located, plausible body (``joints (25, 3)`` world, ``tracked (25,)``).

    ``lengths`` (``BoneLengths.median()``) sizes the reach spheres of missing limbs; bones
    without it use the anthropometric maximum."""
    joints = np.asarray(joints, dtype=np.float64)
    tracked = np.asarray(tracked)
    located = tracked > 0
    inferred_joint = tracked == 1
    radii = params.radii
    segs, rads, parts, ends, inferred, reach = [], [], [], [], [], []
    if located[J.HEAD]:
        segs.append((joints[J.HEAD], joints[J.HEAD]))
        rads.append(radii.head)
        parts.append("head")
        ends.append((J.HEAD, J.HEAD))
        inferred.append(bool(inferred_joint[J.HEAD]))
        reach.append(False)
    keep = located[_BONE_INDEX[:, 0]] & located[_BONE_INDEX[:, 1]]
    bones = _BONE_INDEX[keep]
    segs.extend(joints[bones])
    rads.extend(_bone_radii(radii)[keep])
    parts.extend(BONE_PARTS[k] for k in np.flatnonzero(keep))
    ends.extend(bones)
    inferred.extend(inferred_joint[bones].any(axis=1))
    reach.extend([False] * len(bones))
    if not located.all():
        for joint, radius, part in _reach_spheres(located, params, lengths):
            segs.append((joints[joint], joints[joint]))
            rads.append(radius)
            parts.append(part)
            ends.append((joint, joint))
            inferred.append(True)
            reach.append(True)
    return HumanCapsules(
        segments=np.asarray(segs, dtype=np.float64).reshape(-1, 2, 3),
        radii=np.asarray(rads, dtype=np.float64),
        parts=tuple(parts),
        joints=np.asarray(ends, dtype=np.intp).reshape(-1, 2),
        inferred=np.asarray(inferred, dtype=bool),
        reach=np.asarray(reach, dtype=bool),
    )


_NEIGHBOURS: dict[int, list[tuple[int, int]]] = {j: [] for j in range(NUM_JOINTS)}
for _k, (_a, _b) in enumerate(BONES):
    _NEIGHBOURS[_a].append((_b, _k))
    _NEIGHBOURS[_b].append((_a, _k))


def _reach_spheres(located: np.ndarray, params: HumanParams, lengths: np.ndarray | None):
    """``(joint, radius, part)`` for each located joint next to missing ones (docstring)."""

    def length(k: int) -> float:
        if lengths is not None and np.isfinite(lengths[k]):
            return float(lengths[k]) * (1.0 + params.bone_tolerance_rel)
        return _LENGTH_RANGE[_kind(BONE_PARTS[k])][1]

    def longest(joint: int, seen: frozenset[int]) -> tuple[float, float, str]:
        """Longest path from ``joint`` through missing joints: (length, max radius, part)."""
        best = (0.0, 0.0, "")
        for other, k in _NEIGHBOURS[joint]:
            if located[other] or other in seen:
                continue
            sub_len, sub_r, _ = longest(other, seen | {other})
            r = max(sub_r, params.radii.of(BONE_PARTS[k]))
            candidate = (length(k) + sub_len, r, BONE_PARTS[k])
            if candidate[0] > best[0]:
                best = candidate
        return best

    out = []
    for joint in np.flatnonzero(located):
        if all(located[other] for other, _ in _NEIGHBOURS[joint]):
            continue
        reach_len, r, part = longest(int(joint), frozenset({int(joint)}))
        if reach_len > 0:
            # The head is a part of its own: a missing Head joint leaves its sphere to cover.
            missing_head = not located[J.HEAD] and any(o == J.HEAD for o, _ in _NEIGHBOURS[joint])
            if missing_head:
                r, part = max(r, params.radii.head), "head"
            out.append((int(joint), reach_len + r, f"{part}_unseen"))
    return out
