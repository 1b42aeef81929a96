"""ArmModel: the Panda's kinematics and capsules against the twin's MuJoCo model and an
independent DH chain; point velocities; URDF loading."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from edge.errors import ConfigError
from edge.separation.robot import ArmModel, rpy_matrix
from tests.edge.separation.scene import BASE_POS, BASE_YAW, HOME, yaw_transform
from tests.edge.twin import panda_dh

PANDA = ArmModel.panda()


def _random_q(rng: np.random.Generator, n: int) -> np.ndarray:
    return rng.uniform(PANDA.lower, PANDA.upper, (n, PANDA.dof))


@pytest.fixture(scope="module")
def twin():
    """The twin's robot alone at the twin's base pose: (model, data)."""
    mujoco = pytest.importorskip("mujoco")
    import edge.twin  # noqa: F401  (the headless GL default)
    from edge.twin.robot import robot_mjcf

    body, actuators = robot_mjcf(base_pos=BASE_POS, base_yaw=BASE_YAW)
    xml = (
        '<mujoco><compiler angle="radian"/>'
        f"<worldbody>{body}</worldbody><actuator>{actuators}</actuator></mujoco>"
    )
    model = mujoco.MjModel.from_xml_string(xml)
    return model, mujoco.MjData(model)


def test_fk_matches_the_twins_mujoco_body_poses(twin) -> None:
    import mujoco

    from edge.twin.robot import LINK_NAMES

    model, data = twin
    world_from_base = yaw_transform(BASE_POS, BASE_YAW)
    rng = np.random.default_rng(7)
    pos_err = rot_err = 0.0
    for q in _random_q(rng, 200):
        data.qpos[:7] = q
        mujoco.mj_kinematics(model, data)
        frames = world_from_base @ PANDA.forward(q)
        for i, name in enumerate(LINK_NAMES, start=1):
            b = model.body(name).id
            pos_err = max(pos_err, float(np.abs(frames[i, :3, 3] - data.xpos[b]).max()))
            rot = data.xmat[b].reshape(3, 3)
            rot_err = max(rot_err, float(np.abs(frames[i, :3, :3] - rot).max()))
        hand = model.body("panda_hand").id
        pos_err = max(pos_err, float(np.abs(frames[9, :3, 3] - data.xpos[hand]).max()))
        tcp = PANDA.tcp(q, world_from_base)[:3, 3] - data.site_xpos[model.site("panda_tcp").id]
        pos_err = max(pos_err, float(np.abs(tcp).max()))
    assert pos_err < 1e-3  # the requirement; in fact a few nm (the MJCF's printed digits)
    assert pos_err < 1e-7 and rot_err < 1e-7


def test_fk_agrees_with_an_independent_dh_chain() -> None:
    rng = np.random.default_rng(1)
    world_from_base = yaw_transform(BASE_POS, BASE_YAW)
    for q in _random_q(rng, 50):
        frames = world_from_base @ PANDA.forward(q)
        expected = panda_dh.chain(q)
        np.testing.assert_allclose(frames[1:9, :3, 3], expected[:8], atol=1e-9)
        np.testing.assert_allclose(PANDA.tcp(q, world_from_base)[:3, 3], expected[8], atol=1e-9)


def test_batched_fk_is_the_same_as_one_at_a_time() -> None:
    q = _random_q(np.random.default_rng(2), 6).reshape(2, 3, 7)
    batch = PANDA.forward(q)
    assert batch.shape == (2, 3, 10, 4, 4)
    np.testing.assert_allclose(batch[1, 2], PANDA.forward(q[1, 2]), atol=1e-12)


def test_capsules_match_the_twins_collision_geoms(twin) -> None:
    import mujoco

    from edge.twin.robot import LINK_NAMES

    model, data = twin
    world_from_base = yaw_transform(BASE_POS, BASE_YAW)
    rng = np.random.default_rng(3)
    worst = 0.0
    for q in _random_q(rng, 50):
        data.qpos[:7] = q
        mujoco.mj_kinematics(model, data)
        ends, radii, links = PANDA.capsules(q, world_from_base)
        assert ends.shape == (len(radii), 2, 3) and set(links[:7]) == set(range(1, 8))
        for k, name in enumerate(LINK_NAMES):
            g = model.geom(f"{name}_shell").id
            centre, axis = data.geom_xpos[g], data.geom_xmat[g].reshape(3, 3)[:, 2]
            half = model.geom_size[g][1]
            twin_ends = np.stack([centre - half * axis, centre + half * axis])
            err = min(np.abs(ends[k] - twin_ends).max(), np.abs(ends[k] - twin_ends[::-1]).max())
            worst = max(worst, float(err))
            assert radii[k] == pytest.approx(model.geom_size[g][0])
    assert worst < 1e-7


def test_the_hand_capsules_enclose_the_twins_hand(twin) -> None:
    """Every corner of the twin's hand boxes lies inside a hand capsule."""
    import mujoco

    from edge.separation.distance import segment_closest_points

    model, data = twin
    world_from_base = yaw_transform(BASE_POS, BASE_YAW)
    data.qpos[:7] = HOME
    mujoco.mj_kinematics(model, data)
    ends, radii, links = PANDA.capsules(HOME, world_from_base)
    hand = links == PANDA.link_names.index("panda_hand")
    hand_body = model.body("panda_hand").id
    signs = np.array(np.meshgrid([-1, 1], [-1, 1], [-1, 1])).reshape(3, -1).T
    for g in range(model.ngeom):
        if model.geom_bodyid[g] != hand_body:
            continue
        rot = data.geom_xmat[g].reshape(3, 3)
        corners = data.geom_xpos[g] + (signs * model.geom_size[g]) @ rot.T
        points = np.repeat(corners[:, None, None, :], 2, axis=2)  # (8, 1, 2, 3) point segments
        dist, *_ = segment_closest_points(points, ends[hand][None])
        assert (dist - radii[hand][None] <= 1e-9).any(axis=1).all()


