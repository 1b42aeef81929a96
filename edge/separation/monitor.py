"""Per-cell separation monitoring: skeletons and telemetry in, a guard result out.

``SeparationMonitor`` keeps one cell's state: each robot's pose and model (``set_robot``),
its latest telemetry (``update_robot``), each camera's latest skeleton frame
(``update_camera``) and a short history per tracked body (bone-length medians, joint
velocities). ``evaluate(now)`` gives the cell's result at any moment; ``update_camera``
returns it right after the frame. No I/O; every time is passed in (``t``/``now``: one
monotonic clock, ``captured_at``: Unix capture time); one lock, so zenoh callbacks and a
guard thread may call it concurrently.

The rules (unknown is not safe), first that holds:

1. no pose for a robot that is configured or reports telemetry -> danger
   ``no_robot_calibration``; telemetry missing or older than ``telemetry_stale_s`` -> danger
   ``telemetry_stale``;
2. no camera with a frame within ``view_stale_s`` -> danger ``no_fresh_view``;
3. each fresh camera judges its latest frame: a frame with an implausible skeleton ->
   danger ``implausible_skeleton`` (that camera is ``fail``; never a distance); a frame
   with people but no calibration -> danger ``no_camera_calibration`` (it cannot place
   them); people located -> the separation result; nobody -> no opinion. The most severe
   opinion wins (smallest ``speed_scale``, then the smallest distance beyond ``S_p``);
4. a camera *faulted* (its newest verdict from the predictor, ``camera_verdict``, is P2's
   ``fail``: a black, frozen, saturated or undecodable image, or nobody in view) whose fresh
   frame shows nobody is not "nobody there" but unknown: unless another fresh camera that
   is not faulted and may take over for it (``takeover``; None: any camera of the cell)
   covers it -> danger ``camera_fault`` (a camera's danger opinion keeps its own reason);
5. no fresh camera sees anyone, but someone was seen inside the monitored zone (within
   ``S_p + margin``, or anywhere while the robot was unknown, or unplaced by an
   uncalibrated or failing camera) within ``presence_s``, or a camera went stale while it
   saw someone within ``presence_s`` -> danger ``no_fresh_view``;
6. otherwise safe ``nobody_seen``: the cameras are laid out to cover the cell, so a person
   entering it is seen on the next frame, at its edge, before reaching the zone.

The separation result of one camera: every located body's capsules (``human.py``) against
every robot capsule (``robot.py``) in the world frame; for each pair ``S_p`` (``protective.py``)
with that pair's speeds and uncertainty; the pair with the least distance beyond its ``S_p``
decides the speed. The result reports the minimum distance and its pair, and the protective
distance that gives the same verdict at that distance (docs/separation.md). ``v_human``: the
velocity of the human's closest point (its bone's joint velocities, each a least-squares
slope over the body's last frames of that camera within ``velocity_window_s``, on capture
times) along the direction to the robot's closest point (with ``v_h_floor="approaching"``,
whether the person approaches is their torso's speed along it); ``v_robot``: the robot
point's velocity (geometric Jacobian at the latest ``q, dq``) along the opposite direction.
The robot's pose is the latest telemetry's at evaluation, so ticks between frames see the arm
move.

Each fresh camera's separation opinion (its result and least distance beyond ``S_p``) is kept
with what it was computed from: that camera's view (the judged frame itself) and, for every
robot, its pose object and the bits of the telemetry ``q`` and ``dq`` it used, with the
protective parameters. An evaluation reuses it only when all of these are the same: the
opinion is a function of exactly these inputs (never of ``now`` or a sample's time), so the
reuse gives the very result a recomputation would, bit for bit; a new frame, ``set_robot`` or a
sample that moved the arm recomputes it. The rules before it (robot unknown, stale
telemetry, no fresh view), the judging of each frame (implausible, no calibration) and the
presence memory of rule 4 are evaluated every time, cached opinion or not; the robots' capsules
(forward kinematics) are kept under the same robot key and computed only when an opinion is.
``cache=False`` recomputes every time (the tests compare the two).
"""

from __future__ import annotations

