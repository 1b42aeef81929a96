"""A serial arm as separation monitoring sees it: forward kinematics, collision capsules, the
velocity of points on its links.

``ArmModel`` is a chain of joints ``0..J-1``; joint ``j`` moves link ``j + 1`` relative to link
``j`` (link 0 is the base). Each joint has its origin in the parent link (``xyz``, ``rpy`` as in
URDF: ``R = Rz(yaw) Ry(pitch) Rx(roll)``), an axis in the child's frame and limits; fixed
joints carry no ``q``. Each link carries collision capsules ``(from, to, radius)`` in its own
frame (a sphere is a capsule with ``from == to``). The TCP is a transform in one link's frame.

Point velocities use the geometric Jacobian, not a finite difference of FK: exact for the
given ``q, dq``, one pass, no step size to choose.

``ArmModel.panda()`` is the Franka Panda of Franka's published description (the twin's
``edge.twin.robot`` uses the same joint origins); its link capsules are the twin's collision
model, plus the hand (palm and fingers) on the flange. ``ArmModel.from_urdf(path)`` reads any
serial arm from a URDF, so other arms are configuration.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from edge.errors import ConfigError

__all__ = [
    "PANDA_CAPSULES",
    "PANDA_LOWER",
    "PANDA_UPPER",
    "ArmModel",
    "ArmModels",
    "CapsuleSpec",
    "JointSpec",
    "rpy_matrix",
]


def rpy_matrix(rpy: Sequence[float]) -> np.ndarray:
    """URDF's fixed-axis roll-pitch-yaw: ``Rz(yaw) @ Ry(pitch) @ Rx(roll)``."""
    r, p, y = (float(v) for v in rpy)
    cr, sr = math.cos(r), math.sin(r)
    cp, sp = math.cos(p), math.sin(p)
    cy, sy = math.cos(y), math.sin(y)
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


def _transform(xyz: Sequence[float], rpy: Sequence[float]) -> np.ndarray:
    t = np.eye(4)
    t[:3, :3] = rpy_matrix(rpy)
    t[:3, 3] = np.asarray(xyz, dtype=np.float64)
    return t


@dataclass(frozen=True)
class JointSpec:
    """One joint: ``kind`` ``revolute`` or ``fixed``; origin in the parent link; axis in the
    child link's frame; limits in rad (``-inf, inf`` for continuous joints)."""

    name: str
    child: str  # the link it moves
    xyz: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)
    axis: tuple[float, float, float] = (0.0, 0.0, 1.0)
    kind: str = "revolute"
    lower: float = -math.inf
    upper: float = math.inf


@dataclass(frozen=True)
class CapsuleSpec:
    """A collision capsule in link ``link``'s frame (index into ``ArmModel.link_names``)."""

    link: int
    a: tuple[float, float, float]
    b: tuple[float, float, float]
    radius: float


