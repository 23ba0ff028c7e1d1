"""The colour filter array: the single value each RGGB site sees, demosaicing (OpenCV's
edge-aware) and the daylight white balance of a sensor's channel quantum efficiencies."""

from __future__ import annotations

import cv2
import numpy as np


def mosaic_rggb(rgb: np.ndarray) -> np.ndarray:
    """The single value each site of an RGGB filter array sees, ``(h, w, 3) -> (h, w)``:
    R at (even row, even column), B at (odd, odd), G elsewhere."""
    raw = rgb[..., 1].copy()
    raw[0::2, 0::2] = rgb[0::2, 0::2, 0]
    raw[1::2, 1::2] = rgb[1::2, 1::2, 2]
    return raw


def channel_of_site(h: int, w: int) -> np.ndarray:
    """Colour channel index (0 R, 1 G, 2 B) of each RGGB site, ``(h, w)`` uint8."""
    ch = np.ones((h, w), np.uint8)
    ch[0::2, 0::2] = 0
    ch[1::2, 1::2] = 2
    return ch


def demosaic(raw_dn: np.ndarray) -> np.ndarray:
    """RGGB raw ``(h, w)`` uint16 to RGB ``(h, w, 3)`` uint16 (OpenCV, edge-aware)."""
    return cv2.cvtColor(np.ascontiguousarray(raw_dn), cv2.COLOR_BayerRGGB2RGB_EA)


def white_balance_gains(qe) -> np.ndarray:
    """Daylight white balance for a sensor with channel quantum efficiencies ``qe``: gains
    that make a grey surface read equal in R, G, B (green gain 1)."""
    q = np.asarray(qe, dtype=float)
    return (q[1] / q).astype(np.float32)
