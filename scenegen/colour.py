"""Colour: the display encoding of the scene's colours (sRGB). The camera's colour filter
array, demosaicing and white balance are :mod:`scenegen.camera.cfa`.

The renderer's 8-bit colours are read as sRGB-encoded reflectances (a meadow's
(96, 124, 62) is a linear reflectance of about 0.12 in green); :func:`linear_from_srgb`
and :func:`srgb_from_linear` are the IEC 61966-2-1 curves.
"""

from __future__ import annotations

import numpy as np


def linear_from_srgb(rgb_u8: np.ndarray) -> np.ndarray:
    """sRGB-encoded uint8 ``(h, w, 3)`` (any shape) to linear values in [0, 1], float32: the
    curve's 256 values looked up (the same numbers :func:`linear_from_srgb_float` gives)."""
    a = np.asarray(rgb_u8)
    if a.dtype != np.uint8:
        return linear_from_srgb_float(a.astype(np.float32))
    return np.take(_LINEAR_OF_U8, a)


def srgb_from_linear(lin: np.ndarray) -> np.ndarray:
    """Linear values (clipped to [0, 1]) to sRGB-encoded uint8."""
    v = srgb_from_linear_float(lin)
    np.rint(v, out=v)
    return np.clip(v, 0, 255, out=v).astype(np.uint8)


def srgb_from_linear_float(lin: np.ndarray) -> np.ndarray:
    """The sRGB encoding of linear values, unquantised: float32 in [0, 255]."""
    c = np.clip(np.asarray(lin, dtype=np.float32), 0.0, 1.0)
    # 255 (1.055 c^(1/2.4) - 0.055), or 255 (12.92 c) at the toe; float32 throughout, in place
    v = np.power(c, 1 / 2.4)
    v *= 1.055
    v -= 0.055
    np.copyto(v, 12.92 * c, where=c <= 0.0031308)
    v *= 255.0
    return v


def linear_from_srgb_float(v: np.ndarray) -> np.ndarray:
    """Inverse of :func:`srgb_from_linear_float` (float values in [0, 255])."""
    c = np.clip(np.asarray(v, dtype=np.float32), 0.0, 255.0) / 255.0
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4).astype(np.float32)


_LINEAR_OF_U8 = linear_from_srgb_float(np.arange(256, dtype=np.float32))  # (256,) float32