@dataclass(frozen=True, eq=False)
class ArmModel:
    """A serial arm (module docstring). Build with ``panda()``, ``from_urdf()`` or directly."""

    name: str
    base: str  # link 0's name
    joints: tuple[JointSpec, ...]
    capsule_specs: tuple[CapsuleSpec, ...]
    tcp_link: int = -1  # index into link_names
    tcp_xyz: tuple[float, float, float] = (0.0, 0.0, 0.0)
    tcp_rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)
    # Derived arrays (filled in __post_init__).
    _origins: np.ndarray = field(init=False, repr=False)
    _axes: np.ndarray = field(init=False, repr=False)
    _actuated: np.ndarray = field(init=False, repr=False)
    _k: np.ndarray = field(init=False, repr=False)  # each axis's cross-product matrix
    _k2: np.ndarray = field(init=False, repr=False)
    _cap_a: np.ndarray = field(init=False, repr=False)
    _cap_b: np.ndarray = field(init=False, repr=False)
    _cap_r: np.ndarray = field(init=False, repr=False)
    _cap_link: np.ndarray = field(init=False, repr=False)
    _moves: np.ndarray = field(init=False, repr=False)
    _moves_f: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        if not self.joints:
            raise ConfigError(f"arm {self.name!r}: no joints")
        for j in self.joints:
            if j.kind not in ("revolute", "fixed"):
                raise ConfigError(f"arm {self.name!r}: joint {j.name!r} kind {j.kind!r}")
        n_links = len(self.joints) + 1
        set_ = object.__setattr__
        set_(self, "_origins", np.stack([_transform(j.xyz, j.rpy) for j in self.joints]))
        axes = np.array([j.axis for j in self.joints], dtype=np.float64)
        norms = np.linalg.norm(axes, axis=1)
        if np.any(norms < 1e-9):
            raise ConfigError(f"arm {self.name!r}: a joint axis is zero")
        set_(self, "_axes", axes / norms[:, None])
        actuated = np.array([j.kind == "revolute" for j in self.joints])
        set_(self, "_actuated", actuated)
        x, y, z = self._axes[actuated].T
        zero = np.zeros_like(x)
        k = np.stack([zero, -z, y, z, zero, -x, -y, x, zero], axis=-1).reshape(-1, 3, 3)
        set_(self, "_k", k)
        set_(self, "_k2", k @ k)
        for c in self.capsule_specs:
            if not 0 <= c.link < n_links or not c.radius >= 0:
                raise ConfigError(f"arm {self.name!r}: bad capsule {c}")
        specs = self.capsule_specs
        set_(self, "_cap_a", np.array([c.a for c in specs], dtype=np.float64).reshape(-1, 3))
        set_(self, "_cap_b", np.array([c.b for c in specs], dtype=np.float64).reshape(-1, 3))
        set_(self, "_cap_r", np.array([c.radius for c in specs], dtype=np.float64))
        set_(self, "_cap_link", np.array([c.link for c in specs], dtype=np.intp))
        # moves[l, k]: actuated joint k (q index) moves link l (every joint before it in the chain).
        q_of_joint = np.cumsum(actuated) - 1
        moves = np.zeros((n_links, int(actuated.sum())), dtype=bool)
        for j in np.flatnonzero(actuated):
            moves[j + 1 :, q_of_joint[j]] = True
        set_(self, "_moves", moves)
        set_(self, "_moves_f", moves.astype(np.float64))

    # --- description -----------------------------------------------------------------------

    @property
    def link_names(self) -> tuple[str, ...]:
        return (self.base, *(j.child for j in self.joints))

    @property
    def dof(self) -> int:
        return int(self._actuated.sum())

    @property
    def lower(self) -> np.ndarray:
        return np.array([j.lower for j in self.joints if j.kind == "revolute"])

    @property
    def upper(self) -> np.ndarray:
        return np.array([j.upper for j in self.joints if j.kind == "revolute"])

    @property
    def capsule_links(self) -> np.ndarray:
        """Link index of each capsule ``(K,)``."""
        return self._cap_link.copy()

    # --- kinematics --------------------------------------------------------------------------

    def _q(self, q) -> np.ndarray:
        q = np.asarray(q, dtype=np.float64)
        if q.shape[-1:] != (self.dof,):
            raise ValueError(f"arm {self.name!r}: expected q (..., {self.dof}), got {q.shape}")
        return q

    def forward(self, q) -> np.ndarray:
        """Link frames in the base frame: ``(n_links, 4, 4)`` for ``q (dof,)``, or
        ``(..., n_links, 4, 4)`` for a batch ``q (..., dof)``; frame 0 is the identity."""
        q = self._q(q)
        batch = q.shape[:-1]
        # Each joint's transform in its parent: origin, then the rotation about its axis.
        local = np.array(np.broadcast_to(self._origins, (*batch, *self._origins.shape)))
        s, c = np.sin(q)[..., None, None], np.cos(q)[..., None, None]
        rot = np.eye(3) + s * self._k + (1.0 - c) * self._k2  # Rodrigues, (..., dof, 3, 3)
        local[..., self._actuated, :3, :3] = local[..., self._actuated, :3, :3] @ rot
        frames = np.empty((*batch, len(self.joints) + 1, 4, 4))
        frames[..., 0, :, :] = np.eye(4)
        for j in range(len(self.joints)):
            frames[..., j + 1, :, :] = frames[..., j, :, :] @ local[..., j, :, :]
        return frames

    def tcp(self, q, world_from_base: np.ndarray | None = None) -> np.ndarray:
        """The TCP frame ``(4, 4)`` (base frame, or world with ``world_from_base``)."""
        frame = self.forward(q)[..., self.tcp_link, :, :] @ _transform(self.tcp_xyz, self.tcp_rpy)
        return frame if world_from_base is None else np.asarray(world_from_base) @ frame

    def capsules(
        self, q, world_from_base: np.ndarray | None = None, frames: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Every collision capsule at ``q``: ``(endpoints (K, 2, 3), radii (K,), link (K,))``,
        in the world frame through ``world_from_base`` (the base frame when None).
        ``frames`` (``forward(q)``) may be passed to skip recomputing them."""
        if frames is None:
            frames = self.forward(q)
        if world_from_base is not None:
            frames = np.asarray(world_from_base, dtype=np.float64) @ frames
        f = frames[self._cap_link]
        rot, pos = f[:, :3, :3], f[:, :3, 3]
        a = np.einsum("kij,kj->ki", rot, self._cap_a) + pos
        b = np.einsum("kij,kj->ki", rot, self._cap_b) + pos
        return np.stack([a, b], axis=1), self._cap_r.copy(), self._cap_link.copy()

    def point_velocities(
        self,
        q,
        dq,
        points,
        links,
        world_from_base: np.ndarray | None = None,
        frames: np.ndarray | None = None,
    ) -> np.ndarray:
        """Velocity ``(N, 3)`` (m/s) of ``points (N, 3)`` rigidly attached to ``links (N,)``.

        Geometric Jacobian: ``v = sum_k dq_k z_k x (p - o_k)`` over the revolute joints ``k``
        upstream of the point's link, with ``z_k``, ``o_k`` the joint's axis and origin; summed
        per link first as the link's twist ``(w, v0)``, so ``v = v0 + w x p``. Points and
        velocities are in the world frame through ``world_from_base`` (the base frame when
        None)."""
        q = self._q(q)
        dq = np.asarray(dq, dtype=np.float64).reshape(self.dof)
        if frames is None:
            frames = self.forward(q)
        if world_from_base is not None:
            frames = np.asarray(world_from_base, dtype=np.float64) @ frames
        joint_frames = frames[1:][self._actuated]  # a revolute joint's frame is its child's
        z = np.einsum("kij,kj->ki", joint_frames[:, :3, :3], self._axes[self._actuated])
        omega = z * dq[:, None]  # (dof, 3)
        moves = self._moves_f
        w = moves @ omega  # (n_links, 3)
        v0 = -(moves @ _cross(omega, joint_frames[:, :3, 3]))  # the velocity at the origin
        points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        links = np.asarray(links, dtype=np.intp).reshape(-1)
        return v0[links] + _cross(w[links], points)

    # --- constructors ------------------------------------------------------------------------

    @classmethod
    def panda(cls) -> ArmModel:
        """Franka's Panda (module docstring): link capsules as the twin's, plus the hand; the
        fixed base (link 0) has none, as it does not move."""
        joints = [
            JointSpec(
                f"panda_joint{i + 1}",
                f"panda_link{i + 1}",
                xyz,
                (roll, 0.0, 0.0),
                lower=lo,
                upper=hi,
            )
            for i, (xyz, roll, lo, hi) in enumerate(
                zip(_PANDA_XYZ, _PANDA_ROLL, PANDA_LOWER, PANDA_UPPER, strict=True)
            )
        ]
        joints.append(JointSpec("panda_joint8", "panda_link8", (0.0, 0.0, 0.107), kind="fixed"))
        joints.append(
            JointSpec("panda_hand_joint", "panda_hand", rpy=(0.0, 0.0, -math.pi / 4), kind="fixed")
        )
        links = [CapsuleSpec(i + 1, a, b, r) for i, (a, b, r) in enumerate(PANDA_CAPSULES)]
        hand = [CapsuleSpec(9, a, b, r) for a, b, r in _PANDA_HAND_CAPSULES]
        capsules = links + hand
        return cls(
            "panda",
            "panda_link0",
            tuple(joints),
            tuple(capsules),
            tcp_link=9,
            tcp_xyz=(0.0, 0.0, 0.1034),
        )

    @classmethod
    def from_urdf(
        cls,
        path: str | Path,
        *,
        tip: str | None = None,
        tcp: str | None = None,
        skip_meshes: bool = False,
    ) -> ArmModel:
        """A serial arm from a URDF file (module docstring).

        The chain runs from the root link to ``tip`` (default: the end of the longest chain);
        links off it (fingers, sensors) hang on their nearest chain link at their joints'
        zero position. Joints: ``revolute`` and ``continuous`` move, ``fixed`` (and
        ``prismatic``, held at 0) do not. Collision shapes become capsules: a cylinder its
        enclosing capsule (same axis and radius), a sphere a point capsule, a box the
        capsule along its longest axis that encloses it, a ``capsule`` element itself. A mesh
        cannot be bounded without reading it: ConfigError, unless ``skip_meshes`` (then that
        link is invisible to the monitor, which is the caller's decision). ``tcp`` names a
        link whose origin is the TCP (default: the tip).
        """
        return _parse_urdf(Path(path), tip=tip, tcp=tcp, skip_meshes=skip_meshes)


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise cross product of ``(N, 3)`` arrays (np.cross's axis handling costs more than
    the product at these sizes)."""
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    out[..., 0] = a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1]
    out[..., 1] = a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2]
    out[..., 2] = a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]
    return out


