"""The twin's operator: our own articulated MJCF on the 25-joint Kinect layout, one subject
per seed.

``draw_subject`` draws a person (height 1.5-1.95 m, limb proportions, shoulder width,
clothing and skin colours, handedness, speed); ``HumanModel`` builds their articulated body
(capsules and boxes on hinge joints: a root with three slides and three hinges, two spine
joints, neck, shoulders, elbows, wrists, hips, knees, ankles) as a MuJoCo model of its own,
with one site per Kinect joint (``shared.skeleton.Joint`` names), and gives:

- ``set(qpos)`` then ``joints()``: the 25 joints in world metres (the skeleton's ground truth);
- ``solve_hand(side, target)``: damped least-squares IK of a hand onto a world point, moving
  only that arm's shoulder and elbow;
- ``proxy_mjcf()`` and ``body_poses()``: the same geoms as mocap bodies for the cell, which
  render the person and touch the robot through MuJoCo's contact dynamics while the person
  is driven kinematically (a mocap body is immovable for the solver, as a person's hand
  pushing a robot effectively is).

Local frame of the person: x forward, y to their left, z up; positive hinge angles are
flexions forward (arms raise forward, the spine and neck bend forward, knees bend back).
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from shared.skeleton import Joint

__all__ = ["HANDS", "ROOT", "HumanModel", "Subject", "draw_subject", "subject_id"]

#: Root coordinates at the start of ``qpos``: x, y (m), z offset (m), yaw, pitch, roll (rad).
ROOT = ("root_x", "root_y", "root_z", "root_yaw", "root_pitch", "root_roll")
_SIDES = ("left", "right")
#: The bodies that touch the robot (free bodies on soft welds in the cell; ``proxy_mjcf``).
HANDS = ("hand_left", "hand_right")
_DAMPING = 0.01 * np.eye(3)  # damped least squares: well-behaved at the arm's reach limit


@dataclass(frozen=True)
class Subject:
    """One person of the twin (drawn from a seed; ``id`` names them in labels)."""

    id: str
    height: float  # m
    limbs: tuple[float, float, float, float]  # scale of upper arm, forearm, thigh, shank
    shoulder: float  # scale of the shoulder width
    girth: float  # scale of the body's thickness
    shirt: tuple[float, float, float]
    trousers: tuple[float, float, float]
    skin: tuple[float, float, float]
    handedness: str  # "right" or "left"
    speed: float  # scale of how fast they move (1 = average)

    @property
    def dominant(self) -> str:
        return self.handedness

    @property
    def other(self) -> str:
        return "left" if self.handedness == "right" else "right"


def subject_id(seed: int) -> str:
    """The subject of seed ``seed`` (one subject per seed: disjoint seeds, disjoint people)."""
    return f"S{seed:05d}"


_SKINS = (
    (0.96, 0.80, 0.69),
    (0.87, 0.67, 0.52),
    (0.71, 0.51, 0.36),
    (0.49, 0.33, 0.22),
    (0.36, 0.24, 0.16),
)


def draw_subject(rng: np.random.Generator, seed: int) -> Subject:
    """A person: anthropometry about Winter's proportions, colours, handedness (10 % left)."""
    shirt = rng.uniform(0.05, 0.95, 3)
    return Subject(
        id=subject_id(seed),
        height=float(rng.uniform(1.5, 1.95)),
        limbs=tuple(float(v) for v in rng.normal(1.0, 0.03, 4)),
        shoulder=float(rng.normal(1.0, 0.05)),
        girth=float(rng.uniform(0.85, 1.25)),
        shirt=tuple(float(v) for v in shirt),
        trousers=tuple(float(v) for v in rng.uniform(0.05, 0.6, 3)),
        skin=tuple(float(v) for v in _SKINS[int(rng.integers(len(_SKINS)))]),
        handedness="left" if rng.random() < 0.1 else "right",
        speed=float(rng.uniform(0.8, 1.25)),
    )


def _v(values) -> str:
    return " ".join(f"{float(x):.6g}" for x in values)


def _rgba(colour) -> str:
    return f"{_v(colour)} 1"


