"""Separation monitoring (DESIGN.md section 13, docs/separation.md): the minimum distance
between the people a cell's cameras see and its robots' links, against the ISO/TS 15066
protective separation distance. Pure numpy: no torch, onnxruntime, mujoco or cv2.

- ``robot``: ``ArmModel``, a serial arm's kinematics and collision capsules (Panda, URDF);
- ``human``: a skeleton as capsules, and its plausibility;
- ``distance``: closest points between capsule sets;
- ``protective``: ``S_p``, the speed scale and the level;
- ``monitor``: ``SeparationMonitor``, one cell's state and verdict.
"""

from edge.separation.human import HumanParams, HumanRadii, Implausible
from edge.separation.monitor import Closest, RobotPose, SeparationMonitor, SeparationResult
from edge.separation.protective import ProtectiveParams
from edge.separation.robot import ArmModel

__all__ = [
    "ArmModel",
    "Closest",
    "HumanParams",
    "HumanRadii",
    "Implausible",
    "ProtectiveParams",
    "RobotPose",
    "SeparationMonitor",
    "SeparationResult",
]