def test_point_velocities_match_mujocos_jacobian(twin) -> None:
    import mujoco

    model, data = twin
    world_from_base = yaw_transform(BASE_POS, BASE_YAW)
    rng = np.random.default_rng(4)
    jac = np.zeros((3, model.nv))
    for q in _random_q(rng, 20):
        dq = rng.uniform(-2.0, 2.0, 7)
        data.qpos[:7] = q
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)
        links = rng.integers(1, 10, 8)
        frames = world_from_base @ PANDA.forward(q)
        local = rng.uniform(-0.1, 0.1, (8, 3))
        points = np.einsum("nij,nj->ni", frames[links, :3, :3], local) + frames[links, :3, 3]
        got = PANDA.point_velocities(q, dq, points, links, world_from_base)
        for n, (link, point) in enumerate(zip(links, points, strict=True)):
            name = PANDA.link_names[link if link != 8 else 7]  # link 8 is fixed on link 7
            mujoco.mj_jac(model, data, jac, None, point, model.body(name).id)
            np.testing.assert_allclose(got[n], jac @ dq, atol=1e-7)


def test_point_velocities_match_a_finite_difference_of_fk() -> None:
    rng = np.random.default_rng(5)
    q, dq = _random_q(rng, 1)[0], rng.uniform(-1.0, 1.0, 7)
    local = np.array([0.05, -0.02, 0.03, 1.0])
    dt = 1e-6
    for link in range(1, 10):
        before = (PANDA.forward(q - dq * dt / 2)[link] @ local)[:3]
        after = (PANDA.forward(q + dq * dt / 2)[link] @ local)[:3]
        point = (PANDA.forward(q)[link] @ local)[:3]
        got = PANDA.point_velocities(q, dq, point[None], [link])[0]
        np.testing.assert_allclose(got, (after - before) / dt, atol=1e-6)
    # The base does not move.
    assert np.all(PANDA.point_velocities(q, dq, np.zeros((1, 3)), [0]) == 0.0)


# --- URDF ----------------------------------------------------------------------------------------


def _rpy_of_z(direction: np.ndarray) -> tuple[float, float, float]:
    """rpy (roll 0) whose z axis is ``direction``: R e_z = (cos y sin p, sin y sin p, cos p)."""
    d = direction / np.linalg.norm(direction)
    return 0.0, math.acos(float(np.clip(d[2], -1.0, 1.0))), math.atan2(float(d[1]), float(d[0]))


def _cylinder(a, b, r) -> str:
    a, b = np.asarray(a, float), np.asarray(b, float)
    mid, length = (a + b) / 2, float(np.linalg.norm(b - a))
    rpy = _rpy_of_z(b - a)
    return (
        f'<collision><origin xyz="{mid[0]} {mid[1]} {mid[2]}" rpy="{rpy[0]} {rpy[1]} {rpy[2]}"/>'
        f'<geometry><cylinder radius="{r}" length="{length}"/></geometry></collision>'
    )


