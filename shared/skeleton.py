"""Skeleton topology (DESIGN.md section 4): the NTU RGB+D / Kinect v2 25-joint layout.

One place for joints, bones, the centre joint and the Azure Kinect 32 -> 25 map.
"""

from __future__ import annotations

from enum import IntEnum

__all__ = [
    "AZURE_KINECT_JOINTS",
    "AZURE_TO_NTU",
    "CENTRE_JOINT",
    "NTU_EDGES",
    "NUM_JOINTS",
    "Joint",
]


class Joint(IntEnum):
    """NTU / Kinect v2 joints, 0-based."""

    SPINE_BASE = 0
    SPINE_MID = 1
    NECK = 2
    HEAD = 3
    SHOULDER_LEFT = 4
    ELBOW_LEFT = 5
    WRIST_LEFT = 6
    HAND_LEFT = 7
    SHOULDER_RIGHT = 8
    ELBOW_RIGHT = 9
    WRIST_RIGHT = 10
    HAND_RIGHT = 11
    HIP_LEFT = 12
    KNEE_LEFT = 13
    ANKLE_LEFT = 14
    FOOT_LEFT = 15
    HIP_RIGHT = 16
    KNEE_RIGHT = 17
    ANKLE_RIGHT = 18
    FOOT_RIGHT = 19
    SPINE_SHOULDER = 20
    HAND_TIP_LEFT = 21
    THUMB_LEFT = 22
    HAND_TIP_RIGHT = 23
    THUMB_RIGHT = 24


NUM_JOINTS = 25

# ST-GCN's NTU bones, written 1-based as in the original code and DESIGN.md, stored 0-based.
_EDGES_1_BASED = (
    (1, 2),
    (2, 21),
    (3, 21),
    (4, 3),
    (5, 21),
    (6, 5),
    (7, 6),
    (8, 7),
    (9, 21),
    (10, 9),
    (11, 10),
    (12, 11),
    (13, 1),
    (14, 13),
    (15, 14),
    (16, 15),
    (17, 1),
    (18, 17),
    (19, 18),
    (20, 19),
    (22, 23),
    (23, 8),
    (24, 25),
    (25, 12),
)
NTU_EDGES: tuple[tuple[int, int], ...] = tuple((a - 1, b - 1) for a, b in _EDGES_1_BASED)

#: The graph's centre of gravity for the spatial partition: SpineShoulder (21 1-based).
CENTRE_JOINT = Joint.SPINE_SHOULDER

#: Azure Kinect Body Tracking joint names, in the SDK's index order (k4abt_joint_id_t).
AZURE_KINECT_JOINTS: tuple[str, ...] = (
    "PELVIS",
    "SPINE_NAVEL",
    "SPINE_CHEST",
    "NECK",
    "CLAVICLE_LEFT",
    "SHOULDER_LEFT",
    "ELBOW_LEFT",
    "WRIST_LEFT",
    "HAND_LEFT",
    "HANDTIP_LEFT",
    "THUMB_LEFT",
    "CLAVICLE_RIGHT",
    "SHOULDER_RIGHT",
    "ELBOW_RIGHT",
    "WRIST_RIGHT",
    "HAND_RIGHT",
    "HANDTIP_RIGHT",
    "THUMB_RIGHT",
    "HIP_LEFT",
    "KNEE_LEFT",
    "ANKLE_LEFT",
    "FOOT_LEFT",
    "HIP_RIGHT",
    "KNEE_RIGHT",
    "ANKLE_RIGHT",
    "FOOT_RIGHT",
    "HEAD",
    "NOSE",
    "EYE_LEFT",
    "EAR_LEFT",
    "EYE_RIGHT",
    "EAR_RIGHT",
)

#: For each NTU joint, the Azure Kinect joint that stands in for it.
AZURE_TO_NTU: dict[Joint, str] = {
    Joint.SPINE_BASE: "PELVIS",
    Joint.SPINE_MID: "SPINE_NAVEL",
    Joint.NECK: "NECK",
    Joint.HEAD: "HEAD",
    Joint.SHOULDER_LEFT: "SHOULDER_LEFT",
    Joint.ELBOW_LEFT: "ELBOW_LEFT",
    Joint.WRIST_LEFT: "WRIST_LEFT",
    Joint.HAND_LEFT: "HAND_LEFT",
    Joint.SHOULDER_RIGHT: "SHOULDER_RIGHT",
    Joint.ELBOW_RIGHT: "ELBOW_RIGHT",
    Joint.WRIST_RIGHT: "WRIST_RIGHT",
    Joint.HAND_RIGHT: "HAND_RIGHT",
    Joint.HIP_LEFT: "HIP_LEFT",
    Joint.KNEE_LEFT: "KNEE_LEFT",
    Joint.ANKLE_LEFT: "ANKLE_LEFT",
    Joint.FOOT_LEFT: "FOOT_LEFT",
    Joint.HIP_RIGHT: "HIP_RIGHT",
    Joint.KNEE_RIGHT: "KNEE_RIGHT",
    Joint.ANKLE_RIGHT: "ANKLE_RIGHT",
    Joint.FOOT_RIGHT: "FOOT_RIGHT",
    Joint.SPINE_SHOULDER: "SPINE_CHEST",
    Joint.HAND_TIP_LEFT: "HANDTIP_LEFT",
    Joint.THUMB_LEFT: "THUMB_LEFT",
    Joint.HAND_TIP_RIGHT: "HANDTIP_RIGHT",
    Joint.THUMB_RIGHT: "THUMB_RIGHT",
}