# Franka's description: joint origins (xyz, roll) and limits (rad); the twin's edge.twin.robot.
_PANDA_XYZ = (
    (0, 0, 0.333),
    (0, 0, 0),
    (0, -0.316, 0),
    (0.0825, 0, 0),
    (-0.0825, 0.384, 0),
    (0, 0, 0),
    (0.088, 0, 0),
)
_PANDA_ROLL = (0.0, -math.pi / 2, math.pi / 2, math.pi / 2, -math.pi / 2, math.pi / 2, math.pi / 2)
PANDA_LOWER = (-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973)
PANDA_UPPER = (2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973)
#: Collision capsules of links 1..7 in each link's frame (from, to, radius): the twin's robot
#: (edge.twin.robot) is built from these, so its collision model and ours are one.
PANDA_CAPSULES = (
    ((0, 0, -0.19), (0, 0, -0.03), 0.065),
    ((0, 0, 0), (0, -0.22, 0), 0.065),
    ((0, 0, -0.06), (0.0825, 0, 0), 0.06),
    ((0, 0, 0), (-0.0825, 0.10, 0), 0.06),
    ((0, 0.02, -0.27), (0, 0.0, -0.03), 0.06),
    ((0, 0, -0.02), (0.088, 0, 0), 0.055),
    ((0, 0, -0.03), (0, 0, 0.10), 0.045),
)
# The Franka Hand in its own frame: the palm (0.06 x 0.2 x 0.06 m box centred 0.03 m up,
# enclosed by a capsule along y) and the fingers to the TCP (0.1034 m) with some spare.
_PANDA_HAND_CAPSULES = (
    ((0, -0.075, 0.03), (0, 0.075, 0.03), 0.05),
    ((0, 0, 0.06), (0, 0, 0.11), 0.045),
)


