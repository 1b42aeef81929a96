"""The Panda's control loop and momentum observer in the simulated cell (real MuJoCo)."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from edge.twin.human import HumanModel, draw_subject
from edge.twin.robot import EFFORT, HOME, ImpedanceController, nominal_model
from edge.twin.world import World

#: With no contact, |tau_ext| stays under this on every joint while the arm runs its program
#: (identification errors, friction and sensor noise; docs/twin.md).
NO_CONTACT_BOUND = 1.0
#: A known external force is recovered within 10 % of the largest expected torque plus this.
WRENCH_TOLERANCE = 0.4


@pytest.fixture
def world():
    rng = np.random.default_rng(11)
    person = HumanModel(draw_subject(rng, 11))
    w = World(rng, person, [])
    q = person.rest()
    q[person.index["root_y"]] = -3.5  # far from the robot
    w.set_person(q)
    yield w
    w.close()


def test_the_identified_masses_are_the_descriptions(world):
    masses = [nominal_model().body(f"panda_link{i}").mass[0] for i in range(1, 8)]
    np.testing.assert_allclose(masses, [4.970684, 0.646926, 3.228604, 3.587895, 1.225946,
                                        1.666555, 0.735522], rtol=1e-6)  # fmt: skip


def test_without_contact_the_observer_stays_within_its_bound_while_the_arm_moves(world):
    samples, travelled = [], 0.0
    for k in range(5000):
        world.tick()
        if k >= 300 and k % 5 == 0:  # after the observer's start-up
            samples.append(world.tau_ext.copy())
            travelled += float(np.abs(world.dq_meas).sum()) * 0.005
    assert travelled > 2.0  # the arm really ran its pick-and-place program
    assert np.abs(samples).max() < NO_CONTACT_BOUND
    assert np.abs(world.data.qpos[:7] - world.motion.q).max() < 0.02  # it tracks the path


def test_a_known_force_on_link_5_is_recovered_as_external_torque(world):
    world.motion.set_program("hold")
    for _ in range(3000):
        world.tick()
    capsule = world.geometry().capsules[4]
    point = (capsule[0] + capsule[1]) / 2
    force = np.array([10.0, -15.0, -20.0])
    observed = []
    for k in range(1500):
        world.external_force(5, force, point)
        world.tick()
        if k >= 1200:
            observed.append(world.tau_ext.copy())
    m, d = world.model, world.data
    jac = np.zeros((3, m.nv))
    mujoco.mj_jac(m, d, jac, None, point, m.body("panda_link5").id)
    expected = jac[:, :7].T @ force
    error = np.abs(np.mean(observed, axis=0) - expected)
    assert np.abs(expected).max() > 3.0  # a force the joints feel
    assert (error < 0.1 * np.abs(expected).max() + WRENCH_TOLERANCE).all(), (expected, error)


def test_the_controller_saturates_at_the_torque_limits_for_a_far_target():
    controller = ImpedanceController()
    tau, _, _ = controller.torque(HOME, np.zeros(7), HOME + 1.0, np.zeros(7))
    np.testing.assert_allclose(tau, EFFORT)  # K * 1 rad exceeds every joint's limit


def test_the_recorded_robot_calibration_is_where_the_simulator_puts_the_base(world):
    from edge.twin.scene import world_from_robot_base

    mujoco.mj_kinematics(world.model, world.data)
    body = world.model.body("panda_link0").id
    truth = np.eye(4)
    truth[:3, :3] = world.data.xmat[body].reshape(3, 3)
    truth[:3, 3] = world.data.xpos[body]
    # the MJCF writes the yaw with 9 digits: equal to a few nanometres and nanoradians
    np.testing.assert_allclose(np.array(world_from_robot_base()), truth, atol=1e-8)
