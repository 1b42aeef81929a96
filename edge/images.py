"""Pixels <-> ``shared.wire.Image``: the one place that JPEG/PNG-encodes and decodes with cv2.

Colour arrays are (H, W, 3) uint8 in RGB order (the wire's ``rgb``; cv2 itself works in BGR,
the conversion happens here). Depth arrays are (H, W) uint16 millimetres. Decoding checks
that the pixels are the declared ``width`` x ``height`` before and after cv2 decodes them
(the size in a PNG/JPEG header is read first, so a payload that declares 10x10 but holds
a 60000x60000 image is refused without allocating it). Decoding errors are
``shared.wire.WireError`` (the frame is malformed); encoding errors are ``SourceError``.
"""

from __future__ import annotations

import struct
from collections.abc import Iterator
from pathlib import Path

import cv2
import numpy as np

from edge.errors import SourceError
from shared.wire import MAX_IMAGE_SIDE, Image, WireError, WireReason

__all__ = [
    "decode_depth",
    "decode_rgb",
    "encode_depth",
    "encode_rgb",
    "image_size",
    "read_video_rgb",
    "reduced_size",
]

# JPEG start-of-frame markers that carry the image size (SOF0..SOF15 less DHT, JPG, DAC).
_SOF = {0xC0, 0xC1, 0xC2, 0xC3, 0xC5, 0xC6, 0xC7, 0xC9, 0xCA, 0xCB, 0xCD, 0xCE, 0xCF}


def image_size(image: Image) -> tuple[int, int]:
    """The (width, height) an encoded image's own header states; raw images: the declared one.

    Raises ``WireError`` when a JPEG/PNG header is missing or cut short.
    """
    data = image.data
    if image.encoding == "raw":
        return image.width, image.height
    if image.encoding == "png":
        # Signature (8), IHDR length (4) and type (4), then width and height big-endian.
        if len(data) < 24 or data[12:16] != b"IHDR":
            raise WireError(
                "png image: expected an IHDR header, got a truncated file", WireReason.TRUNCATED
            )
        width, height = struct.unpack(">II", data[16:24])
        return width, height
    i = 2
    while i + 4 <= len(data):
        if data[i] != 0xFF:
            raise WireError(
                f"jpeg image: expected a marker at byte {i}, got {data[i]:#04x}",
                WireReason.BAD_IMAGE,
            )
        marker = data[i + 1]
        if marker == 0xFF:  # fill byte
            i += 1
            continue
        if marker == 0x01 or 0xD0 <= marker <= 0xD7:  # markers without a length
            i += 2
            continue
        (length,) = struct.unpack(">H", data[i + 2 : i + 4])
        if marker in _SOF:
            if i + 9 > len(data):
                break
            height, width = struct.unpack(">HH", data[i + 5 : i + 9])
            return width, height
        i += 2 + length
    raise WireError(
        "jpeg image: expected a start-of-frame header with the size, got none",
        WireReason.TRUNCATED,
    )


def _check_declared(image: Image, what: str) -> None:
    width, height = image_size(image)
    if (width, height) != (image.width, image.height):
        raise WireError(
            f"{what}: declared {image.width}x{image.height}, "
            f"the {image.encoding} data is {width}x{height}",
            WireReason.BAD_SHAPE,
        )


def _imdecode(image: Image, flags: int, what: str) -> np.ndarray:
    try:
        pixels = cv2.imdecode(np.frombuffer(image.data, dtype=np.uint8), flags)
    except cv2.error as exc:
        raise WireError(
            f"{what}: {image.encoding} data cannot be decoded: {exc}", WireReason.BAD_IMAGE
        ) from exc
    if pixels is None:
        raise WireError(
            f"{what}: {image.encoding} data cannot be decoded (corrupt file)", WireReason.BAD_IMAGE
        )
    return pixels


#: ``decode_rgb(reduce=...)``: cv2's reduced-size decoding (JPEG scales in the DCT domain).
_REDUCED = {
    1: cv2.IMREAD_COLOR,
    2: cv2.IMREAD_REDUCED_COLOR_2,
    4: cv2.IMREAD_REDUCED_COLOR_4,
    8: cv2.IMREAD_REDUCED_COLOR_8,
}


