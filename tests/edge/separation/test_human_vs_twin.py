"""The skeleton's capsules against the twin's own body (its MuJoCo geoms, posed at random):
they enclose it (within a centimetre) without inflating distances much."""

from __future__ import annotations

import numpy as np
import pytest

from edge.separation.distance import capsule_distances
from edge.separation.human import HumanParams, body_capsules
from shared.skeleton import Joint


def test_capsules_enclose_the_twins_body_and_stay_close_to_it() -> None:
    mujoco = pytest.importorskip("mujoco")
    from edge.twin.human import HumanModel, draw_subject

    rng = np.random.default_rng(0)
    errors = []
    for subject in range(6):
        person = HumanModel(draw_subject(rng, subject))
        xml = (
            '<mujoco><compiler angle="radian"/><worldbody>'
            f"{person._xml_body}"
            '<body name="robot" mocap="true"><geom name="robot" type="capsule" size="0.06 0.15" '
            'contype="0" conaffinity="0"/></body></worldbody></mujoco>'
        )
        model = mujoco.MjModel.from_xml_string(xml)
        data = mujoco.MjData(model)
        robot = model.geom("robot").id
        body_geoms = [g for g in range(model.ngeom) if g != robot]
        sites = [model.site(j.name).id for j in Joint]
        joints = [
            (model.jnt_qposadr[i], model.joint(i).name)
            for i in range(model.njnt)
            if model.joint(i).name.startswith(("shoulder", "elbow", "wrist", "neck", "lumbar",
                                               "thorax", "hip", "knee"))
        ]  # fmt: skip
        for _ in range(30):
            data.qpos[:] = 0.0
            for adr, name in joints:
                bend = "flex" in name or name.startswith(("elbow", "knee"))
                data.qpos[adr] = rng.uniform(-0.6, 1.5) if bend else rng.uniform(-0.3, 0.3)
            centre = rng.uniform((0.2, -0.6, 0.1), (0.9, 0.6, 1.9))
            axis = rng.normal(size=3)
            axis /= np.linalg.norm(axis)
            quat = np.zeros(4)
            mujoco.mju_quatZ2Vec(quat, axis)
            data.mocap_pos[0], data.mocap_quat[0] = centre, quat
            mujoco.mj_kinematics(model, data)
            truth = min(mujoco.mj_geomDistance(model, data, g, robot, 5.0, None)
                        for g in body_geoms)  # fmt: skip
            if truth < 0.02:
                continue  # touching: both are 0
            caps = body_capsules(data.site_xpos[sites], np.full(25, 2), HumanParams())
            segment = np.array([[centre - 0.15 * axis, centre + 0.15 * axis]])
            ours = capsule_distances(caps.segments, caps.radii, segment, [0.06])[0].min()
            errors.append(truth - ours)
    errors = np.array(errors)
    assert len(errors) > 100
    assert errors.min() > -0.015  # the twin's body pokes out of ours by under 1.5 cm
    assert np.percentile(errors, 95) < 0.05  # and ours is not much fatter