class _Builder:
    """Writes the articulated body once; the proxies reuse each body's geoms."""

    def __init__(self, subject: Subject) -> None:
        self.s = subject
        self.geoms: dict[str, list[str]] = {}
        self.order: list[str] = []

    def geom(self, body: str, kind: str, colour, **attrs: str) -> None:
        extra = " ".join(f'{k}="{v}"' for k, v in attrs.items())
        # Only the hands touch the robot (P2's contacts are hand pushes, pulls and hits); a
        # kinematic arm or torso swept through a link would hit it with unbounded force.
        bits = (
            'contype="2" conaffinity="1"'
            if body.startswith("hand_")
            else 'contype="0" conaffinity="0"'
        )
        self.geoms.setdefault(body, []).append(
            f'<geom type="{kind}" rgba="{_rgba(colour)}" {extra} {bits} '
            'solref="0.04 1" solimp="0.6 0.95 0.03" friction="0.8 0.02 0.01"/>'
        )

    def build(self) -> str:
        s, H = self.s, self.s.height
        ua, fa, th, sh = (
            H * r * k for r, k in zip((0.186, 0.146, 0.245, 0.246), s.limbs, strict=True)
        )
        g = s.girth
        sw = 0.129 * H * s.shoulder
        hip_w, ankle_h, foot = 0.055 * H, 0.039 * H, 0.11 * H
        base_h = th + sh + ankle_h + 0.02 * H  # SpineBase above the floor when standing
        self.base_height = base_h
        hinge = '<joint name="{n}" type="hinge" axis="{a}" range="-3.2 3.2" limited="false"/>'
        slide = '<joint name="{n}" type="slide" axis="{a}"/>'

        def hinges(prefix: str, axes: list[tuple[str, str]]) -> str:
            return "".join(hinge.format(n=f"{prefix}_{n}", a=a) for n, a in axes)

        def site(joint: Joint, pos) -> str:
            return f'<site name="{joint.name}" pos="{_v(pos)}" size="0.01"/>'

        self.order = []

        def body(name: str, pos) -> str:
            self.order.append(name)
            return f'<body name="{name}" pos="{_v(pos)}">'

        out = [body("pelvis", (0, 0, base_h))]
        out.append(slide.format(n="root_x", a="1 0 0") + slide.format(n="root_y", a="0 1 0"))
        out.append(slide.format(n="root_z", a="0 0 1"))
        out.append(hinges("root", [("yaw", "0 0 1"), ("pitch", "0 1 0"), ("roll", "1 0 0")]))
        out.append(site(Joint.SPINE_BASE, (0, 0, 0)))
        self.geom(
            "pelvis",
            "capsule",
            s.trousers,
            fromto=f"0 {-hip_w} -0.02 0 {hip_w} -0.02",
            size=f"{0.075 * g:.4g}",
        )
        out.append(body("abdomen", (0, 0, 0.0)))
        out.append(hinges("lumbar", [("flex", "0 1 0"), ("bend", "1 0 0"), ("twist", "0 0 1")]))
        self.geom(
            "abdomen",
            "capsule",
            s.shirt,
            fromto=f"0 0 0.04 0 0 {0.12 * H:.4g}",
            size=f"{0.085 * g:.4g}",
        )
        out.append(site(Joint.SPINE_MID, (0, 0, 0.13 * H)))
        out.append(body("chest", (0, 0, 0.13 * H)))
        out.append(hinges("thorax", [("flex", "0 1 0"), ("bend", "1 0 0"), ("twist", "0 0 1")]))
        top = 0.17 * H
        self.geom(
            "chest",
            "capsule",
            s.shirt,
            fromto=f"0 {-0.6 * sw:.4g} {0.12 * H:.4g} 0 {0.6 * sw:.4g} {0.12 * H:.4g}",
            size=f"{0.075 * g:.4g}",
        )
        self.geom(
            "chest",
            "capsule",
            s.shirt,
            fromto=f"0 0 0.02 0 0 {0.11 * H:.4g}",
            size=f"{0.095 * g:.4g}",
        )
        out.append(site(Joint.SPINE_SHOULDER, (0, 0, top)))
        out.append(body("head", (0, 0, top)))
        out.append(hinges("neck", [("flex", "0 1 0"), ("bend", "1 0 0"), ("twist", "0 0 1")]))
        self.geom(
            "head", "capsule", s.skin, fromto=f"0 0 0 0 0 {0.05 * H:.4g}", size=f"{0.03 * g:.4g}"
        )
        self.geom("head", "sphere", s.skin, pos=f"0.01 0 {0.10 * H:.4g}", size=f"{0.058 * H:.4g}")
        out.append(site(Joint.NECK, (0, 0, 0.04 * H)))
        out.append(site(Joint.HEAD, (0.01, 0, 0.10 * H)))
        out.append("</body>")  # head
        for side in _SIDES:
            sign = 1.0 if side == "left" else -1.0
            j = _side_joints(side)
            out.append(body(f"upper_arm_{side}", (0, sign * sw, top - 0.015 * H)))
            out.append(
                hinges(
                    f"shoulder_{side}",
                    [("flex", "0 -1 0"), ("abduct", f"{sign:g} 0 0"), ("rotate", f"0 0 {sign:g}")],
                )
            )
            self.geom(
                f"upper_arm_{side}",
                "capsule",
                s.shirt,
                fromto=f"0 0 0 0 0 {-ua:.4g}",
                size=f"{0.045 * g:.4g}",
            )
            out.append(site(j["shoulder"], (0, 0, 0)))
            out.append(body(f"forearm_{side}", (0, 0, -ua)))
            out.append(hinge.format(n=f"elbow_{side}", a="0 -1 0"))
            self.geom(
                f"forearm_{side}",
                "capsule",
                s.skin,
                fromto=f"0 0 0 0 0 {-fa:.4g}",
                size=f"{0.035 * g:.4g}",
            )
            out.append(site(j["elbow"], (0, 0, 0)))
            out.append(body(f"hand_{side}", (0, 0, -fa)))
            out.append(hinges(f"wrist_{side}", [("flex", "0 -1 0"), ("bend", f"{sign:g} 0 0")]))
            self.geom(
                f"hand_{side}",
                "box",
                s.skin,
                pos=f"0 0 {-0.045 * H:.4g}",
                size=f"0.012 0.04 {0.045 * H:.4g}",
            )
            out.append(site(j["wrist"], (0, 0, 0)))
            out.append(site(j["hand"], (0, 0, -0.045 * H)))
            out.append(site(j["tip"], (0, 0, -0.085 * H)))  # the fingertips, at the box end
            out.append(site(j["thumb"], (0.01, sign * 0.035, -0.05 * H)))
            out.append("</body></body></body>")
        out.append("</body></body>")  # chest, abdomen
        for side in _SIDES:
            sign = 1.0 if side == "left" else -1.0
            j = _side_joints(side)
            out.append(body(f"thigh_{side}", (0, sign * hip_w, -0.02 * H)))
            out.append(
                hinges(
                    f"hip_{side}",
                    [("flex", "0 -1 0"), ("abduct", f"{sign:g} 0 0"), ("rotate", f"0 0 {sign:g}")],
                )
            )
            self.geom(
                f"thigh_{side}",
                "capsule",
                s.trousers,
                fromto=f"0 0 0 0 0 {-th:.4g}",
                size=f"{0.06 * g:.4g}",
            )
            out.append(site(j["hip"], (0, 0, 0)))
            out.append(body(f"shank_{side}", (0, 0, -th)))
            out.append(hinge.format(n=f"knee_{side}", a="0 1 0"))
            self.geom(
                f"shank_{side}",
                "capsule",
                s.trousers,
                fromto=f"0 0 0 0 0 {-sh:.4g}",
                size=f"{0.045 * g:.4g}",
            )
            out.append(site(j["knee"], (0, 0, 0)))
            out.append(body(f"foot_{side}", (0, 0, -sh)))
            out.append(hinge.format(n=f"ankle_{side}", a="0 -1 0"))
            self.geom(
                f"foot_{side}",
                "box",
                (0.15, 0.15, 0.15),
                pos=f"{0.35 * foot:.4g} 0 {-0.5 * ankle_h:.4g}",
                size=f"{0.6 * foot:.4g} 0.045 {0.5 * ankle_h:.4g}",
            )
            out.append(site(j["ankle"], (0, 0, 0)))
            out.append(site(j["foot"], (0.7 * foot, 0, -0.8 * ankle_h)))
            out.append("</body></body></body>")
        out.append("</body>")  # pelvis
        return "\n".join(out)

    def with_geoms(self, xml: str) -> str:
        # Insert every body's geoms right after its opening tag.
        for name in self.order:
            tag_start = xml.index(f'<body name="{name}" ')
            tag_end = xml.index(">", tag_start) + 1
            xml = xml[:tag_end] + "".join(self.geoms.get(name, [])) + xml[tag_end:]
        return xml