import math
import threading
from collections import deque
from collections.abc import Collection, Mapping, Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from edge.separation.distance import capsule_distances
from edge.separation.human import (
    BONES,
    BoneLengths,
    HumanCapsules,
    HumanParams,
    Implausible,
    body_capsules,
    bone_lengths,
    check_plausible,
)
from edge.separation.protective import (
    ProtectiveParams,
    level_of,
    protective_distances,
    speed_scale,
)
from edge.separation.robot import ArmModel
from shared.calibration import Calibration, check_rigid_transform
from shared.skeleton import NUM_JOINTS, Joint
from shared.vocab import SafetyLevel
from shared.wire import Body

__all__ = ["REASONS", "Closest", "RobotPose", "SeparationMonitor", "SeparationResult"]

#: Every ``SeparationResult.reason``: with a distance (``clear`` at full speed, ``separation``
#: below it), nobody (``nobody_seen``), or unknown (each a danger).
REASONS = (
    "clear",
    "separation",
    "nobody_seen",
    "no_robot_calibration",
    "telemetry_stale",
    "no_fresh_view",
    "no_camera_calibration",
    "implausible_skeleton",
    "camera_fault",
)

_BONES_TRACKED = 2
#: A body's history is dropped when its camera has not shown it for this long (s).
_TRACK_FORGET_S = 10.0
_MAX_VELOCITY_FRAMES = 5


@dataclass(frozen=True, eq=False)
class RobotPose:
    """A robot of the cell: its base in the world frame and its kinematic model."""

    robot: str
    world_from_base: np.ndarray  # (4, 4)
    model: ArmModel

    def __post_init__(self) -> None:
        m = np.array(self.world_from_base, dtype=np.float64)
        # A scaled or sheared matrix would distort every distance: rigid only (ValueError).
        check_rigid_transform(m, f"robot {self.robot!r} world_from_base")
        m.setflags(write=False)
        object.__setattr__(self, "world_from_base", m)


@dataclass(frozen=True)
class Closest:
    """The pair that decided: a human part and a robot link, each's closest surface point."""

    human_part: str
    robot_link: str
    human_point: tuple[float, float, float]
    robot_point: tuple[float, float, float]


@dataclass(frozen=True)
class SeparationResult:
    """The cell's separation verdict (module docstring for the reasons)."""

    level: SafetyLevel
    speed_scale: float
    separation_m: float | None  # None when unknown
    protective_m: float | None
    closest: Closest | None
    reason: str
    v_human: float | None = None
    v_robot: float | None = None
    captured_at: float | None = None  # Unix capture time of the newest skeleton used


@dataclass
class _Track:
    """One body as one camera follows it."""

    lengths: BoneLengths
    times: deque = field(default_factory=lambda: deque(maxlen=_MAX_VELOCITY_FRAMES))
    joints: deque = field(default_factory=lambda: deque(maxlen=_MAX_VELOCITY_FRAMES))
    seen: float = 0.0  # monotonic


@dataclass
class _View:
    """A camera's latest frame as the monitor judged it."""

    t: float  # monotonic arrival
    captured_at: float
    status: str  # "ok", "implausible_skeleton", "no_camera_calibration"
    occupied: bool  # anyone in the frame
    bodies: list[tuple[HumanCapsules, np.ndarray]]  # capsules, joint velocities (25, 3)
    detail: str = ""
    #: (robot key, result, distance beyond S_p) of the last separation of this view
    opinion: tuple | None = None


