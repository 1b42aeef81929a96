"""Pixels <-> wire images: lossless round trips, declared sizes enforced, corrupt data refused."""

from __future__ import annotations

import numpy as np
import pytest

from edge.errors import SourceError
from edge.images import decode_depth, decode_rgb, encode_depth, encode_rgb, image_size
from shared.wire import Image, WireError, WireReason


def _gradient(h: int = 48, w: int = 64) -> np.ndarray:
    y, x = np.mgrid[0:h, 0:w]
    return np.stack([x * 4 % 256, y * 5 % 256, (x + y) % 256], axis=-1).astype(np.uint8)


@pytest.mark.parametrize("encoding", ["png", "raw"])
def test_lossless_rgb_encodings_round_trip_exactly(encoding: str) -> None:
    rgb = _gradient()
    image = encode_rgb(rgb, encoding)
    assert (image.width, image.height) == (64, 48)
    np.testing.assert_array_equal(decode_rgb(image), rgb)


def test_jpeg_round_trip_keeps_size_and_channel_order() -> None:
    rgb = np.zeros((40, 60, 3), np.uint8)
    rgb[..., 0] = 220  # pure red: a BGR mix-up would decode as blue
    back = decode_rgb(encode_rgb(rgb, "jpeg", quality=95))
    assert back.shape == (40, 60, 3)
    assert back[..., 0].mean() > 200 and back[..., 2].mean() < 20


@pytest.mark.parametrize("encoding", ["png", "raw"])
def test_depth_round_trips_16_bit_exactly(encoding: str) -> None:
    depth = (np.arange(424 * 512, dtype=np.uint32) % 8000).astype(np.uint16).reshape(424, 512)
    back = decode_depth(encode_depth(depth, encoding))
    assert back.dtype == np.uint16
    np.testing.assert_array_equal(back, depth)


@pytest.mark.parametrize("encoding", ["jpeg", "png"])
def test_header_size_is_read_without_decoding(encoding: str) -> None:
    assert image_size(encode_rgb(_gradient(30, 70), encoding)) == (70, 30)


@pytest.mark.parametrize("encoding", ["jpeg", "png"])
def test_declared_size_that_disagrees_with_the_data_is_refused(encoding: str) -> None:
    real = encode_rgb(_gradient(30, 70), encoding)
    lying = Image(encoding, 69, 30, real.data)
    with pytest.raises(WireError, match=f"declared 69x30, the {encoding} data is 70x30") as info:
        decode_rgb(lying)
    assert info.value.reason is WireReason.BAD_SHAPE


def test_corrupt_jpeg_body_is_refused() -> None:
    real = encode_rgb(_gradient(), "jpeg")
    header_only = Image("jpeg", 64, 48, real.data[: len(real.data) // 8])
    with pytest.raises(WireError) as info:
        decode_rgb(header_only)
    assert info.value.reason is WireReason.TRUNCATED  # cut before its size header


def test_truncated_png_header_is_refused() -> None:
    with pytest.raises(WireError, match="IHDR") as info:
        decode_rgb(Image("png", 4, 4, b"\x89PNG\r\n\x1a\n" + bytes(4)))
    assert info.value.reason is WireReason.TRUNCATED


def test_colour_png_is_not_accepted_as_depth() -> None:
    with pytest.raises(WireError, match="16-bit single-channel") as info:
        decode_depth(encode_rgb(_gradient(), "png"))
    assert info.value.reason is WireReason.BAD_IMAGE


def test_jpeg_is_not_accepted_as_depth() -> None:
    with pytest.raises(WireError, match="png or raw"):
        decode_depth(encode_rgb(_gradient(), "jpeg"))


@pytest.mark.parametrize(
    "array",
    [np.zeros((4, 4), np.uint8), np.zeros((4, 4, 3), np.float32), np.zeros((4, 4, 4), np.uint8)],
)
def test_encoding_refuses_arrays_that_are_not_rgb_uint8(array: np.ndarray) -> None:
    with pytest.raises(SourceError, match=r"expected \(H, W, 3\) uint8 RGB"):
        encode_rgb(array)


def test_encoding_refuses_unknown_encodings() -> None:
    with pytest.raises(SourceError, match="expected jpeg, png or raw"):
        encode_rgb(_gradient(), "webp")
    with pytest.raises(SourceError, match="expected png or raw"):
        encode_depth(np.zeros((4, 4), np.uint16), "jpeg")