def _side_joints(side: str) -> dict[str, Joint]:
    s = side.upper()
    return {
        "shoulder": Joint[f"SHOULDER_{s}"],
        "elbow": Joint[f"ELBOW_{s}"],
        "wrist": Joint[f"WRIST_{s}"],
        "hand": Joint[f"HAND_{s}"],
        "tip": Joint[f"HAND_TIP_{s}"],
        "thumb": Joint[f"THUMB_{s}"],
        "hip": Joint[f"HIP_{s}"],
        "knee": Joint[f"KNEE_{s}"],
        "ankle": Joint[f"ANKLE_{s}"],
        "foot": Joint[f"FOOT_{s}"],
    }


class HumanModel:
    """One subject's articulated body: kinematics, IK and the cell's mocap proxies."""

    def __init__(self, subject: Subject, prefix: str = "op_") -> None:
        self.subject = subject
        self.prefix = prefix
        builder = _Builder(subject)
        self._xml_body = builder.with_geoms(builder.build())
        self._builder = builder
        self.base_height = builder.base_height
        xml = (
            f'<mujoco model="human"><compiler angle="radian"/><worldbody>{self._xml_body}'
            "</worldbody></mujoco>"
        )
        self.model = mujoco.MjModel.from_xml_string(xml)
        self.data = mujoco.MjData(self.model)
        m = self.model
        self.joint_names = [m.joint(i).name for i in range(m.njnt)]
        self.index = {name: m.joint(name).qposadr[0] for name in self.joint_names}
        self.site_ids = np.array([m.site(j.name).id for j in Joint])
        self.bodies = list(builder.order)
        self.body_ids = np.array([m.body(b).id for b in self.bodies])
        self._arm_dofs = {
            side: np.array(
                [m.joint(f"shoulder_{side}_{n}").dofadr[0] for n in ("flex", "abduct", "rotate")]
                + [m.joint(f"elbow_{side}").dofadr[0]]
            )
            for side in _SIDES
        }
        self._sites = {
            (side, kind): m.site(Joint[f"{prefix}{side.upper()}"].name).id
            for side in _SIDES
            for kind, prefix in (("hand", "HAND_"), ("tip", "HAND_TIP_"))
        }
        self._jac = np.zeros((3, m.nv))

    @property
    def nq(self) -> int:
        return self.model.nq

    def rest(self) -> np.ndarray:
        """The standing pose at the origin, facing +x."""
        return np.zeros(self.model.nq)

    def set(self, qpos: np.ndarray) -> None:
        self.data.qpos[:] = qpos
        mujoco.mj_kinematics(self.model, self.data)
        mujoco.mj_comPos(self.model, self.data)  # the Jacobians need it

    def joints(self) -> np.ndarray:
        """(25, 3) world positions of the Kinect joints of the last ``set`` pose."""
        return self.data.site_xpos[self.site_ids].copy()

    def body_poses(self) -> tuple[np.ndarray, np.ndarray]:
        """World positions (B, 3) and quaternions (B, 4) of the bodies, proxy order."""
        return self.data.xpos[self.body_ids].copy(), self.data.xquat[self.body_ids].copy()

    def forward(self) -> np.ndarray:
        """The chest's forward direction (unit, horizontal) of the last pose."""
        x = self.data.xmat[self.model.body("chest").id].reshape(3, 3)[:, 0].copy()
        x[2] = 0.0
        return x / max(float(np.linalg.norm(x)), 1e-9)

    def solve_hand(
        self, qpos: np.ndarray, side: str, target, iterations: int = 8, point: str = "hand"
    ) -> np.ndarray:
        """``qpos`` with the ``side`` arm moved so its hand joint (``point="tip"``: the hand
        tip) reaches ``target`` (world m), as near as the arm allows (damped least squares;
        other joints untouched)."""
        qpos = np.array(qpos, dtype=np.float64)
        dofs = self._arm_dofs[side]
        site = self._sites[(side, point)]
        target = np.asarray(target, dtype=np.float64)
        for _ in range(iterations):
            self.set(qpos)
            error = target - self.data.site_xpos[site]
            if float(error @ error) < 4e-6:  # within 2 mm
                break
            mujoco.mj_jacSite(self.model, self.data, self._jac, None, site)
            J = self._jac[:, dofs]
            step = J.T @ np.linalg.solve(J @ J.T + _DAMPING, error)
            # dof and qpos addresses agree for hinge and slide joints.
            qpos[dofs] += np.clip(step, -0.3, 0.3)
            elbow = dofs[-1]
            qpos[elbow] = np.clip(qpos[elbow], 0.0, 2.6)
        self.set(qpos)
        return qpos

    def proxy_mjcf(self) -> tuple[str, str]:
        """The person for the cell scene as MJCF ``(bodies, equality constraints)``.

        Every segment is a mocap body with the same geoms (``{prefix}{body}``), except the
        hands: each is a free body (0.4 kg, gravity compensated) held to an invisible mocap
        target (``{prefix}{hand}_target``) by a soft weld, a spring of several hundred N/m
        like a human arm's. A hand pressing the robot therefore yields as an arm does, and
        the force on the link is bounded by how far the target is behind the surface.
        """
        out, welds = [], []
        for name in self.bodies:
            geoms = "".join(self._builder.geoms.get(name, []))
            if name in HANDS:
                out.append(
                    f'<body name="{self.prefix}{name}_target" mocap="true"/>'
                    f'<body name="{self.prefix}{name}" gravcomp="1"><freejoint/>'
                    '<inertial pos="0 0 0" mass="0.4" diaginertia="0.001 0.001 0.0005"/>'
                    f"{geoms.replace(' mass=', ' density=')}</body>"
                )
                welds.append(
                    f'<weld body1="{self.prefix}{name}" body2="{self.prefix}{name}_target" '
                    'solref="0.05 1"/>'
                )
            else:
                out.append(f'<body name="{self.prefix}{name}" mocap="true">{geoms}</body>')
        return "\n".join(out), "\n".join(welds)
