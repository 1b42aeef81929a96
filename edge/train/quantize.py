"""int8 static QDQ quantisation of an exported fp32 ONNX model, and its agreement report.

``quantize_int8`` runs onnxruntime's ``quant_pre_process`` then ``quantize_static``
(QuantFormat.QDQ, unsigned uint8 activations, signed int8 per-channel weights, MinMax
calibration) and compares the int8 model with the fp32 one on held-out inputs: top-1
agreement and the largest absolute difference of any output probability.

Calibration comes from a dataset file (``.npz`` with one array per model input, named by
input, shaped [N, *per-sample shape], of the input's dtype: uint8 images, float32 skeleton
and window), by default from the synthetic cell through the edge's
own preprocessing (``edge.train.calibration_data``), or on request from ``synthetic_inputs``
(structured random arrays; docs/models.md). Needs only onnxruntime and numpy.
"""

from __future__ import annotations

import tempfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from edge.errors import ConfigError, ModelError

__all__ = [
    "MIN_INT8_CONV_CHANNELS",
    "agreement",
    "load_dataset",
    "ort_session",
    "quantize_int8",
    "split_dataset",
    "synthetic_inputs",
]

Arrays = dict[str, np.ndarray]
#: Samples per calibration batch (bounded so the MinMax calibrator's memory stays small).
_CALIBRATION_BATCH = 2