def _panda_urdf() -> str:
    """The Panda written as a URDF from its published numbers, capsules as cylinders."""
    xyz = ((0, 0, 0.333), (0, 0, 0), (0, -0.316, 0), (0.0825, 0, 0), (-0.0825, 0.384, 0),
           (0, 0, 0), (0.088, 0, 0))  # fmt: skip
    roll = (0, -math.pi / 2, math.pi / 2, math.pi / 2, -math.pi / 2, math.pi / 2, math.pi / 2)
    capsules = {spec.link: [] for spec in PANDA.capsule_specs}
    for spec in PANDA.capsule_specs:
        capsules[spec.link].append(_cylinder(spec.a, spec.b, spec.radius))
    out = ['<robot name="panda_urdf">', '<link name="panda_link0"/>']
    for i in range(7):
        out.append(f'<link name="panda_link{i + 1}">{"".join(capsules.get(i + 1, []))}</link>')
        out.append(
            f'<joint name="panda_joint{i + 1}" type="revolute">'
            f'<origin xyz="{" ".join(map(str, xyz[i]))}" rpy="{roll[i]} 0 0"/>'
            f'<parent link="panda_link{i}"/><child link="panda_link{i + 1}"/>'
            f'<axis xyz="0 0 1"/><limit lower="{PANDA.lower[i]}" upper="{PANDA.upper[i]}" '
            'effort="87" velocity="2.175"/></joint>'
        )
    out += [
        '<link name="panda_link8"/>',
        '<joint name="panda_joint8" type="fixed"><origin xyz="0 0 0.107"/>'
        '<parent link="panda_link7"/><child link="panda_link8"/></joint>',
        f'<link name="panda_hand">{"".join(capsules[9])}</link>',
        '<joint name="panda_hand_joint" type="fixed"><origin rpy="0 0 -0.7853981633974483"/>'
        '<parent link="panda_link8"/><child link="panda_hand"/></joint>',
        '<link name="panda_hand_tcp"/>',
        '<joint name="panda_hand_tcp_joint" type="fixed"><origin xyz="0 0 0.1034"/>'
        '<parent link="panda_hand"/><child link="panda_hand_tcp"/></joint>',
    ]
    for side, y in (("left", 0.04), ("right", -0.04)):
        out += [
            f'<link name="panda_{side}finger"/>',
            f'<joint name="panda_finger_joint_{side}" type="prismatic">'
            f'<origin xyz="0 0 0.0584"/><parent link="panda_hand"/>'
            f'<child link="panda_{side}finger"/><axis xyz="0 {y} 0"/>'
            '<limit lower="0" upper="0.04" effort="20" velocity="0.2"/></joint>',
        ]
    out.append("</robot>")
    return "\n".join(out)


def test_a_panda_urdf_gives_the_same_arm_as_panda(tmp_path: Path) -> None:
    path = tmp_path / "panda.urdf"
    path.write_text(_panda_urdf())
    arm = ArmModel.from_urdf(path, tip="panda_hand", tcp="panda_hand_tcp")
    assert arm.link_names == PANDA.link_names
    assert arm.dof == 7
    np.testing.assert_allclose(arm.lower, PANDA.lower)
    np.testing.assert_allclose(arm.upper, PANDA.upper)
    world_from_base = yaw_transform(BASE_POS, BASE_YAW)
    for q in _random_q(np.random.default_rng(6), 20):
        np.testing.assert_allclose(arm.forward(q), PANDA.forward(q), atol=1e-12)
        np.testing.assert_allclose(arm.tcp(q), PANDA.tcp(q), atol=1e-12)
        ends, radii, links = arm.capsules(q, world_from_base)
        want_ends, want_radii, want_links = PANDA.capsules(q, world_from_base)
        np.testing.assert_array_equal(links, want_links)
        np.testing.assert_allclose(radii, want_radii)
        np.testing.assert_allclose(ends, want_ends, atol=1e-9)


def test_the_default_urdf_tip_follows_the_longest_chain(tmp_path: Path) -> None:
    path = tmp_path / "panda.urdf"
    path.write_text(_panda_urdf())
    arm = ArmModel.from_urdf(path)
    assert arm.dof == 7 and arm.link_names[:10] == PANDA.link_names


_SHAPES = """<robot name="shapes">
<link name="base"/>
<link name="arm">
  <collision><origin xyz="0 0 0.5"/><geometry><sphere radius="0.1"/></geometry></collision>
  <collision><origin xyz="1 0 0" rpy="0 0 0.5"/>
    <geometry><box size="0.4 0.1 0.2"/></geometry></collision>
</link>
<link name="sensor"><collision><geometry><sphere radius="0.05"/></geometry></collision></link>
<joint name="j1" type="continuous"><origin xyz="0 0 1"/><parent link="base"/>
  <child link="arm"/><axis xyz="0 0 1"/></joint>
<joint name="s" type="fixed"><origin xyz="0 0.3 0"/><parent link="arm"/>
  <child link="sensor"/></joint>
<link name="tool"/>
<joint name="t" type="fixed"><origin xyz="0.2 0 0"/><parent link="arm"/><child link="tool"/></joint>
<link name="tool_tip"/>
<joint name="tt" type="fixed"><origin xyz="0.1 0 0"/><parent link="tool"/>
  <child link="tool_tip"/></joint>
</robot>"""


