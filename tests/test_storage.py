"""Storage: PNG is lossless and readable by other libraries; JPEG at quality q is OpenCV's encoder at q."""

import io
import struct
import zlib

import cv2
import numpy as np
import pytest

from scenegen.io import storage


@pytest.fixture
def img(rng):
    base = cv2.GaussianBlur(rng.uniform(0, 255, (96, 128, 3)).astype(np.float32), (0, 0), 2.0)
    return np.clip(base, 0, 255).astype(np.uint8)


def test_png_round_trip_is_exact(img):
    assert np.array_equal(storage.decode(storage.encode(img, "png")), img)


@pytest.mark.parametrize("q", [80, 95])
def test_jpeg_is_opencvs_encoder_at_the_quality(img, q):
    data = storage.encode(img, "jpeg", q)
    ok, ref = cv2.imencode(".jpg", img[..., ::-1], [cv2.IMWRITE_JPEG_QUALITY, q])
    assert data == ref.tobytes()
    out = storage.decode(data)
    psnr = 10 * np.log10(255**2 / np.mean((out.astype(float) - img) ** 2))
    assert psnr > 30
    assert len(storage.encode(img, "jpeg", 50)) < len(data)


def test_unknown_format_is_refused(img):
    with pytest.raises(ValueError, match="image format"):
        storage.encode(img, "tiff")


def _chunks(data: bytes):
    """(type, payload, stored crc) of each chunk of a PNG file, read by the spec's layout."""
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    i, out = 8, []
    while i < len(data):
        n = int.from_bytes(data[i : i + 4], "big")
        kind, payload = data[i + 4 : i + 8], data[i + 8 : i + 8 + n]
        out.append((kind, payload, int.from_bytes(data[i + 8 + n : i + 12 + n], "big")))
        i += 12 + n
    return out


@pytest.mark.parametrize("shape", [(96, 128, 3), (1, 1, 3), (1, 7, 3), (9, 1, 3), (33, 17), (1, 1)])
def test_png_of_any_byte_values_decodes_to_the_same_pixels_in_another_library(rng, shape):
    from PIL import Image  # Pillow (matplotlib's dependency): its own PNG reader, not OpenCV's

    img = rng.integers(0, 256, shape, dtype=np.uint8)
    img.reshape(-1)[::5] = 255  # the Up filter's differences wrap modulo 256 both ways
    img.reshape(-1)[1::5] = 0
    data = storage.encode(img, "png") if img.ndim == 3 else storage.encode_grey_png(img)
    with Image.open(io.BytesIO(data)) as im:
        assert im.mode == ("RGB" if img.ndim == 3 else "L")
        assert np.array_equal(np.asarray(im), img)
    back = storage.decode(data) if img.ndim == 3 else storage.decode_grey(data)
    assert np.array_equal(back, img)


def test_png_chunks_are_well_formed_and_the_encoding_is_repeatable(img):
    data = storage.encode(img, "png")
    chunks = _chunks(data)
    assert [c[0] for c in chunks] == [b"IHDR", b"IDAT", b"IEND"]
    for kind, payload, crc in chunks:
        assert zlib.crc32(kind + payload) == crc
    w, h, depth, colour, comp, filt, interlace = struct.unpack(">IIBBBBB", chunks[0][1])
    assert (w, h, depth, colour, comp, filt, interlace) == (128, 96, 8, 2, 0, 0, 0)
    raw = np.frombuffer(zlib.decompress(chunks[1][1]), np.uint8).reshape(96, 1 + 128 * 3)
    assert np.all(raw[:, 0] == 2)  # every row Up-filtered
    assert storage.encode(img.copy(), "png") == data


def test_png_refuses_what_it_cannot_store(img):
    with pytest.raises(ValueError, match="uint8"):
        storage.encode_png(img.astype(np.uint16))
    with pytest.raises(ValueError, match=r"\(h, w, 3\)"):
        storage.encode_png(img[..., :2])
    with pytest.raises(ValueError, match="non-empty"):
        storage.encode_png(img[:0])