# --- URDF --------------------------------------------------------------------------------------


def _floats(text: str | None, n: int, default: tuple[float, ...], what: str) -> tuple[float, ...]:
    if text is None:
        return default
    try:
        values = tuple(float(v) for v in text.split())
    except ValueError as exc:
        raise ConfigError(f"URDF {what}: expected {n} numbers, got {text!r}") from exc
    if len(values) != n or not all(math.isfinite(v) for v in values):
        raise ConfigError(f"URDF {what}: expected {n} finite numbers, got {text!r}")
    return values


def _origin(element: ET.Element | None, what: str) -> np.ndarray:
    if element is None:
        return np.eye(4)
    xyz = _floats(element.get("xyz"), 3, (0.0, 0.0, 0.0), f"{what} origin xyz")
    rpy = _floats(element.get("rpy"), 3, (0.0, 0.0, 0.0), f"{what} origin rpy")
    return _transform(xyz, rpy)


def _shape_capsules(collision: ET.Element, link: str, skip_meshes: bool):
    """The capsules ``(a, b, r)`` (in the link's frame) of one ``<collision>`` element."""
    frame = _origin(collision.find("origin"), f"link {link} collision")
    geometry = collision.find("geometry")
    shape = None if geometry is None or len(geometry) == 0 else geometry[0]
    if shape is None:
        raise ConfigError(f"URDF link {link}: a collision without geometry")

    def attr(name: str) -> float:
        value = _floats(shape.get(name), 1, (), f"link {link} {shape.tag} {name}")[0]
        if value < 0:
            raise ConfigError(f"URDF link {link}: {shape.tag} {name} is negative")
        return value

    if shape.tag in ("cylinder", "capsule"):
        radius, half = attr("radius"), attr("length") / 2
        a, b, r = (0.0, 0.0, -half), (0.0, 0.0, half), radius
    elif shape.tag == "sphere":
        a = b = (0.0, 0.0, 0.0)
        r = attr("radius")
    elif shape.tag == "box":
        size = np.array(_floats(shape.get("size"), 3, (), f"link {link} box size")) / 2
        axis = int(np.argmax(size))
        others = np.delete(size, axis)
        end = np.zeros(3)
        end[axis] = size[axis]
        a, b, r = tuple(-end), tuple(end), float(np.linalg.norm(others))
    elif shape.tag == "mesh":
        if skip_meshes:
            return []
        raise ConfigError(
            f"URDF link {link}: a mesh collision cannot be bounded without reading the mesh; "
            "give cylinders, spheres or boxes (or pass skip_meshes)"
        )
    else:
        raise ConfigError(f"URDF link {link}: unknown collision shape {shape.tag!r}")
    pa = frame @ np.array([*a, 1.0])
    pb = frame @ np.array([*b, 1.0])
    return [(pa[:3], pb[:3], float(r))]


