"""Storage of the frames: PNG (lossless) or JPEG at a set quality, both through OpenCV.

Images are RGB uint8 in memory and on disk in the usual file orientation; the dataset's
manifest records each file's sha256 whatever the format.
"""

from __future__ import annotations

import cv2
import numpy as np

from .errors import DatasetError

FORMATS = {"png": ".png", "jpeg": ".jpg"}


def encode(rgb: np.ndarray, fmt: str = "png", jpeg_quality: int = 95) -> bytes:
    """The file bytes of ``rgb (h, w, 3)`` uint8 as ``fmt`` (png | jpeg)."""
    bgr = np.ascontiguousarray(rgb[..., ::-1])
    if fmt == "png":
        ok, buf = cv2.imencode(".png", bgr)
    elif fmt == "jpeg":
        ok, buf = cv2.imencode(".jpg", bgr, [cv2.IMWRITE_JPEG_QUALITY, int(jpeg_quality)])
    else:
        raise ValueError(f"image format: expected one of {', '.join(FORMATS)}, got {fmt!r}")
    if not ok:  # pragma: no cover
        raise DatasetError(f"{fmt} encoding failed")
    return buf.tobytes()


def decode(data: bytes) -> np.ndarray:
    """RGB uint8 of PNG or JPEG file bytes."""
    im = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)
    if im is None:
        raise DatasetError("not a PNG or JPEG image")
    return im[..., ::-1].copy()


def encode_grey_png(grey: np.ndarray) -> bytes:
    """PNG bytes of a single-channel uint8 image (the cause masks)."""
    ok, buf = cv2.imencode(".png", np.ascontiguousarray(grey, dtype=np.uint8))
    if not ok:  # pragma: no cover
        raise DatasetError("png encoding failed")
    return buf.tobytes()


def decode_grey(data: bytes) -> np.ndarray:
    """uint8 (h, w) of a single-channel PNG's bytes."""
    im = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED)
    if im is None or im.ndim != 2:
        raise DatasetError("not a single-channel PNG")
    return im
