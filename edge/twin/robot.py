"""The twin's Franka Panda: our own MJCF from the identified inertials, a 1 kHz joint-impedance
controller and a generalised-momentum observer of the external torques.

Kinematics (joint frames, axes, limits) and inertials (mass, centre of mass, inertia about it,
in each link's frame) are the franka_ros description's (its identified parameters, as PyPI's
``example-robot-data`` ships them; DESIGN.md section 11), written here as numbers; collision
shapes are our own capsules around each link (the meshes are not needed), shared with the
edge's Panda model (``edge.separation.robot``: joint limits and capsules are defined there).
Joint armature 0.1 and MuJoCo's ``implicitfast`` integrator keep the 1 kHz PD +
gravity-compensation loop stable.

Two models are built from one description:

- the **nominal** model (``nominal_model``): what the robot's controller and observer believe,
  the identified parameters as they are;
- the **true** arm in the cell (``robot_mjcf(truth=...)``): masses and centres of mass off by
  a few per cent/millimetres, and joint friction the nominal model lacks, drawn per recording
  (``draw_truth``), so the observer's no-contact residual is the small non-zero bound a real
  Panda shows rather than exactly zero.

``tau_j`` (the joint torque sensors) is the applied motor torque plus sensor noise;
``tau_ext`` is the observer's residual from measured ``q``, ``dq``, ``tau_j`` and the nominal
model only, never the simulator's contact forces.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from edge.separation.robot import PANDA_CAPSULES, PANDA_LOWER, PANDA_UPPER

__all__ = [
    "CONTROL_HZ",
    "DAMPING",
    "EFFORT",
    "HOME",
    "LINK_NAMES",
    "STIFFNESS",
    "ImpedanceController",
    "MomentumObserver",
    "RobotTruth",
    "draw_truth",
    "nominal_model",
    "robot_mjcf",
]

CONTROL_HZ = 1000
DOF = 7
LINK_NAMES = tuple(f"panda_link{i}" for i in range(1, 8))
JOINT_NAMES = tuple(f"panda_joint{i}" for i in range(1, 8))
#: The usual ready pose of the Panda (rad).
HOME = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])
#: Joint torque limits (N m), the description's ``effort``.
EFFORT = np.array([87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0])
#: Joint-impedance gains: Franka's joint impedance example (N m/rad, N m s/rad).
STIFFNESS = np.array([600.0, 600.0, 600.0, 600.0, 250.0, 150.0, 50.0])
DAMPING = np.array([50.0, 50.0, 50.0, 50.0, 30.0, 25.0, 15.0])
ARMATURE = 0.1

# Joint limits and collision capsules are the edge's Panda model's (one description: the
# separation monitor measures against the same shapes the twin's physics and images use).
_LOWER, _UPPER, _CAPSULES = PANDA_LOWER, PANDA_UPPER, PANDA_CAPSULES
# Per link: joint origin in the parent (xyz, roll about x), mass, centre of mass,
# inertia about it (ixx iyy izz ixy ixz iyz).
_LINKS = (
    (
        (0, 0, 0.333),
        0.0,
        4.970684,
        (0.003875, 0.002081, -0.04762),
        (0.70337, 0.70661, 0.009117, -0.000139, 0.006772, 0.019169),
    ),
    (
        (0, 0, 0),
        -np.pi / 2,
        0.646926,
        (-0.003141, -0.02872, 0.003495),
        (0.007962, 0.02811, 0.025995, -0.003925, 0.010254, 0.000704),
    ),
    (
        (0, -0.316, 0),
        np.pi / 2,
        3.228604,
        (0.027518, 0.039252, -0.066502),
        (0.037242, 0.036155, 0.01083, -0.004761, -0.011396, -0.012805),
    ),
    (
        (0.0825, 0, 0),
        np.pi / 2,
        3.587895,
        (-0.05317, 0.104419, 0.027454),
        (0.025853, 0.019552, 0.028323, 0.007796, -0.001332, 0.008641),
    ),
    (
        (-0.0825, 0.384, 0),
        -np.pi / 2,
        1.225946,
        (-0.011953, 0.041065, -0.038437),
        (0.035549, 0.029474, 0.008627, -0.002117, -0.004037, 0.000229),
    ),
    (
        (0, 0, 0),
        np.pi / 2,
        1.666555,
        (0.060149, -0.014117, -0.010517),
        (0.001964, 0.004354, 0.005433, 0.000109, -0.001158, 0.000341),
    ),
    (
        (0.088, 0, 0),
        np.pi / 2,
        0.735522,
        (0.010517, -0.004252, 0.061597),
        (0.012516, 0.010027, 0.004815, -0.000428, -0.001196, -0.000741),
    ),
)
#: The hand (0.73 kg, plus the fingers) on the flange, 0.107 m along link 7's z.
_HAND_MASS = 0.76
#: The tool centre point, 0.1034 m beyond the hand's base.
TCP_OFFSET = 0.107 + 0.1034
_FRICTION = 0.15  # N m: typical unmodelled static joint friction of the true arm (max)


@dataclass(frozen=True)
class RobotTruth:
    """How the simulated arm differs from the nominal model (drawn per recording)."""

    mass_scale: tuple[float, ...] = (1.0,) * DOF
    com_shift: tuple[tuple[float, float, float], ...] = ((0.0, 0.0, 0.0),) * DOF
    friction: tuple[float, ...] = (0.0,) * DOF  # N m (MuJoCo frictionloss)
    damping: tuple[float, ...] = (0.0,) * DOF  # N m s / rad, viscous


def draw_truth(rng: np.random.Generator) -> RobotTruth:
    """Identification errors of a few per cent and unmodelled friction."""
    return RobotTruth(
        mass_scale=tuple(float(v) for v in 1.0 + rng.normal(0.0, 0.01, DOF)),
        com_shift=tuple(tuple(float(v) for v in rng.normal(0.0, 0.002, 3)) for _ in range(DOF)),
        friction=tuple(float(v) for v in rng.uniform(0.02, _FRICTION, DOF)),
        damping=tuple(float(v) for v in rng.uniform(0.02, 0.1, DOF)),
    )


def _v(values) -> str:
    return " ".join(f"{float(x):.9g}" for x in values)


def robot_mjcf(
    *,
    truth: RobotTruth | None = None,
    base_pos: tuple[float, float, float] = (0.0, 0.0, 0.0),
    base_yaw: float = 0.0,
    colour: str = "0.92 0.92 0.92 1",
    collide: tuple[int, int] = (0, 0),
) -> tuple[str, str]:
    """The Panda as MJCF fragments ``(worldbody, actuators)``; ``truth`` None = nominal.

    ``collide`` is ``(contype, conaffinity)`` of links 5 and 6 (the only links the twin's
    people may touch: P2's contact classes); the other links never collide.
    """
    truth = truth or RobotTruth()
    out = [
        f'<body name="panda_link0" pos="{_v(base_pos)}" euler="0 0 {base_yaw:.9g}">',
        '<geom type="cylinder" size="0.07 0.07" pos="0 0 0.07" contype="0" conaffinity="0" '
        'rgba="0.9 0.9 0.9 1" mass="0"/>',
    ]
    closes = ["</body>"]
    for i, (pos, roll, mass, com, inertia) in enumerate(_LINKS):
        m = mass * truth.mass_scale[i]
        c = np.add(com, truth.com_shift[i])
        contype, conaffinity = collide if i in (4, 5) else (0, 0)
        a, b, r = _CAPSULES[i]
        out += [
            f'<body name="{LINK_NAMES[i]}" pos="{_v(pos)}" euler="{roll:.12g} 0 0">',
            f'<inertial pos="{_v(c)}" mass="{m:.9g}" fullinertia="{_v(np.multiply(inertia, m / mass))}"/>',  # noqa: E501
            f'<joint name="{JOINT_NAMES[i]}" axis="0 0 1" range="{_LOWER[i]} {_UPPER[i]}" '
            f'armature="{ARMATURE}" damping="{truth.damping[i]:.9g}" '
            f'frictionloss="{truth.friction[i]:.9g}"/>',
            f'<geom name="{LINK_NAMES[i]}_shell" type="capsule" fromto="{_v(a)} {_v(b)}" '
            f'size="{r}" rgba="{colour}" contype="{contype}" conaffinity="{conaffinity}" '
            'mass="0"/>',
        ]
        closes.append("</body>")
    out += [
        '<body name="panda_hand" pos="0 0 0.107" euler="0 0 -0.785398163">',
        f'<inertial pos="-0.01 0 0.03" mass="{_HAND_MASS}" diaginertia="0.001 0.0025 0.0017"/>',
        '<geom type="box" size="0.03 0.1 0.03" pos="0 0 0.03" rgba="0.25 0.25 0.25 1" '
        'contype="0" conaffinity="0" mass="0"/>',
        '<geom type="box" size="0.01 0.01 0.025" pos="0 0.03 0.085" rgba="0.3 0.3 0.3 1" '
        'contype="0" conaffinity="0" mass="0"/>',
        '<geom type="box" size="0.01 0.01 0.025" pos="0 -0.03 0.085" rgba="0.3 0.3 0.3 1" '
        'contype="0" conaffinity="0" mass="0"/>',
        '<site name="panda_tcp" pos="0 0 0.1034" size="0.01"/>',
        "</body>",
    ]
    actuators = [
        f'<motor name="{j}_motor" joint="{j}" gear="1" ctrllimited="true" ctrlrange="{-e} {e}"/>'
        for j, e in zip(JOINT_NAMES, EFFORT, strict=True)
    ]
    return "\n".join(out + closes[::-1]), "\n".join(actuators)


def nominal_model() -> mujoco.MjModel:
    """The robot alone as its controller models it (identified parameters, no friction)."""
    body, actuators = robot_mjcf()
    xml = (
        '<mujoco model="panda_nominal"><compiler angle="radian"/>'
        '<option timestep="0.001" integrator="implicitfast"/>'
        f"<worldbody>{body}</worldbody><actuator>{actuators}</actuator></mujoco>"
    )
    return mujoco.MjModel.from_xml_string(xml)


class _Nominal:
    """The nominal model evaluated at a measured state: mass matrix and bias forces."""

    def __init__(self) -> None:
        self.model = nominal_model()
        self.data = mujoco.MjData(self.model)
        self.M = np.zeros((DOF, DOF))

    def evaluate(self, q: np.ndarray, dq: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(M(q), C(q, dq) dq + g(q))`` of the nominal model."""
        d = self.data
        d.qpos[:] = q
        d.qvel[:] = dq
        mujoco.mj_fwdPosition(self.model, d)
        mujoco.mj_fwdVelocity(self.model, d)
        mujoco.mj_fullM(self.model, d, self.M)
        return self.M, d.qfrc_bias.copy()


class ImpedanceController:
    """``tau = K (q_d - q) + D (dq_d - dq) + C dq + g``, on the nominal model, clipped to the
    torque limits. ``model`` is shared with the observer (one evaluation per tick)."""

    def __init__(self, stiffness=STIFFNESS, damping=DAMPING) -> None:
        self.stiffness = np.asarray(stiffness, dtype=np.float64)
        self.damping = np.asarray(damping, dtype=np.float64)
        self.model = _Nominal()

    def torque(self, q, dq, q_d, dq_d) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(tau, M, bias)``: the command for measured ``q, dq`` and the nominal terms."""
        M, bias = self.model.evaluate(q, dq)
        tau = self.stiffness * (q_d - q) + self.damping * (dq_d - dq) + bias
        return np.minimum(np.maximum(tau, -EFFORT), EFFORT), M, bias


class MomentumObserver:
    """The generalised-momentum observer (De Luca and Mattone; the estimate the Panda reports).

    With ``p = M(q) dq`` and ``beta = g - C^T dq``, ``dp/dt = tau + tau_ext - beta``; the
    residual ``r = K_O (p - p0 - integral(tau - beta + r) dt)`` obeys ``dr/dt = K_O (tau_ext -
    r)``: a first-order filter of the external torque with time constant ``1 / K_O``.
    ``C^T dq = dM/dt dq - C dq`` uses the finite difference of ``M`` over one tick.
    """

    def __init__(self, gain: float = 60.0, dt: float = 1.0 / CONTROL_HZ) -> None:
        self.gain = gain
        self.dt = dt
        self.r = np.zeros(DOF)
        self._integral = np.zeros(DOF)
        self._p0: np.ndarray | None = None
        self._M_prev = np.zeros((DOF, DOF))
        self._last = (np.zeros(DOF), np.zeros(DOF))

    def update(self, dq: np.ndarray, tau: np.ndarray, M: np.ndarray, bias: np.ndarray):
        """Advance one tick with the state's ``M``, ``bias = C dq + g`` and the measured joint
        torque ``tau`` applied over the tick that follows; returns the residual (N m)."""
        p = M @ dq
        if self._p0 is None:
            self._p0 = p
            beta = bias
        else:
            tau_prev, beta_prev = self._last
            self._integral += (tau_prev - beta_prev + self.r) * self.dt
            self.r = self.gain * (p - self._p0 - self._integral)
            beta = bias - (p - self._M_prev @ dq) / self.dt  # bias - dM/dt dq
        self._M_prev = M.copy()
        self._last = (tau.copy(), beta)
        return self.r
