"""The cell: floor, benches, a part shelf, a tool storage, a stool, lights; the robot, the
person and the cameras attached to it as one MuJoCo model.

The layout is fixed (one cell, world frame: z up, metres; the robot's base at
``ROBOT_BASE`` facing -y, toward the operator's side); what varies per recording is drawn
from its generator: light positions and intensities, floor, wall and bench colours.
Collision bits: only the robot's links 5 and 6 (contype 1, conaffinity 2) and the person's
geoms (contype 2, conaffinity 1) ever touch; the scene is visual.

``Layout`` names the places behaviours use (work spots, the shelf, the hand-over zone) and
the robot's reach envelope (a vertical cylinder of radius ``REACH`` about its base axis),
which the safety-state definitions measure distances to.
"""

from __future__ import annotations

import math

import numpy as np

from edge.twin.cameras import CameraSpec
from edge.twin.human import HumanModel
from edge.twin.robot import RobotTruth, robot_mjcf

__all__ = ["REACH", "ROBOT_BASE", "ROBOT_YAW", "Layout", "cell_mjcf", "world_from_robot_base"]

ROBOT_BASE = (0.0, 0.0, 0.80)
#: The base's x axis points to world -y (toward the operator's side).
ROBOT_YAW = -math.pi / 2
#: The Panda's reach (m): the envelope is a vertical cylinder of this radius about the base.
REACH = 0.855


def world_from_robot_base() -> tuple[tuple[float, ...], ...]:
    """The robot base's pose in the world (the frame of ``panda_link0``): a yaw of
    ``ROBOT_YAW`` about z at ``ROBOT_BASE``, as the scene places it; rows of a 4x4."""
    c, s = math.cos(ROBOT_YAW), math.sin(ROBOT_YAW)
    x, y, z = ROBOT_BASE
    return ((c, -s, 0.0, x), (s, c, 0.0, y), (0.0, 0.0, 1.0, z), (0.0, 0.0, 0.0, 1.0))


class Layout:
    """Named places of the cell (world x, y in metres; yaw: the direction a person faces)."""

    WORK_SPOT = (-0.9, -2.2, math.pi / 2)  # at the work bench, facing it (+y)
    WORK_BENCH = (-0.9, -1.75, 0.9)  # centre x, y and height of the bench top
    SHELF = (-2.25, -2.3)  # the part shelf; its bins face +x
    SHELF_SPOT = (-1.75, -2.3, math.pi)
    STATION_SPOT = (1.2, -2.2, math.pi / 2)  # the second station
    HANDOVER_SPOT = (0.0, -1.3, math.pi / 2)  # in front of the robot, facing it
    DAILY_SPOT = (0.3, -2.9, math.pi / 2)
    STOOL = (0.3, -3.3, 0.46)
    CENTRE = (-0.3, -1.7)  # where the cameras look

    @staticmethod
    def envelope_distance(xy: np.ndarray) -> np.ndarray:
        """Horizontal distance (m) from points ``(..., 2+)`` to the reach envelope (0 inside)."""
        xy = np.asarray(xy, dtype=np.float64)[..., :2]
        r = np.hypot(xy[..., 0] - ROBOT_BASE[0], xy[..., 1] - ROBOT_BASE[1])
        return np.maximum(r - REACH, 0.0)


def _v(values) -> str:
    return " ".join(f"{float(x):.6g}" for x in values)


def _box(name: str, pos, half, rgba) -> str:
    return (
        f'<geom name="{name}" type="box" pos="{_v(pos)}" size="{_v(half)}" '
        f'rgba="{_v(rgba)} 1" contype="0" conaffinity="0"/>'
    )