class SeparationMonitor:
    """One cell's separation monitor (module docstring)."""

    def __init__(
        self,
        cell: str,
        params: ProtectiveParams,
        *,
        telemetry_stale_s: float = 0.1,
        view_stale_s: float = 0.2,
        bounds: tuple[tuple[float, float, float], tuple[float, float, float]] | None = None,
        human: HumanParams | None = None,
        presence_s: float = 3.0,
        velocity_window_s: float = 0.25,
        cache: bool = True,
        takeover: Mapping[str, Collection[str]] | None = None,
    ) -> None:
        self.cell = cell
        self.params = params
        self.telemetry_stale_s = float(telemetry_stale_s)
        self.view_stale_s = float(view_stale_s)
        self.presence_s = float(presence_s)
        self.velocity_window_s = float(velocity_window_s)
        self.cache = bool(cache)
        #: camera -> the cameras that may take over for it when it is faulted (None: any)
        self.takeover = None if takeover is None else {c: frozenset(t) for c, t in takeover.items()}
        # ``bounds`` (the cell's box, world m) wins over ``human.bounds``; default ±10 m.
        human = human or HumanParams()
        self.human = human if bounds is None else replace(human, bounds=_bounds(bounds))
        self._lock = threading.RLock()
        self._poses: dict[str, RobotPose] = {}
        self._telemetry: dict[str, tuple[float, np.ndarray, np.ndarray]] = {}
        self._views: dict[str, _View] = {}
        self._tracks: dict[tuple[str, str], _Track] = {}
        self._last_inside: float | None = None
        #: camera -> (Unix capture time, fail) of the predictor's newest verdict on it
        self._verdicts: dict[str, tuple[float, bool]] = {}
        #: (robot key, _robot_geometry()) of the last robot state an opinion was computed at
        self._geometry: tuple | None = None

    # --- inputs ------------------------------------------------------------------------------

    def set_robot(self, pose: RobotPose) -> None:
        """Set (or replace) a robot's pose and model (the robot calibration message)."""
        with self._lock:
            old = self._poses.get(pose.robot)
            if old is not None and old.model.dof != pose.model.dof:
                self._telemetry.pop(pose.robot, None)
            self._poses[pose.robot] = pose
            self._geometry = None  # the new pose object fails every cached key too

    def update_robot(self, robot: str, t: float, q, dq) -> None:
        """One telemetry sample at monotonic ``t``. Non-finite values are dropped (the last
        good sample then goes stale); a ``q`` of the wrong size for the robot's model is a
        configuration error (ValueError)."""
        q = np.array(q, dtype=np.float64).reshape(-1)
        dq = np.array(dq, dtype=np.float64).reshape(-1)
        with self._lock:
            pose = self._poses.get(robot)
            if pose is not None and (q.size != pose.model.dof or dq.size != pose.model.dof):
                raise ValueError(
                    f"robot {robot!r}: expected {pose.model.dof} joints, got q {q.size}, "
                    f"dq {dq.size}"
                )
            if not (np.isfinite(q).all() and np.isfinite(dq).all() and math.isfinite(t)):
                return
            last = self._telemetry.get(robot)
            if last is not None and t < last[0]:
                return  # out of order: the newer sample stays
            self._telemetry[robot] = (float(t), q, dq)

    def update_camera(
        self,
        camera: str,
        t: float,
        captured_at: float,
        bodies: Sequence[Body],
        calibration: Calibration | None,
    ) -> SeparationResult:
        """One camera frame (arrival ``t`` monotonic, ``captured_at`` Unix); returns the
        cell's result after it. A frame captured before the camera's latest is ignored."""
        with self._lock:
            last = self._views.get(camera)
            if last is None or captured_at >= last.captured_at:
                self._views[camera] = self._judge(
                    camera, float(t), float(captured_at), bodies, calibration
                )
                self._forget_tracks(t)
            return self._evaluate(float(t))

    def camera_verdict(self, camera: str, captured_at: float, failed: bool) -> None:
        """The predictor's verdict on one tick of ``camera`` (``captured_at``: the Unix
        capture time of the tick's newest frame; ``failed``: P2's ``fail``). A verdict older
        than the camera's newest is ignored."""
        with self._lock:
            last = self._verdicts.get(camera)
            if last is None or captured_at >= last[0]:
                self._verdicts[camera] = (float(captured_at), bool(failed))

    def evaluate(self, now: float) -> SeparationResult:
        """The cell's result at monotonic ``now`` (also between frames)."""
        with self._lock:
            return self._evaluate(float(now))

    def robot_capsules(self) -> list[tuple[str, np.ndarray, np.ndarray, tuple[str, ...]]]:
        """For viewers (the edge's ``/live``): every robot's capsules in the world frame at
        its newest telemetry ``q``, ``(robot, ends (K, 2, 3), radii (K,), link names (K,))``;
        robots without a calibration or telemetry are left out. The lock is held only to
        take the references; the forward kinematics runs on the caller's thread."""
        with self._lock:
            robots = [(n, self._poses[n], self._telemetry.get(n)) for n in sorted(self._poses)]
        out = []
        for name, pose, sample in robots:
            if sample is None:
                continue
            ends, radii, links = pose.model.capsules(
                sample[1], world_from_base=pose.world_from_base
            )
            names = pose.model.link_names
            out.append((name, ends, radii, tuple(names[int(k)] for k in links)))
        return out

    # --- one frame ----------------------------------------------------------------------------

    def _judge(self, camera, t, captured_at, bodies, calibration) -> _View:
        occupied = len(bodies) > 0
        if calibration is None:
            status = "no_camera_calibration" if occupied else "ok"
            return _View(t, captured_at, status, occupied, [])
        transform = calibration.world_from_camera_array()
        rot, shift = transform[:3, :3], transform[:3, 3]
        judged: list[tuple[HumanCapsules, np.ndarray]] = []
        bad: Implausible | None = None
        for body in bodies:
            joints = np.asarray(body.joints, dtype=np.float64) @ rot.T + shift
            tracked = np.asarray(body.tracked)
            key = (camera, body.id)
            track = self._tracks.get(key)
            if track is None:
                track = self._tracks[key] = _Track(BoneLengths(self.human))
            track.seen = t
            problem = check_plausible(joints, tracked, self.human)
            if problem is None:
                measured = _both_tracked(tracked)
                problem = track.lengths.check(bone_lengths(joints), measured)
            if problem is not None:
                bad = bad or problem
                continue
            located = tracked > 0
            if not track.times or captured_at > track.times[-1]:
                track.times.append(captured_at)
                track.joints.append(np.where(located[:, None], joints, np.nan))
            velocity = _joint_velocities(track, captured_at, self.velocity_window_s)
            # The median sizes only the reach spheres of missing joints.
            median = None if located.all() else track.lengths.median()
            capsules = body_capsules(joints, tracked, self.human, median)
            judged.append((capsules, velocity))
        if bad is not None:
            return _View(
                t, captured_at, "implausible_skeleton", True, [], f"{bad.reason}: {bad.detail}"
            )
        return _View(t, captured_at, "ok", occupied, judged)

    def _forget_tracks(self, now: float) -> None:
        for key in [k for k, tr in self._tracks.items() if now - tr.seen > _TRACK_FORGET_S]:
            del self._tracks[key]

    # --- the cell ------------------------------------------------------------------------------

    def _evaluate(self, now: float) -> SeparationResult:
        fresh = {c: v for c, v in self._views.items() if now - v.t <= self.view_stale_s}
        captured = max((v.captured_at for v in fresh.values()), default=None)

        def unknown(reason: str) -> SeparationResult:
            return SeparationResult(
                SafetyLevel.DANGER, 0.0, None, None, None, reason, captured_at=captured
            )

        robots = set(self._poses) | set(self._telemetry)
        robot_unknown = None
        if not robots or any(r not in self._poses for r in robots):
            robot_unknown = "no_robot_calibration"
        elif any(
            (sample := self._telemetry.get(r)) is None or now - sample[0] > self.telemetry_stale_s
            for r in robots
        ):
            robot_unknown = "telemetry_stale"
        if robot_unknown is not None:
            # Where the robot is unknown, anyone in view may be near it (for rule 4 later).
            for view in fresh.values():
                if view.occupied:
                    self._saw_inside(view.t)
            return unknown(robot_unknown)
        if not fresh:
            return unknown("no_fresh_view")
        key = self._robot_key()
        if not self.cache:
            self._geometry = None  # once per evaluation, as every opinion is
        opinions: list[tuple[tuple[float, float], SeparationResult]] = []
        for view in fresh.values():
            if view.status != "ok":
                opinions.append(
                    (
                        (0.0, -math.inf),
                        SeparationResult(
                            SafetyLevel.DANGER,
                            0.0,
                            None,
                            None,
                            None,
                            view.status,
                            captured_at=view.captured_at,
                        ),
                    )
                )
                self._saw_inside(view.t)
                continue
            if not view.bodies:
                continue
            result, beyond = self._opinion(view, key)
            if result.speed_scale < 1.0:
                self._saw_inside(view.t)
            opinions.append(((result.speed_scale, beyond), result))
        uncovered = self._uncovered(fresh)
        if uncovered and not any(o[0][0] <= 0.0 for o in opinions):
            return unknown("camera_fault")
        if opinions:
            # The most restrictive camera decides; the verdict rests on every fresh view, so
            # it carries the newest fresh capture (docs/wire.md, the guard's captured_at).
            return replace(min(opinions, key=lambda o: o[0])[1], captured_at=captured)
        recent_inside = self._last_inside is not None and now - self._last_inside <= self.presence_s
        lost = any(
            v.occupied and now - v.t <= self.presence_s
            for c, v in self._views.items()
            if c not in fresh
        )
        if recent_inside or lost:
            return unknown("no_fresh_view")
        return SeparationResult(
            SafetyLevel.SAFE, 1.0, None, None, None, "nobody_seen", captured_at=captured
        )

    def _uncovered(self, fresh: dict[str, _View]) -> list[str]:
        """The faulted fresh cameras (rule 4) that no allowed working camera covers."""

        def faulted(camera: str, view: _View) -> bool:
            verdict = self._verdicts.get(camera)
            return verdict is not None and verdict[1] and not view.occupied

        down = {c for c, v in fresh.items() if faulted(c, v)}
        working = set(fresh) - down
        return sorted(
            c
            for c in down
            if not any(
                w != c and (self.takeover is None or w in self.takeover.get(c, ())) for w in working
            )
        )

    def _saw_inside(self, t: float) -> None:
        if self._last_inside is None or t > self._last_inside:
            self._last_inside = t

    def _robot_key(self) -> tuple:
        """What a separation opinion depends on besides the view: each robot's pose object
        (compared by identity), its telemetry ``q`` and ``dq`` bit for bit, the parameters."""
        robots = []
        for name in sorted(self._poses):
            _, q, dq = self._telemetry[name]
            robots.append((name, self._poses[name], q.tobytes(), dq.tobytes()))
        return (self.params, tuple(robots))

    def _opinion(self, view: _View, key: tuple) -> tuple[SeparationResult, float]:
        """The view's separation result and distance beyond ``S_p``: the cached one when it
        was computed from this view at this robot key (module docstring), else computed."""
        if self.cache and view.opinion is not None and view.opinion[0] == key:
            return view.opinion[1], view.opinion[2]
        if self._geometry is None or self._geometry[0] != key:
            self._geometry = (key, self._robot_geometry())
        result, beyond = self._separation(view, self._geometry[1])
        if self.cache:
            view.opinion = (key, result, beyond)
        return result, beyond

    def _robot_geometry(self):
        """Every robot's capsules in the world frame, with what their velocities need."""
        parts = []
        for name in sorted(self._poses):
            pose = self._poses[name]
            _, q, dq = self._telemetry[name]
            frames = pose.world_from_base @ pose.model.forward(q)
            ends, radii, links = pose.model.capsules(q, frames=frames)
            parts.append((pose, q, dq, frames, ends, radii, links))
        return parts

    def _separation(self, view: _View, robot) -> tuple[SeparationResult, float]:
        """One camera's separation result and its distance beyond ``S_p``."""
        p = self.params
        h_seg = np.concatenate([c.segments for c, _ in view.bodies])
        h_rad = np.concatenate([c.radii for c, _ in view.bodies])
        h_inf = np.concatenate([c.inferred for c, _ in view.bodies])
        h_part = [part for c, _ in view.bodies for part in c.parts]
        # Velocity of each capsule's two end joints (NaN: unknown).
        h_vel = np.concatenate([vel[c.joints] for c, vel in view.bodies])  # (H, 2, 3)
        # Each capsule's body's torso velocity: whether that person approaches.
        h_torso = np.concatenate(
            [np.broadcast_to(_torso(vel), (len(c.radii), 3)) for c, vel in view.bodies]
        )
        r_seg = np.concatenate([g[4] for g in robot])
        r_rad = np.concatenate([g[5] for g in robot])
        owner = np.concatenate([np.full(len(g[4]), k) for k, g in enumerate(robot)])
        r_link = np.concatenate([g[6] for g in robot])
        surface, _, s, _, pa, pb = capsule_distances(h_seg, h_rad, r_seg, r_rad)
        n_h, n_r = surface.shape
        gap = pb - pa
        norm = np.linalg.norm(gap, axis=-1)
        toward = np.where((norm > 1e-9)[..., None], gap / np.maximum(norm, 1e-9)[..., None], 0.0)
        # Human point velocity: interpolate along the bone.
        v_pt = (1.0 - s)[..., None] * h_vel[:, None, 0] + s[..., None] * h_vel[:, None, 1]
        v_h = np.einsum("hrj,hrj->hr", v_pt, toward)
        v_h = np.where(norm > 1e-9, v_h, np.linalg.norm(v_pt, axis=-1))  # touching: any way
        # Robot point velocity at each pair's robot point.
        v_r = np.zeros((n_h, n_r))
        for k, (pose, q, dq, frames, *_rest) in enumerate(robot):
            cols = np.flatnonzero(owner == k)
            points = pb[:, cols].reshape(-1, 3)
            links = np.broadcast_to(r_link[cols], (n_h, len(cols))).reshape(-1)
            vel = pose.model.point_velocities(q, dq, points, links, frames=frames)
            vel = vel.reshape(n_h, len(cols), 3)
            along = -np.einsum("hrj,hrj->hr", vel, toward[:, cols])
            v_r[:, cols] = np.where(norm[:, cols] > 1e-9, along, np.linalg.norm(vel, axis=-1))
        z_d = np.where(h_inf, p.z_d_inferred, p.z_d)[:, None]
        torso_toward = np.einsum("hj,hrj->hr", h_torso, toward)
        s_p = protective_distances(
            p, v_h, v_r, np.broadcast_to(z_d, surface.shape), approach=torso_toward
        )
        beyond = surface - s_p
        # The verdict is the pair with the least distance beyond its own S_p; what is reported
        # is the minimum distance and its pair (the separation), with the protective distance
        # that gives the same verdict at that distance: separation minus the least margin.
        least = float(beyond.min())
        i, j = np.unravel_index(int(np.argmin(surface)), surface.shape)
        sep = float(surface[i, j])
        prot = max(sep - least, 0.0)
        scale = speed_scale(sep, prot, p.margin) if least > 0.0 else 0.0
        pose = robot[int(owner[j])][0]
        closest = Closest(
            human_part=h_part[i],
            robot_link=pose.model.link_names[int(r_link[j])],
            human_point=_point(pa[i, j]),
            robot_point=_point(pb[i, j]),
        )
        vh = float(v_h[i, j])
        result = SeparationResult(
            level=level_of(scale),
            speed_scale=scale,
            separation_m=sep,
            protective_m=prot,
            closest=closest,
            reason="separation" if scale < 1.0 else "clear",
            v_human=vh if math.isfinite(vh) else None,
            v_robot=float(v_r[i, j]),
            captured_at=view.captured_at,
        )
        return result, least


