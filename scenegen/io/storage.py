"""Storage of the frames: PNG (lossless) or JPEG at a set quality.

Images are RGB uint8 in memory and on disk in the usual file orientation; the dataset's
manifest records each file's sha256 whatever the format.

PNG is written here rather than by OpenCV: every row with the *Up* filter (the difference to
the row above, PNG filter type 2) and the zlib stream made by libdeflate at level 1, in one
IDAT chunk. A full-size frame encodes 1.5-1.8x faster than through OpenCV's libpng at its
default level, for a file within a few % of its size (docs/throughput.md), and any PNG reader
decodes the same pixels. libdeflate's output depends only on its input, level and version,
not on the CPU, so the same image gives the same file bytes on every machine that has the
same ``deflate`` release. JPEG goes through OpenCV's encoder.
"""

from __future__ import annotations

import struct

import cv2
import deflate
import numpy as np

from ..errors import DatasetError

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
PNG_DEFLATE_LEVEL = 1  # libdeflate's fastest; levels 2-6 gave files within 1 % of its size, slower

FORMATS = {"png": ".png", "jpeg": ".jpg"}


def encode(rgb: np.ndarray, fmt: str = "png", jpeg_quality: int = 95) -> bytes:
    """The file bytes of ``rgb (h, w, 3)`` uint8 as ``fmt`` (png | jpeg)."""
    if fmt == "png":
        return encode_png(rgb)
    if fmt != "jpeg":
        raise ValueError(f"image format: expected one of {', '.join(FORMATS)}, got {fmt!r}")
    bgr = np.ascontiguousarray(rgb[..., ::-1])
    ok, buf = cv2.imencode(".jpg", bgr, [cv2.IMWRITE_JPEG_QUALITY, int(jpeg_quality)])
    if not ok:  # pragma: no cover
        raise DatasetError(f"{fmt} encoding failed")
    return buf.tobytes()


def _png_chunk(kind: bytes, data: bytes) -> bytes:
    crc = deflate.crc32(data, deflate.crc32(kind))
    return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", crc)


def encode_png(img: np.ndarray) -> bytes:
    """PNG file bytes of ``img``: (h, w, 3) RGB or (h, w) grey, uint8; 8 bits per sample,
    not interlaced, every row Up-filtered, one IDAT chunk (the module's docstring)."""
    if img.dtype != np.uint8 or img.ndim not in (2, 3) or (img.ndim == 3 and img.shape[2] != 3):
        raise ValueError(f"img: expected uint8 (h, w) or (h, w, 3), got {img.dtype} {img.shape}")
    h, w = img.shape[:2]
    if h == 0 or w == 0:
        raise ValueError(f"img: expected a non-empty image, got {img.shape}")
    rows = np.ascontiguousarray(img).reshape(h, -1)
    filtered = np.empty((h, rows.shape[1] + 1), np.uint8)
    filtered[:, 0] = 2  # Up: each byte minus the byte above it, modulo 256 (row 0: minus 0)
    filtered[0, 1:] = rows[0]
    np.subtract(rows[1:], rows[:-1], out=filtered[1:, 1:])
    ihdr = struct.pack(">IIBBBBB", w, h, 8, 2 if img.ndim == 3 else 0, 0, 0, 0)
    idat = deflate.zlib_compress(filtered.tobytes(), PNG_DEFLATE_LEVEL)
    return PNG_SIGNATURE + _png_chunk(b"IHDR", ihdr) + _png_chunk(b"IDAT", idat) + _png_chunk(b"IEND", b"")


def decode(data: bytes) -> np.ndarray:
    """RGB uint8 of PNG or JPEG file bytes."""
    im = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)
    if im is None:
        raise DatasetError("not a PNG or JPEG image")
    return im[..., ::-1].copy()


def decode_luma(data: bytes) -> np.ndarray:
    """uint8 (h, w) luma of PNG or JPEG file bytes, as the decoder makes it (for a JPEG its Y
    plane, not a conversion of the RGB): what feature extraction takes."""
    im = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_GRAYSCALE)
    if im is None:
        raise DatasetError("not a PNG or JPEG image")
    return im


def encode_grey_png(grey: np.ndarray) -> bytes:
    """PNG bytes of a single-channel uint8 image (the cause masks)."""
    return encode_png(np.asarray(grey, dtype=np.uint8))


def decode_grey(data: bytes) -> np.ndarray:
    """uint8 (h, w) of a single-channel PNG's bytes."""
    im = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED)
    if im is None or im.ndim != 2:
        raise DatasetError("not a single-channel PNG")
    return im