def reduced_size(width: int, height: int, reduce: int) -> tuple[int, int]:
    """The (width, height) of a raw image reduced by ``decode_rgb``: each side divided,
    rounded down (at least 1). cv2's reduced JPEG/PNG decoding may round a side up instead."""
    return max(1, width // reduce), max(1, height // reduce)


def _reduced_ok(shape: tuple[int, ...], width: int, height: int, reduce: int) -> bool:
    h, w = shape[:2]
    return w in (max(1, width // reduce), -(-width // reduce)) and h in (
        max(1, height // reduce),
        -(-height // reduce),
    )


def decode_rgb(image: Image, reduce: int = 1) -> np.ndarray:
    """(H, W, 3) uint8 RGB pixels of a colour image; ``WireError`` if malformed or mis-sized.

    ``reduce`` (1, 2, 4 or 8) decodes at 1/reduce of each side (``reduced_size``): for JPEG
    cv2 scales in the DCT domain, several times faster than a full decode and a resize;
    a side is divided and rounded down or (cv2's decoders, odd sizes) up.
    """
    if reduce not in _REDUCED:
        raise ValueError(f"reduce: expected one of {sorted(_REDUCED)}, got {reduce!r}")
    if reduce > 1 and min(image.width, image.height) < 8 * reduce:
        raise ValueError(
            f"reduce {reduce}: {image.width}x{image.height} is too small (each side must be "
            f"at least {8 * reduce} pixels)"
        )
    _check_declared(image, "rgb")
    want_w, want_h = reduced_size(image.width, image.height, reduce)
    if image.encoding == "raw":
        expected = image.width * image.height * 3
        if len(image.data) != expected:
            raise WireError(
                f"rgb: expected {expected} raw bytes, got {len(image.data)}", WireReason.BAD_SHAPE
            )
        rgb = np.frombuffer(image.data, np.uint8).reshape(image.height, image.width, 3)
        if reduce == 1:
            return rgb
        return cv2.resize(rgb, (want_w, want_h), interpolation=cv2.INTER_AREA)
    bgr = _imdecode(image, _REDUCED[reduce], "rgb")
    if not _reduced_ok(bgr.shape, image.width, image.height, reduce):
        raise WireError(
            f"rgb: declared {image.width}x{image.height}, decoded {bgr.shape[1]}x{bgr.shape[0]}"
            + (f" at 1/{reduce}" if reduce > 1 else ""),
            WireReason.BAD_SHAPE,
        )
    return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)


def decode_depth(image: Image) -> np.ndarray:
    """(H, W) uint16 millimetres of a depth image; ``WireError`` if malformed or mis-sized."""
    if image.encoding not in ("png", "raw"):
        raise WireError(f"depth: expected png or raw, got {image.encoding!r}", WireReason.BAD_IMAGE)
    _check_declared(image, "depth")
    if image.encoding == "raw":
        expected = image.width * image.height * 2
        if len(image.data) != expected:
            raise WireError(
                f"depth: expected {expected} raw bytes, got {len(image.data)}", WireReason.BAD_SHAPE
            )
        depth = np.frombuffer(image.data, "<u2").reshape(image.height, image.width)
        return depth.astype(np.uint16, copy=False)
    depth = _imdecode(image, cv2.IMREAD_UNCHANGED, "depth")
    if depth.dtype != np.uint16 or depth.ndim != 2:
        raise WireError(
            f"depth: expected a 16-bit single-channel png, got {depth.dtype} with shape "
            f"{depth.shape}",
            WireReason.BAD_IMAGE,
        )
    if depth.shape != (image.height, image.width):
        raise WireError(
            f"depth: declared {image.width}x{image.height}, decoded "
            f"{depth.shape[1]}x{depth.shape[0]}",
            WireReason.BAD_SHAPE,
        )
    return depth


def _checked(array: np.ndarray, ndim: int, dtype: type, what: str) -> np.ndarray:
    if array.dtype != dtype or array.ndim != ndim or (ndim == 3 and array.shape[2] != 3):
        expected = "(H, W, 3) uint8 RGB" if ndim == 3 else "(H, W) uint16"
        raise SourceError(f"{what}: expected {expected}, got {array.dtype} {array.shape}")
    height, width = array.shape[:2]
    if not (1 <= width <= MAX_IMAGE_SIDE and 1 <= height <= MAX_IMAGE_SIDE):
        raise SourceError(f"{what}: {width}x{height} is outside 1..{MAX_IMAGE_SIDE} per side")
    return np.ascontiguousarray(array)


def _imencode(ext: str, array: np.ndarray, params: list[int], what: str) -> bytes:
    ok, buffer = cv2.imencode(ext, array, params)
    if not ok:
        raise SourceError(f"{what}: cv2 could not encode {array.shape} as {ext}")
    return buffer.tobytes()


def encode_rgb(rgb: np.ndarray, encoding: str = "jpeg", *, quality: int = 90) -> Image:
    """Encode (H, W, 3) uint8 RGB pixels as a wire ``Image`` (``jpeg``, ``png`` or ``raw``)."""
    rgb = _checked(rgb, 3, np.uint8, "rgb")
    height, width = rgb.shape[:2]
    if encoding == "raw":
        return Image("raw", width, height, rgb.tobytes())
    bgr = cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR)
    if encoding == "jpeg":
        data = _imencode(".jpg", bgr, [cv2.IMWRITE_JPEG_QUALITY, quality], "rgb")
    elif encoding == "png":
        data = _imencode(".png", bgr, [cv2.IMWRITE_PNG_COMPRESSION, 1], "rgb")
    else:
        raise SourceError(f"rgb encoding: expected jpeg, png or raw, got {encoding!r}")
    return Image(encoding, width, height, data)


def encode_depth(depth: np.ndarray, encoding: str = "png") -> Image:
    """Encode (H, W) uint16 millimetres as a wire ``Image`` (16-bit ``png`` or ``raw``)."""
    depth = _checked(depth, 2, np.uint16, "depth")
    height, width = depth.shape
    if encoding == "raw":
        return Image("raw", width, height, depth.astype("<u2").tobytes())
    if encoding != "png":
        raise SourceError(f"depth encoding: expected png or raw, got {encoding!r}")
    return Image(
        "png", width, height, _imencode(".png", depth, [cv2.IMWRITE_PNG_COMPRESSION, 1], "depth")
    )


def read_video_rgb(
    path: Path | str, size: tuple[int, int] | None = None, limit: int | None = None
) -> Iterator[np.ndarray]:
    """The frames of a video file as (H, W, 3) uint8 RGB, resized to ``size`` = (width,
    height) when given, at most ``limit`` of them. ``SourceError`` if cv2 cannot open it."""
    capture = cv2.VideoCapture(str(path))
    if not capture.isOpened():
        raise SourceError(f"{path}: cv2 cannot open the video")
    try:
        count = 0
        while limit is None or count < limit:
            ok, bgr = capture.read()
            if not ok:
                return
            if size is not None and (bgr.shape[1], bgr.shape[0]) != size:
                bgr = cv2.resize(bgr, size, interpolation=cv2.INTER_AREA)
            yield cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
            count += 1
    finally:
        capture.release()