def _bounds(bounds) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
    low, high = (tuple(float(v) for v in corner) for corner in bounds)
    if len(low) != 3 or len(high) != 3 or not all(a < b for a, b in zip(low, high, strict=True)):
        raise ValueError(f"bounds: expected ((xmin, ymin, zmin), (xmax, ymax, zmax)), got {bounds}")
    return low, high


def _point(p: np.ndarray) -> tuple[float, float, float]:
    return (float(p[0]), float(p[1]), float(p[2]))


_BONE_INDEX = np.asarray(BONES, dtype=np.intp)


def _both_tracked(tracked: np.ndarray) -> np.ndarray:
    idx = _BONE_INDEX
    return (tracked[idx[:, 0]] == _BONES_TRACKED) & (tracked[idx[:, 1]] == _BONES_TRACKED)


_TORSO = [int(Joint.SPINE_BASE), int(Joint.SPINE_MID), int(Joint.SPINE_SHOULDER)]


def _torso(velocity: np.ndarray) -> np.ndarray:
    """The torso's velocity (3,): the mean of its joints' (NaN when none is known)."""
    v = velocity[_TORSO]
    ok = np.isfinite(v[:, 0])
    return v[ok].mean(axis=0) if ok.any() else np.full(3, np.nan)


def _joint_velocities(track: _Track, now: float, window: float) -> np.ndarray:
    """Each joint's velocity (25, 3): the least-squares slope of its positions over the
    track's frames captured within ``window`` of ``now`` (NaN with fewer than two)."""
    times = np.asarray(track.times, dtype=np.float64)
    keep = times >= now - window
    if keep.sum() < 2:
        return np.full((NUM_JOINTS, 3), np.nan)
    t = times[keep]
    x = np.stack([j for j, k in zip(track.joints, keep, strict=True) if k])  # (F, 25, 3)
    w = np.isfinite(x[..., 0]).astype(np.float64)  # (F, 25)
    x = np.nan_to_num(x)
    n = w.sum(axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        t_mean = (w * t[:, None]).sum(axis=0) / n
        x_mean = (w[..., None] * x).sum(axis=0) / n[:, None]
        dt = (t[:, None] - t_mean[None]) * w
        denom = (dt * dt).sum(axis=0)
        slope = (dt[..., None] * (x - x_mean[None])).sum(axis=0) / denom[:, None]
    slope[(n < 2) | (denom < 1e-8)] = np.nan
    return slope
