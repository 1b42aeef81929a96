"""The simulated cell in motion: MuJoCo physics at 1 kHz, the robot's control loop, the
person's pose, contact ground truth, robot telemetry and camera images.

``World.tick()`` advances one control period: it measures the arm (``q``, ``dq`` with
encoder noise), runs the joint-impedance controller on the nominal model, steps the physics
(MuJoCo contact dynamics between the person's mocap geoms and links 5/6), records the
measured joint torque ``tau_j`` (applied torque plus sensor noise) and updates the momentum
observer's ``tau_ext``. ``set_person`` moves the person's proxies (the behaviours call it at
``PERSON_HZ``); ``render`` draws a camera. Every random draw comes from the generator given.
"""

from __future__ import annotations

import copy
import os
from dataclasses import dataclass

# Headless rendering: EGL unless the caller chose (osmesa is the fallback; docs/twin.md).
os.environ.setdefault("MUJOCO_GL", "egl")

import mujoco
import numpy as np

from edge.twin.cameras import OCCLUSION_MARGIN, CameraSpec
from edge.twin.human import HANDS, HumanModel
from edge.twin.labels import RobotGeometry
from edge.twin.render import CameraRenderer
from edge.twin.robot import (
    CONTROL_HZ,
    HOME,
    JOINT_NAMES,
    LINK_NAMES,
    ImpedanceController,
    MomentumObserver,
    draw_truth,
)
from edge.twin.robot_motion import SLOW, RobotMotion
from edge.twin.scene import ROBOT_BASE, ROBOT_YAW, cell_mjcf

__all__ = ["PERSON_HZ", "TELEMETRY_HZ", "Sample", "World"]

TELEMETRY_HZ = 200
PERSON_HZ = 200
DT = 1.0 / CONTROL_HZ
#: Measurement noise of the arm's sensors (standard deviations).
Q_NOISE, DQ_NOISE, TAU_NOISE = 2e-5, 5e-4, 0.06  # the Panda filters dq
_NOISE_BLOCK = CONTROL_HZ


@dataclass(frozen=True)
class Sample:
    """One telemetry sample as the robot reports it."""

    t: float
    tau_j: np.ndarray
    tau_ext: np.ndarray
    q: np.ndarray
    dq: np.ndarray