def _parse_urdf(path: Path, *, tip: str | None, tcp: str | None, skip_meshes: bool) -> ArmModel:
    try:
        root = ET.parse(path).getroot()
    except (OSError, ET.ParseError) as exc:
        raise ConfigError(f"URDF {path}: cannot read it ({exc})") from exc
    if root.tag != "robot":
        raise ConfigError(f"URDF {path}: the root element is {root.tag!r}, not 'robot'")
    links = {el.get("name"): el for el in root.findall("link")}
    joints = {}
    for el in root.findall("joint"):
        parent, child = el.find("parent"), el.find("child")
        if parent is None or child is None:
            raise ConfigError(f"URDF {path}: joint {el.get('name')!r} lacks parent or child")
        joints[child.get("link")] = (el, parent.get("link"))
    roots = [name for name in links if name not in joints]
    if len(roots) != 1:
        raise ConfigError(f"URDF {path}: expected one root link, got {roots}")
    children: dict[str, list[str]] = {}
    for child, (_, parent) in joints.items():
        children.setdefault(parent, []).append(child)

    def depth(link: str) -> int:
        return 1 + max((depth(c) for c in children.get(link, [])), default=0)

    # The chain: root -> tip (given, or always the deepest child).
    chain = [roots[0]]
    if tip is not None:
        if tip not in links:
            raise ConfigError(f"URDF {path}: no link {tip!r}")
        path_up = [tip]
        while path_up[-1] != roots[0]:
            path_up.append(joints[path_up[-1]][1])
        chain = path_up[::-1]
    else:
        while children.get(chain[-1]):
            chain.append(max(children[chain[-1]], key=depth))
    index = {name: i for i, name in enumerate(chain)}

    specs = []
    for name in chain[1:]:
        el, _ = joints[name]
        kind = el.get("type")
        what = f"joint {el.get('name')}"
        origin = el.find("origin")
        xyz = _floats(None if origin is None else origin.get("xyz"), 3, (0.0,) * 3, what)
        rpy = _floats(None if origin is None else origin.get("rpy"), 3, (0.0,) * 3, what)
        axis_el = el.find("axis")
        axis = _floats(None if axis_el is None else axis_el.get("xyz"), 3, (1.0, 0.0, 0.0), what)
        limit = el.find("limit")
        if kind == "revolute":
            if limit is None:
                raise ConfigError(f"URDF {path}: revolute {what} has no limit")
            lower = _floats(limit.get("lower"), 1, (0.0,), what)[0]
            upper = _floats(limit.get("upper"), 1, (0.0,), what)[0]
            specs.append(JointSpec(el.get("name"), name, xyz, rpy, axis, "revolute", lower, upper))
        elif kind == "continuous":
            specs.append(JointSpec(el.get("name"), name, xyz, rpy, axis, "revolute"))
        elif kind in ("fixed", "prismatic"):
            specs.append(JointSpec(el.get("name"), name, xyz, rpy, axis, "fixed"))
        else:
            raise ConfigError(f"URDF {path}: {what} has unsupported type {kind!r}")

    # Every link's collisions, carried to its nearest chain ancestor at zero joint positions.
    capsules = []
    for name, el in links.items():
        shapes = [s for c in el.findall("collision") for s in _shape_capsules(c, name, skip_meshes)]
        if not shapes:
            continue
        carry, link = np.eye(4), name
        while link not in index:
            joint_el, parent = joints[link]
            carry = _origin(joint_el.find("origin"), f"joint {joint_el.get('name')}") @ carry
            link = parent
        for a, b, r in shapes:
            pa, pb = carry @ np.array([*a, 1.0]), carry @ np.array([*b, 1.0])
            capsules.append(CapsuleSpec(index[link], tuple(pa[:3]), tuple(pb[:3]), r))
    tcp_name = tcp or chain[-1]
    if tcp_name not in links:
        raise ConfigError(f"URDF {path}: no TCP link {tcp_name!r}")
    carry, link = np.eye(4), tcp_name
    while link not in index:
        joint_el, parent = joints[link]
        carry = _origin(joint_el.find("origin"), f"joint {joint_el.get('name')}") @ carry
        link = parent
    return ArmModel(
        root.get("name") or path.stem,
        chain[0],
        tuple(specs),
        tuple(capsules),
        tcp_link=index[link],
        tcp_xyz=tuple(carry[:3, 3]),
        tcp_rpy=_matrix_rpy(carry[:3, :3]),
    )


