"""What the networks (``edge.nets``, torch) and the code that feeds them (pre-processing, the
edge runtime, int8 calibration; torch-free) agree on, defined once.

- Architecture versions: one integer per network, bumped whenever a change breaks saved
  weights or the input contract (shapes, dtypes, what the graph normalises itself). Exported
  manifests record it; the edge refuses an ONNX file whose manifest names another version,
  and ``edge.nets.checkpoint`` refuses torch weights saved by another version. The golden
  outputs of each network (``tests/edge/nets/test_golden.py``) pin the version they belong to.
- Image inputs cross into the graph as uint8 ``[B, 3, T, H, W]`` (RGB, 0..255); the graph
  scales them by ``PIXEL_SCALE`` and normalises them with the ImageNet mean/std itself, so
  the edge keeps frames uint8 until the model.
- P2's safety input size and the contact model's feature columns.

Version history: fusion 2, safety 2 (uint8 images with the normalisation in the graph; 1 took
float32 normalised by the feeder); contact 1.
"""

from __future__ import annotations

from shared.model_specs import MODEL_SPECS

__all__ = [
    "ARCHITECTURE_VERSIONS",
    "CONTACT_FEATURES",
    "CONTACT_JOINTS",
    "CROP_ALPHA",
    "IMAGENET_MEAN",
    "IMAGENET_STD",
    "PIXEL_SCALE",
    "SAFETY_FRAMES",
    "SAFETY_HEIGHT",
    "SAFETY_WIDTH",
]

#: Network name -> architecture version (module doc), from ``shared.model_specs`` (bump it
#: there, with the golden outputs).
ARCHITECTURE_VERSIONS: dict[str, int] = {
    name.value: spec.architecture_version for name, spec in MODEL_SPECS.items()
}

#: ImageNet statistics (RGB): the visual streams start from ImageNet-style normalisation.
IMAGENET_MEAN: tuple[float, float, float] = (0.485, 0.456, 0.406)
IMAGENET_STD: tuple[float, float, float] = (0.229, 0.224, 0.225)
#: uint8 pixel -> [0, 1], inside the graph.
PIXEL_SCALE = 1.0 / 255.0

#: P2 2.4.1: the safety HAR model sees 3 frames of 320x180 RGB with the skeleton drawn on.
SAFETY_FRAMES, SAFETY_HEIGHT, SAFETY_WIDTH = 3, 180, 320

#: DESIGN.md section 6: P1's person crop windows are w_m x (alpha w_m); P1: "alpha is set
#: to 2 in this work".
CROP_ALPHA = 2.0

#: Robot joints per telemetry sample (Franka Panda: 7).
CONTACT_JOINTS = 7
#: Columns of one contact window row, in order (P2 eq. 2-6): tau_j1..7, tau_ext1..7, q, dq.
CONTACT_FEATURES: tuple[str, ...] = tuple(
    f"{signal}{j}"
    for signal in ("tau_j", "tau_ext", "q", "dq")
    for j in range(1, CONTACT_JOINTS + 1)
)