def _props(rng: np.random.Generator) -> list[str]:
    wood = rng.uniform(0.45, 0.7) * np.array([1.0, 0.72, 0.45])
    metal = np.full(3, rng.uniform(0.35, 0.6))
    out = [
        # robot bench, work bench, second station
        _box("robot_bench", (0, 0.15, 0.4), (0.7, 0.45, 0.4), metal),
        _box(
            "work_bench",
            (Layout.WORK_BENCH[0], Layout.WORK_BENCH[1], 0.45),
            (0.6, 0.25, 0.45),
            wood,
        ),
        _box("station_bench", (1.2, -1.75, 0.45), (0.5, 0.25, 0.45), wood * 0.9),
        # the part shelf: a frame with three shelves of coloured bins
        _box("shelf_back", (Layout.SHELF[0] - 0.2, Layout.SHELF[1], 0.9), (0.02, 0.5, 0.9), metal),
    ]
    for k, z in enumerate((0.5, 0.95, 1.4)):
        out.append(
            _box(
                f"shelf_{k}", (Layout.SHELF[0], Layout.SHELF[1], z), (0.2, 0.5, 0.015), metal * 1.2
            )
        )
        for b in range(3):
            colour = rng.uniform(0.1, 0.9, 3)
            out.append(
                _box(
                    f"bin_{k}_{b}",
                    (Layout.SHELF[0], Layout.SHELF[1] - 0.33 + 0.33 * b, z + 0.07),
                    (0.15, 0.13, 0.06),
                    colour,
                )
            )
    out += [
        # tool storage on the robot's bench (RP1 goes there), and parts to pick and place
        _box("tool_storage", (0.55, 0.42, 0.9), (0.12, 0.18, 0.1), (0.8, 0.2, 0.15)),
        _box("part_a", (0.45, -0.36, 0.83), (0.04, 0.04, 0.03), rng.uniform(0.2, 0.9, 3)),
        _box("part_b", (-0.45, -0.36, 0.83), (0.04, 0.04, 0.03), rng.uniform(0.2, 0.9, 3)),
        _box(
            "bracket",
            (Layout.WORK_BENCH[0], Layout.WORK_BENCH[1] - 0.1, 0.92),
            (0.1, 0.06, 0.02),
            (0.6, 0.6, 0.65),
        ),
        _box(
            "stool",
            (Layout.STOOL[0], Layout.STOOL[1], Layout.STOOL[2] / 2),
            (0.18, 0.18, Layout.STOOL[2] / 2),
            wood * 0.7,
        ),
        # walls: a back wall behind the robot and one on each side
        _box("wall_back", (0, 2.4, 1.5), (4.5, 0.05, 1.5), rng.uniform(0.55, 0.85, 3)),
        _box("wall_left", (-4.0, -1.5, 1.5), (0.05, 4.0, 1.5), rng.uniform(0.55, 0.85, 3)),
        _box("wall_right", (4.0, -1.5, 1.5), (0.05, 4.0, 1.5), rng.uniform(0.55, 0.85, 3)),
    ]
    return out


def _lights(rng: np.random.Generator) -> list[str]:
    out = []
    for k in range(2):
        pos = (rng.uniform(-2.0, 2.0), rng.uniform(-3.0, 0.5), rng.uniform(2.6, 3.4))
        diffuse = np.full(3, rng.uniform(0.35, 0.7)) * rng.uniform(0.9, 1.1, 3)
        out.append(
            f'<light name="light{k}" pos="{_v(pos)}" dir="0 0 -1" directional="false" '
            f'diffuse="{_v(np.clip(diffuse, 0, 1))}" specular="0.05 0.05 0.05" '
            'castshadow="false" attenuation="1 0 0"/>'
        )
    return out


def cell_mjcf(
    rng: np.random.Generator,
    *,
    truth: RobotTruth,
    people: list[HumanModel],
    cameras: list[CameraSpec],
    max_size: tuple[int, int] = (640, 360),
) -> str:
    """The whole cell as MJCF: scene drawn from ``rng``, the true robot, the people's mocap
    proxies and the cameras (offscreen buffer sized for ``max_size``)."""
    robot_body, robot_actuators = robot_mjcf(
        truth=truth, base_pos=ROBOT_BASE, base_yaw=ROBOT_YAW, collide=(1, 2)
    )
    ambient = rng.uniform(0.15, 0.35)
    head = rng.uniform(0.25, 0.45)
    floor = rng.uniform(0.35, 0.65) * rng.uniform(0.9, 1.1, 3)
    width = max(max_size[0], *(c.width for c in cameras)) if cameras else max_size[0]
    height = max(max_size[1], *(c.height for c in cameras)) if cameras else max_size[1]
    return "\n".join(
        [
            '<mujoco model="hrc_twin_cell">',
            '<compiler angle="radian"/>',
            '<option timestep="0.001" integrator="implicitfast" gravity="0 0 -9.81"/>',
            f'<visual><global offwidth="{width}" offheight="{height}"/>'
            '<quality shadowsize="0" offsamples="0"/>'
            f'<headlight ambient="{_v([ambient] * 3)}" diffuse="{_v([head] * 3)}" '
            'specular="0 0 0"/>'
            '<map znear="0.02" zfar="50"/></visual>',
            "<worldbody>",
            f'<geom name="floor" type="plane" size="6 6 0.1" rgba="{_v(np.clip(floor, 0, 1))} 1" '
            'contype="0" conaffinity="0"/>',
            *_lights(rng),
            *_props(rng),
            robot_body,
            *(p.proxy_mjcf()[0] for p in people),
            # a panel the safety scenario stands in front of a camera (heavy occlusion)
            '<body name="occluder" mocap="true" pos="0 0 -20"><geom type="box" size="0.6 0.02 0.7" '
            'rgba="0.3 0.32 0.35 1" contype="0" conaffinity="0"/></body>',
            *(c.mjcf() for c in cameras),
            "</worldbody>",
            f"<actuator>{robot_actuators}</actuator>",
            f"<equality>{''.join(p.proxy_mjcf()[1] for p in people)}</equality>",
            "</mujoco>",
        ]
    )