def _matrix_rpy(r: np.ndarray) -> tuple[float, float, float]:
    """The inverse of ``rpy_matrix`` (pitch within +-pi/2)."""
    pitch = math.asin(-max(-1.0, min(1.0, float(r[2, 0]))))
    if abs(math.cos(pitch)) > 1e-9:
        roll = math.atan2(float(r[2, 1]), float(r[2, 2]))
        yaw = math.atan2(float(r[1, 0]), float(r[0, 0]))
    else:  # gimbal lock: put it all in yaw
        roll, yaw = 0.0, math.atan2(float(-r[0, 1]), float(r[1, 1]))
    return (roll, pitch, yaw)


class ArmModels:
    """Arm models by the name a robot calibration gives: ``panda`` built in, others from
    their URDF (``hrc edge --robot-model NAME=URDF``); each built once."""

    def __init__(self, urdfs: dict[str, Path] | None = None) -> None:
        self.urdfs = dict(urdfs or {})
        self._built: dict[str, ArmModel] = {}

    def get(self, name: str) -> ArmModel:
        """The model named ``name``; ``LookupError`` for one neither built in nor configured."""
        model = self._built.get(name)
        if model is None:
            if name in self.urdfs:
                model = ArmModel.from_urdf(self.urdfs[name])
            elif name == "panda":
                model = ArmModel.panda()
            else:
                raise LookupError(
                    f"robot model {name!r}: not built in (panda) and not in robot_models "
                    f"({sorted(self.urdfs)})"
                )
            self._built[name] = model
        return model
