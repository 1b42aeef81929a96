"""The Azure Kinect 32 -> 25 joint map on synthetic arrays, and the source on a fake device."""

from __future__ import annotations

import sys
from dataclasses import dataclass

import numpy as np
import pytest

from edge.errors import SourceError
from edge.images import decode_rgb
from edge.sources.azure_kinect import AzureBody, AzureKinectSource, azure_to_wire, open_pyk4a
from shared.errors import MissingExtraError
from shared.skeleton import Joint

# Azure Kinect Body Tracking joint indices (k4abt_joint_id_t), written out from the SDK docs.
K4ABT = {
    "PELVIS": 0, "SPINE_NAVEL": 1, "SPINE_CHEST": 2, "NECK": 3, "SHOULDER_LEFT": 5,
    "ELBOW_LEFT": 6, "WRIST_LEFT": 7, "HAND_LEFT": 8, "HANDTIP_LEFT": 9, "THUMB_LEFT": 10,
    "SHOULDER_RIGHT": 12, "ELBOW_RIGHT": 13, "WRIST_RIGHT": 14, "HAND_RIGHT": 15,
    "HANDTIP_RIGHT": 16, "THUMB_RIGHT": 17, "HIP_LEFT": 18, "KNEE_LEFT": 19, "ANKLE_LEFT": 20,
    "FOOT_LEFT": 21, "HIP_RIGHT": 22, "KNEE_RIGHT": 23, "ANKLE_RIGHT": 24, "FOOT_RIGHT": 25,
    "HEAD": 26,
}  # fmt: skip
EXPECTED = {
    Joint.SPINE_BASE: "PELVIS",
    Joint.SPINE_MID: "SPINE_NAVEL",
    Joint.NECK: "NECK",
    Joint.HEAD: "HEAD",
    Joint.SPINE_SHOULDER: "SPINE_CHEST",
    Joint.HAND_TIP_LEFT: "HANDTIP_LEFT",
    Joint.THUMB_RIGHT: "THUMB_RIGHT",
    Joint.FOOT_RIGHT: "FOOT_RIGHT",
    Joint.WRIST_LEFT: "WRIST_LEFT",
}


def _body(confidence=None) -> AzureBody:
    # Joint k sits at (k, 100 + k, 1000 + k) mm, so every output names its source joint.
    k = np.arange(32, dtype=np.float64)
    positions = np.stack([k, 100 + k, 1000 + k], axis=1)
    if confidence is None:
        confidence = np.full(32, 3)
    return AzureBody(id=7, positions_mm=positions, confidence=np.asarray(confidence))


def test_every_ntu_joint_takes_its_azure_joint_in_metres():
    body = azure_to_wire(_body())
    for ntu, azure in EXPECTED.items():
        k = K4ABT[azure]
        np.testing.assert_allclose(
            body.joints[ntu], [k / 1000, (100 + k) / 1000, (1000 + k) / 1000], rtol=1e-6
        )
    assert body.id == "7"
    assert body.joints.shape == (25, 3)
    # No NTU joint comes from the Azure-only joints (clavicles, nose, eyes, ears).
    used = set(np.round(body.joints[:, 0] * 1000).astype(int))
    assert used.isdisjoint({4, 11, 27, 28, 29, 30, 31})
    assert len(used) == 25


def test_confidence_levels_become_kinect_tracking_states():
    confidence = np.zeros(32, int)
    confidence[K4ABT["PELVIS"]] = 1  # LOW -> inferred
    confidence[K4ABT["HEAD"]] = 2  # MEDIUM -> tracked
    confidence[K4ABT["NECK"]] = 3  # HIGH -> tracked
    body = azure_to_wire(_body(confidence))
    assert body.tracked[Joint.SPINE_BASE] == 1
    assert body.tracked[Joint.HEAD] == 2 and body.tracked[Joint.NECK] == 2
    assert body.tracked[Joint.SPINE_MID] == 0


def test_pixels_are_mapped_like_the_joints():
    pixels32 = np.stack([np.arange(32) * 10.0, np.arange(32) * 5.0], axis=1)
    body = azure_to_wire(_body(), pixels32)
    assert body.pixels[Joint.HEAD].tolist() == [260.0, 130.0]


@pytest.mark.parametrize(
    "bad",
    [
        AzureBody(1, np.zeros((25, 3)), np.zeros(25, int)),
        AzureBody(1, np.zeros((32, 3)), np.full(32, 4)),
    ],
)
def test_malformed_azure_bodies_are_refused(bad):
    with pytest.raises(SourceError, match="azure body 1"):
        azure_to_wire(bad)


@dataclass
class _FakeCapture:
    color: np.ndarray
    color_timestamp_usec: int
    body_skeleton: np.ndarray


class _FakeDevice:
    """A stand-in for pyk4a.PyK4A at the device seam: captures with a BGRA image and bodies."""

    def __init__(self) -> None:
        self.count = 0

    def get_capture(self) -> _FakeCapture:
        self.count += 1
        bgra = np.zeros((72, 128, 4), np.uint8)
        bgra[..., 2] = 200  # red in BGRA order
        skeleton = np.zeros((1, 32, 10))
        skeleton[0, :, 0:3] = _body().positions_mm
        skeleton[0, :, 7] = 2
        return _FakeCapture(bgra, 1_000_000 + 33_333 * self.count, skeleton)


def test_source_turns_device_captures_into_frames():
    source = AzureKinectSource(_FakeDevice(), cell="c", camera="azure")
    items = source.schedule()
    first, second = next(items), next(items)
    assert first.key == "hrc/c/camera/azure/frame"
    image = decode_rgb(first.message.rgb)
    assert image.shape == (72, 128, 3)
    assert image[..., 0].mean() > 180 and image[..., 2].mean() < 20
    assert second.message.t == pytest.approx(0.033333)
    (body,) = first.message.bodies
    np.testing.assert_allclose(body.joints[Joint.HEAD], [0.026, 0.126, 1.026], rtol=1e-6)


def test_missing_pyk4a_is_a_clear_error(monkeypatch):
    # None in sys.modules makes any import of pyk4a fail, installed or not.
    monkeypatch.setitem(sys.modules, "pyk4a", None)
    with pytest.raises(MissingExtraError, match=r"kinect extra: pip install -e '\.\[kinect\]'"):
        open_pyk4a()