class World:
    """One cell: the true arm, its controller and observer, a person, cameras."""

    def __init__(
        self,
        rng: np.random.Generator,
        person: HumanModel,
        cameras: list[CameraSpec],
        *,
        start: float = 0.0,
        program: str = "pick_and_place",
        person_hz: float = PERSON_HZ,
    ) -> None:
        self.rng = rng
        (self._noise_rng,) = rng.spawn(1)
        self._noise = np.zeros((0, 3, 7))
        self.person = person
        self.cameras = cameras
        self.truth = draw_truth(rng)
        xml = cell_mjcf(rng, truth=self.truth, people=[person], cameras=cameras)
        self.model = mujoco.MjModel.from_xml_string(xml)
        self.data = mujoco.MjData(self.model)
        m = self.model
        # The arm's joints come first (then only the people's free hands): slices, not lists.
        if [m.joint(j).qposadr[0] for j in JOINT_NAMES] != list(range(7)):
            raise AssertionError("the cell's first joints must be the arm's, in order")
        self._qadr = self._dadr = slice(0, 7)
        target = {b: f"{b}_target" if b in HANDS else b for b in person.bodies}
        self._mocap = np.array(
            [m.body(person.prefix + target[b]).mocapid[0] for b in person.bodies], dtype=int
        )
        # Each free hand: its qpos (position, quaternion) and dof addresses.
        self._hands = [
            (
                person.bodies.index(h),
                m.joint(m.body(person.prefix + h).jntadr[0]).qposadr[0],
                m.joint(m.body(person.prefix + h).jntadr[0]).dofadr[0],
            )
            for h in HANDS
        ]
        self._hand_geoms = {
            g: k
            for k, h in enumerate(HANDS)
            for g in range(m.ngeom)
            if m.geom_bodyid[g] == m.body(person.prefix + h).id
        }
        self._person_dt = 1.0 / person_hz
        self._link_body = [m.body(n).id for n in LINK_NAMES]
        self._link_geom = {m.geom(f"{n}_shell").id: i + 1 for i, n in enumerate(LINK_NAMES)}
        proxy_bodies = {m.body(person.prefix + b).id for b in person.bodies}
        self._person_geoms = {g for g in range(m.ngeom) if m.geom_bodyid[g] in proxy_bodies}
        self._tcp = m.site("panda_tcp").id
        # The robot's parts for the true separation: each link's shell and the hand's geoms.
        hand = m.body("panda_hand").id
        self._robot_parts = [(g, f"link{i}") for g, i in self._link_geom.items()] + [
            (g, "hand") for g in range(m.ngeom) if m.geom_bodyid[g] == hand
        ]
        self._person_parts = sorted(
            (g, m.body(m.geom_bodyid[g]).name.removeprefix(person.prefix))
            for g in self._person_geoms
        )
        self._fromto = np.zeros(6)
        self.controller = ImpedanceController()
        self.observer = MomentumObserver()
        self.motion = RobotMotion(program)
        self.data.qpos[self._qadr] = HOME
        mujoco.mj_forward(m, self.data)
        self.t = float(start)
        self._steps = 0
        self.tau_j = np.zeros(7)
        self.tau_ext = np.zeros(7)
        self.q_meas = HOME.copy()
        self.dq_meas = np.zeros(7)
        self._force = np.zeros(6)
        self._renderers: dict[tuple[int, int], CameraRenderer] = {}
        self._preview: mujoco.MjData | None = None

    # --- the person -----------------------------------------------------------------------

    def set_person(self, qpos: np.ndarray) -> None:
        """Pose the person (their model's ``qpos``) and move the proxies there."""
        self.person.set(qpos)
        pos, quat = self.person.body_poses()
        self.data.mocap_pos[self._mocap] = pos
        self.data.mocap_quat[self._mocap] = quat
        touching = self._touching_hands()
        for k, (body, qadr, dadr) in enumerate(self._hands):
            # A free hand sits on its target, moving with it; only while it touches the robot
            # does the soft weld let it yield (so the skeleton and the image agree elsewhere).
            if k in touching:
                continue
            d = self.data
            velocity = (pos[body] - d.qpos[qadr : qadr + 3]) * (1.0 / self._person_dt)
            d.qpos[qadr : qadr + 3] = pos[body]
            d.qpos[qadr + 3 : qadr + 7] = quat[body]
            d.qvel[dadr : dadr + 6] = 0.0
            if np.linalg.norm(velocity) < 5.0:  # not a jump (the start, back into the cell)
                d.qvel[dadr : dadr + 3] = velocity

    def _touching_hands(self) -> set[int]:
        """Which of the person's hands (indices into ``HANDS``) touch the robot now."""
        d, out = self.data, set()
        for i in range(d.ncon):
            c = d.contact[i]
            for g in (int(c.geom1), int(c.geom2)):
                hand = self._hand_geoms.get(g)
                if hand is not None:
                    out.add(hand)
        return out

    def hide_person(self) -> None:
        """Move the person out of the cell (far below the floor: in nobody's view)."""
        self.data.mocap_pos[self._mocap] = (0.0, 0.0, -20.0)
        for _, qadr, dadr in self._hands:
            self.data.qpos[qadr : qadr + 3] = (0.0, 0.0, -20.0)
            self.data.qvel[dadr : dadr + 6] = 0.0

    def place_occluder(self, camera: int | None) -> None:
        """Stand the panel 0.6 m in front of camera ``camera`` (None: put it away)."""
        mocap = self.model.body("occluder").mocapid[0]
        if camera is None:
            self.data.mocap_pos[mocap] = (0.0, 0.0, -20.0)
            return
        cam = self.cameras[camera]
        self.data.mocap_pos[mocap] = cam.position + 0.6 * cam.R[2]
        right, forward = cam.R[0], cam.R[2]
        frame = np.stack([right, forward, np.cross(right, forward)], axis=1)
        quat = np.zeros(4)
        mujoco.mju_mat2Quat(quat, frame.reshape(-1))
        self.data.mocap_quat[mocap] = quat

    def visible(self, camera: int, points: np.ndarray) -> np.ndarray:
        """Which world ``points`` camera ``camera`` sees: nothing nearer along the ray from
        the camera than the point less ``OCCLUSION_MARGIN`` (the person's own body counts,
        as a Kinect reports a joint behind the torso as inferred)."""
        cam = self.cameras[camera]
        mujoco.mj_kinematics(self.model, self.data)
        out = np.zeros(len(points), dtype=bool)
        geom = np.zeros(1, dtype=np.int32)
        for i, p in enumerate(points):
            ray = p - cam.position
            dist = float(np.linalg.norm(ray))
            hit = mujoco.mj_ray(self.model, self.data, cam.position, ray / dist, None, 1, -1, geom)
            out[i] = hit < 0 or hit > dist - OCCLUSION_MARGIN
        return out

    # --- the robot --------------------------------------------------------------------------

    def tick(self) -> None:
        """One control period: measure, control, step the physics, observe."""
        d = self.data
        k = self._steps % _NOISE_BLOCK
        if k == 0:  # noise drawn a second at a time: one generator call, not three a tick
            self._noise = self._noise_rng.normal(0.0, 1.0, (_NOISE_BLOCK, 3, 7))
            self._noise *= np.array([Q_NOISE, DQ_NOISE, TAU_NOISE])[:, None]
        noise = self._noise[k]
        q = d.qpos[self._qadr] + noise[0]
        dq = d.qvel[self._dadr] + noise[1]
        q_d, dq_d = self.motion.step(DT)
        tau, M, bias = self.controller.torque(q, dq, q_d, dq_d)
        d.ctrl[:7] = tau
        mujoco.mj_step(self.model, d)
        self.tau_j = d.actuator_force + noise[2]
        self.tau_ext = self.observer.update(dq, self.tau_j, M, bias)
        self.q_meas, self.dq_meas = q, dq
        self._steps += 1
        self.t += DT

    def sample(self) -> Sample:
        """The telemetry sample of the last tick (what the robot reports)."""
        return Sample(
            self.t, self.tau_j.copy(), self.tau_ext.copy(), self.q_meas.copy(), self.dq_meas.copy()
        )

    def contact(self) -> tuple[int | None, float]:
        """Ground truth: the link (5 or 6) the person presses hardest, and the total normal
        force on links 5 and 6 (N); ``(None, 0)`` without contact."""
        d = self.data
        forces = {5: 0.0, 6: 0.0}
        for i in range(d.ncon):
            c = d.contact[i]
            g1, g2 = int(c.geom1), int(c.geom2)
            link = self._link_geom.get(g1) or self._link_geom.get(g2)
            other = g2 if g1 in self._link_geom else g1
            if link in forces and other in self._person_geoms:
                mujoco.mj_contactForce(self.model, d, i, self._force)
                forces[link] += abs(float(self._force[0]))
        total = forces[5] + forces[6]
        if total <= 0.0:
            return None, 0.0
        return (5 if forces[5] >= forces[6] else 6), total

    def separation(self, max_m: float = 10.0) -> tuple[float, str, str] | None:
        """Ground truth: the minimum distance (m, 0 when touching) between any geom of the
        person and any of the robot's (link shells, hand), with the body part and robot part
        at it; None when the person is out of the cell or farther than ``max_m``. MuJoCo's
        own distance (``mj_geomDistance``) on the geoms the physics and the images use."""
        m, d = self.model, self.data
        mujoco.mj_kinematics(m, d)
        best = None
        for g1, human in self._person_parts:
            for g2, robot in self._robot_parts:
                dist = mujoco.mj_geomDistance(m, d, g1, g2, max_m, self._fromto)
                if dist < max_m and (best is None or dist < best[0]):
                    best = (float(dist), human, robot)
        if best is None:
            return None
        return max(best[0], 0.0), best[1], best[2]

    def external_force(self, link: int, force: np.ndarray, point: np.ndarray) -> None:
        """Apply a known world-frame force at a world point of ``link`` (tests, calibration)."""
        body = self._link_body[link - 1]
        self.data.qfrc_applied[:] = 0.0
        mujoco.mj_applyFT(
            self.model,
            self.data,
            np.asarray(force, dtype=np.float64),
            np.zeros(3),
            np.asarray(point, dtype=np.float64),
            body,
            self.data.qfrc_applied,
        )

    def geometry(self) -> RobotGeometry:
        """The robot's link capsules (world), TCP and whether it is slowed or moving."""
        m, d = self.model, self.data
        capsules = []
        for body in self._link_body:
            g = next(g for g in self._link_geom if m.geom_bodyid[g] == body)
            centre, axis = d.geom_xpos[g], d.geom_xmat[g].reshape(3, 3)[:, 2]
            half = float(m.geom_size[g][1])
            capsules.append((centre - half * axis, centre + half * axis, float(m.geom_size[g][0])))
        return RobotGeometry(
            capsules=tuple(capsules),
            tcp=d.site_xpos[self._tcp].copy(),
            slowed=self.motion.scale <= SLOW * 1.25,
            moving=bool(np.abs(d.qvel[self._dadr]).max() > 0.05),
        )

    def preview(self, link: int, local: np.ndarray, seconds: float, step: float = 0.01):
        """Where a point of ``link`` (its frame) will be if the program runs on at the current
        speed: ``(times from now, world points, link z axes)``, from the nominal kinematics."""
        motion = copy.deepcopy(self.motion)
        m = self.controller.model.model
        if self._preview is None:
            self._preview = mujoco.MjData(m)
        d = self._preview
        body = m.body(LINK_NAMES[link - 1]).id
        c, s = np.cos(ROBOT_YAW), np.sin(ROBOT_YAW)
        base_R = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        times, points, axes = [], [], []
        per = max(1, round(step / DT))
        for k in range(1, round(seconds / DT) + 1):
            q_d, _ = motion.step(DT)
            if k % per:
                continue
            d.qpos[:] = q_d
            mujoco.mj_kinematics(m, d)
            R = d.xmat[body].reshape(3, 3)
            times.append(k * DT)
            points.append(base_R @ (d.xpos[body] + R @ local) + ROBOT_BASE)
            axes.append(base_R @ R[:, 2])
        return np.array(times), np.array(points), np.array(axes)

    def link_point(self, link: int, local: np.ndarray) -> np.ndarray:
        """A point given in ``link``'s frame, in world coordinates now."""
        body = self._link_body[link - 1]
        return self.data.xpos[body] + self.data.xmat[body].reshape(3, 3) @ np.asarray(local)

    # --- cameras ------------------------------------------------------------------------------

    def render(self, index: int, depth: bool = True) -> tuple[np.ndarray, np.ndarray | None]:
        """RGB (H, W, 3) uint8 and depth (H, W) metres (None unless ``depth``) of camera
        ``index`` now."""
        cam = self.cameras[index]
        renderer = self._renderers.get((cam.width, cam.height))
        if renderer is None:
            renderer = CameraRenderer(self.model, cam.width, cam.height)
            self._renderers[(cam.width, cam.height)] = renderer
        mujoco.mj_kinematics(self.model, self.data)  # the person moved since the last step
        mujoco.mj_camlight(self.model, self.data)
        return renderer.render(self.data, self.model.camera(cam.id).id, depth)

    def close(self) -> None:
        for renderer in self._renderers.values():
            renderer.close()
        self._renderers.clear()