def test_urdf_shapes_become_enclosing_capsules(tmp_path: Path) -> None:
    path = tmp_path / "shapes.urdf"
    path.write_text(_SHAPES)
    arm = ArmModel.from_urdf(path)
    assert arm.link_names == ("base", "arm", "tool", "tool_tip")  # the sensor hangs off it
    assert arm.dof == 1 and arm.lower[0] == -math.inf
    ends, radii, links = arm.capsules([0.0])
    by_radius = dict(zip(np.round(radii, 6), zip(ends, links, strict=True), strict=True))
    sphere, link = by_radius[0.1]
    np.testing.assert_allclose(sphere, [[0, 0, 1.5], [0, 0, 1.5]])
    assert link == 1
    box_r = math.hypot(0.05, 0.1)
    box, _ = by_radius[round(box_r, 6)]
    axis = rpy_matrix((0, 0, 0.5)) @ [0.2, 0, 0]
    centre = np.array([1.0, 0.0, 1.0])
    np.testing.assert_allclose(box, [centre - axis, centre + axis], atol=1e-12)
    sensor, link = by_radius[0.05]
    np.testing.assert_allclose(sensor[0], [0, 0.3, 1.0])
    assert link == 1  # carried onto the chain link it hangs from
    # Every box corner is inside its capsule.
    signs = np.array(np.meshgrid([-1, 1], [-1, 1], [-1, 1])).reshape(3, -1).T
    corners = (signs * [0.2, 0.05, 0.1]) @ rpy_matrix((0, 0, 0.5)).T + [1, 0, 1]
    a, b = box
    s = np.clip((corners - a) @ (b - a) / ((b - a) @ (b - a)), 0, 1)
    assert (np.linalg.norm(corners - (a + s[:, None] * (b - a)), axis=1) <= box_r + 1e-12).all()
    np.testing.assert_allclose(arm.tcp([0.0])[:3, 3], [0.3, 0, 1.0])


def test_urdf_mesh_collisions_are_refused_unless_skipped(tmp_path: Path) -> None:
    path = tmp_path / "mesh.urdf"
    path.write_text(
        '<robot name="m"><link name="a"/><link name="b"><collision><geometry>'
        '<mesh filename="b.stl"/></geometry></collision></link>'
        '<joint name="j" type="revolute"><parent link="a"/><child link="b"/>'
        '<limit lower="-1" upper="1"/></joint></robot>'
    )
    with pytest.raises(ConfigError, match="mesh"):
        ArmModel.from_urdf(path)
    arm = ArmModel.from_urdf(path, skip_meshes=True)
    assert arm.capsules([0.0])[1].size == 0


@pytest.mark.parametrize(
    "text",
    [
        "not xml",
        "<robot name='x'><link name='a'/><link name='b'/></robot>",  # two roots
        "<robot name='x'><link name='a'/><link name='b'/><joint name='j' type='planar'>"
        "<parent link='a'/><child link='b'/></joint></robot>",
        "<robot name='x'><link name='a'/><link name='b'/><joint name='j' type='revolute'>"
        "<parent link='a'/><child link='b'/></joint></robot>",  # no limit
    ],
)
def test_bad_urdfs_are_config_errors(tmp_path: Path, text: str) -> None:
    path = tmp_path / "bad.urdf"
    path.write_text(text)
    with pytest.raises(ConfigError):
        ArmModel.from_urdf(path)


def test_capsules_match_the_twin_worlds_geometry() -> None:
    """The twin's own label geometry (``World.geometry()``) in the cell, after some motion."""
    mujoco = pytest.importorskip("mujoco")
    import edge.twin  # noqa: F401
    from edge.twin.human import HumanModel, draw_subject
    from edge.twin.scene import ROBOT_BASE, ROBOT_YAW
    from edge.twin.world import World

    rng = np.random.default_rng(0)
    world = World(rng, HumanModel(draw_subject(rng, 1)), [])
    world_from_base = yaw_transform(ROBOT_BASE, ROBOT_YAW)
    for _ in range(3):
        for _ in range(100):
            world.tick()
        # mj_step leaves the poses of the state before its integration: recompute them.
        mujoco.mj_kinematics(world.model, world.data)
        geometry = world.geometry()
        q = world.data.qpos[:7].copy()
        ends, radii, _ = PANDA.capsules(q, world_from_base)
        for k, (a, b, r) in enumerate(geometry.capsules):
            err = min(np.abs(ends[k] - [a, b]).max(), np.abs(ends[k] - [b, a]).max())
            assert err < 1e-7 and radii[k] == pytest.approx(r)
        tcp = PANDA.tcp(q, world_from_base)[:3, 3]
        assert np.abs(tcp - geometry.tcp).max() < 1e-7