def _smooth_field(rng: np.random.Generator, shape: tuple[int, ...], cell: int) -> np.ndarray:
    """Piecewise-constant noise on a grid of ``cell`` x ``cell`` pixels over the last two axes,
    plus fine noise: images have large uniform regions and edges, unlike white noise."""
    *lead, h, w = shape
    coarse = rng.standard_normal((*lead, -(-h // cell), -(-w // cell)))
    field = np.repeat(np.repeat(coarse, cell, axis=-2), cell, axis=-1)[..., :h, :w]
    return field + 0.25 * rng.standard_normal(shape)


def _image(rng: np.random.Generator, n: int, shape: tuple[int, ...]) -> np.ndarray:
    # [C, T, H, W]: one scene per clip, slightly different per frame (motion-like drift).
    scene = _smooth_field(rng, (n, shape[0], 1, *shape[2:]), cell=max(2, shape[-1] // 16))
    frames = scene + 0.1 * rng.standard_normal((n, *shape))
    return frames


def _series(rng: np.random.Generator, n: int, shape: tuple[int, ...]) -> np.ndarray:
    # [W, F]: per-feature random walks (smooth joint signals), standardised over the window,
    # with a step on some features in half the windows (a contact-like torque jump).
    steps = rng.standard_normal((n, *shape))
    walk = np.cumsum(steps, axis=1) / np.sqrt(shape[0])
    jump = np.zeros((n, *shape))
    onset = rng.integers(shape[0] // 2, shape[0], size=n)
    for i in np.flatnonzero(rng.random(n) < 0.5):
        jump[i, onset[i] :, rng.random(shape[1]) < 0.25] = rng.normal(0.0, 3.0)
    return walk + jump + 0.05 * rng.standard_normal((n, *shape))


def _skeleton(rng: np.random.Generator, n: int, shape: tuple[int, ...]) -> np.ndarray:
    # [3, T, V, M]: a body of joints around the origin (metres) moving as a random walk; the
    # second body is absent (zeros, as the feeder pads) in half the clips.
    coords, frames, joints, persons = shape
    body = rng.normal(0.0, 0.4, size=(n, coords, 1, joints, persons))
    drift = np.cumsum(rng.normal(0.0, 0.01, size=(n, coords, frames, joints, persons)), axis=2)
    clip = body + drift
    if persons > 1:
        clip[rng.random(n) < 0.5, ..., 1:] = 0.0
    return clip


_GENERATORS = {"frames": _image, "rgb": _image, "window": _series, "skeleton": _skeleton}


def synthetic_inputs(
    shapes: Mapping[str, tuple[int, ...]],
    n: int,
    seed: int,
    dtypes: Mapping[str, str] | None = None,
) -> Arrays:
    """``n`` structured random samples per input (per-sample ``shapes``) of the input's
    dtype (``dtypes``, default float32).

    Inputs named frames/rgb get blocky images (uint8 inputs: pixels 0..255 around mid grey),
    window gets random-walk time series with steps, skeleton gets moving joint clouds; any
    other name gets standard normal noise.
    """
    rng = np.random.default_rng(seed)
    out: Arrays = {}
    for name, shape in shapes.items():
        make = _GENERATORS.get(name)
        data = make(rng, n, tuple(shape)) if make else rng.standard_normal((n, *shape))
        dtype = np.dtype((dtypes or {}).get(name, "float32"))
        if dtype == np.uint8:
            data = np.clip(np.rint(128.0 + 48.0 * data), 0, 255)
        out[name] = data.astype(dtype)
    return out


def load_dataset(
    path: Path,
    shapes: Mapping[str, tuple[int, ...]],
    dtypes: Mapping[str, str] | None = None,
) -> Arrays:
    """Read a ``.npz`` of model inputs and check names, per-sample shapes and dtypes
    (``dtypes``, default float32: a float array for a uint8 input is refused, not cast)."""
    try:
        with np.load(path, allow_pickle=False) as data:
            arrays = {name: np.asarray(data[name]) for name in data.files}
    except (OSError, ValueError) as exc:
        raise ConfigError(f"cannot read calibration dataset {path}: {exc}") from exc
    if set(arrays) != set(shapes):
        raise ConfigError(
            f"{path}: arrays are {sorted(arrays)}, expected one per model input {sorted(shapes)}"
        )
    counts = {name: a.shape[0] if a.ndim else 0 for name, a in arrays.items()}
    for name in shapes:
        want = np.dtype((dtypes or {}).get(name, "float32"))
        if arrays[name].dtype == want:
            continue
        if want == np.float32 and np.issubdtype(arrays[name].dtype, np.floating):
            arrays[name] = arrays[name].astype(np.float32)  # float64 windows are fine
            continue
        raise ConfigError(f"{path}: array {name!r} is {arrays[name].dtype}, expected {want}")
    for name, shape in shapes.items():
        if arrays[name].shape[1:] != tuple(shape):
            raise ConfigError(
                f"{path}: array {name!r} has shape {arrays[name].shape}, expected [N, *{shape}]"
            )
    if len(set(counts.values())) != 1 or min(counts.values()) < 2:
        raise ConfigError(f"{path}: need the same number N >= 2 of samples per input, got {counts}")
    return {name: arrays[name] for name in shapes}


def split_dataset(data: Arrays, held_out_fraction: float = 0.25) -> tuple[Arrays, Arrays]:
    """First part for calibration, the rest (at least one sample) held out."""
    n = next(iter(data.values())).shape[0]
    held = min(n - 1, max(1, round(n * held_out_fraction)))
    return {k: v[: n - held] for k, v in data.items()}, {k: v[n - held :] for k, v in data.items()}


class _Reader:
    """onnxruntime CalibrationDataReader over in-memory arrays, a few samples per batch.

    ``__len__`` and ``set_range`` let ``CalibStridedMinMax`` calibrate one batch at a time,
    merging ranges as it goes, so the calibrator never holds every activation of the set.
    """

    def __init__(self, data: Arrays) -> None:
        self._data = data
        n = next(iter(data.values())).shape[0]
        self._starts = list(range(0, n, _CALIBRATION_BATCH))
        self.set_range(0, len(self._starts))

    def __len__(self) -> int:
        return len(self._starts)

    def set_range(self, start_index: int, end_index: int) -> None:
        self._batches = iter(self._starts[start_index:end_index])

    def get_next(self) -> Arrays | None:
        start = next(self._batches, None)
        if start is None:
            return None
        return {k: v[start : start + _CALIBRATION_BATCH] for k, v in self._data.items()}


def ort_session(path: Path, threads: int) -> Any:
    """An onnxruntime CPU session with ``threads`` intra-op threads; ModelError if it fails."""
    import onnxruntime as ort

    options = ort.SessionOptions()
    options.intra_op_num_threads = threads
    options.inter_op_num_threads = 1
    try:
        return ort.InferenceSession(str(path), options, providers=["CPUExecutionProvider"])
    except Exception as exc:  # onnxruntime raises its own untyped exceptions
        raise ModelError(f"onnxruntime cannot load {path}: {exc}") from exc


def _probs(session: Any, data: Arrays, output: str) -> np.ndarray:
    n = next(iter(data.values())).shape[0]
    chunks = [
        session.run([output], {k: v[i : i + 8] for k, v in data.items()})[0] for i in range(0, n, 8)
    ]
    return np.concatenate(chunks)


def agreement(
    fp32_path: Path, int8_path: Path, held_out: Arrays, *, output: str = "probs", threads: int = 2
) -> dict[str, float | int]:
    """Top-1 agreement and probability differences of int8 vs fp32 on ``held_out``."""
    ref = _probs(ort_session(fp32_path, threads), held_out, output)
    got = _probs(ort_session(int8_path, threads), held_out, output)
    diff = np.abs(ref - got)
    return {
        "samples": int(ref.shape[0]),
        "top1_agreement": float(np.mean(ref.argmax(1) == got.argmax(1))),
        "max_prob_abs_diff": float(diff.max()),
        "mean_prob_abs_diff": float(diff.mean()),
    }


#: Convolutions with fewer input channels per group than this stay float: onnxruntime's int8
#: kernels are slower than its fp32 ones there (the safety net's 3-channel 7x7x7 conv 1 took
#: 1.6x its fp32 time in int8, measured), and they hold a negligible share of the weights.
MIN_INT8_CONV_CHANNELS = 16


def _float_nodes(path: Path, min_conv_channels: int = MIN_INT8_CONV_CHANNELS) -> list[str]:
    """Nodes that stay float: Softmax (int8 probabilities would move in steps of 1/256),
    BatchNormalization the exporter could not fold (rank-1 weights have no channel axis to
    quantise per channel), and convolutions with fewer than ``min_conv_channels`` input
    channels per group (0: every convolution is quantised)."""
    import onnx

    graph = onnx.load(str(path), load_external_data=False).graph
    weights = {init.name: list(init.dims) for init in graph.initializer}
    keep = []
    for node in graph.node:
        if node.op_type in ("Softmax", "BatchNormalization"):
            keep.append(node.name)
        elif node.op_type == "Conv":
            dims = weights.get(node.input[1]) if len(node.input) > 1 else None
            if dims is not None and len(dims) > 1 and dims[1] < min_conv_channels:
                keep.append(node.name)
    return keep


def quantize_int8(
    fp32_path: Path,
    int8_path: Path,
    *,
    calibration: Arrays,
    held_out: Arrays,
    calibration_source: str,
    held_out_source: str,
    per_channel: bool = True,
    threads: int = 2,
    min_conv_channels: int = MIN_INT8_CONV_CHANNELS,
) -> dict[str, Any]:
    """Write the QDQ int8 model and return the report stored in the manifest.
    ``min_conv_channels``: convolutions with fewer input channels per group stay float
    (``MIN_INT8_CONV_CHANNELS`` by default, tuned for onnxruntime; 0 quantises them all,
    which OpenVINO's AMX int8 kernels may prefer: docs/performance.md)."""
    if min_conv_channels < 0:
        raise ConfigError(f"min_conv_channels must be >= 0, got {min_conv_channels}")
    from onnxruntime.quantization import (
        CalibrationMethod,
        QuantFormat,
        QuantType,
        quant_pre_process,
        quantize_static,
    )

    with tempfile.TemporaryDirectory(prefix="hrc-quant-") as tmp:
        prepared = Path(tmp) / "prepared.onnx"
        try:
            # ONNX shape inference + graph folding first, as onnxruntime recommends for QDQ.
            # Its symbolic shape inference (meant for transformers) fails on the fusion
            # graph's reshapes; the CNNs need only ONNX's own.
            quant_pre_process(str(fp32_path), str(prepared), skip_symbolic_shape=True)
            keep_float = _float_nodes(prepared, min_conv_channels)
            quantize_static(
                str(prepared),
                str(int8_path),
                _Reader(calibration),
                quant_format=QuantFormat.QDQ,
                per_channel=per_channel,
                activation_type=QuantType.QUInt8,
                weight_type=QuantType.QInt8,
                calibrate_method=CalibrationMethod.MinMax,
                nodes_to_exclude=keep_float,
                extra_options={"CalibStridedMinMax": 1},
            )
        except Exception as exc:  # the quantiser raises plain Exceptions of many kinds
            raise ModelError(f"int8 quantisation of {fp32_path} failed: {exc}") from exc
    report: dict[str, Any] = {
        "tool": "onnxruntime.quantization.quantize_static",
        "format": "QDQ",
        "activation_type": "uint8",
        "weight_type": "int8",
        "per_channel": per_channel,
        "calibrate_method": "MinMax",
        "min_conv_channels": min_conv_channels,
        "float_nodes": keep_float,
        "calibration": {
            "source": calibration_source,
            "samples": int(next(iter(calibration.values())).shape[0]),
        },
    }
    agree = agreement(fp32_path, int8_path, held_out, threads=threads)
    report["held_out"] = {"source": held_out_source, "samples": agree["samples"]}
    report["top1_agreement"] = agree["top1_agreement"]
    report["max_prob_abs_diff"] = agree["max_prob_abs_diff"]
    report["mean_prob_abs_diff"] = agree["mean_prob_abs_diff"]
    return report
