"""ArUco landmark detection with sub-pixel corners."""

from __future__ import annotations

import cv2
import numpy as np

from scenegen.markers import aruco_dictionary

PAD_PX = 16  # OpenCV misses markers within a few tens of pixels of the border: detect on a padded copy


def detect_markers(gray: np.ndarray, dictionary: str) -> dict[int, np.ndarray]:
    """{marker id: corners (4, 2) px} in ArUco order, refined to sub-pixel."""
    params = cv2.aruco.DetectorParameters()
    params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
    params.cornerRefinementWinSize = 4
    det = cv2.aruco.ArucoDetector(aruco_dictionary(dictionary), params)
    g = cv2.copyMakeBorder(gray, PAD_PX, PAD_PX, PAD_PX, PAD_PX, cv2.BORDER_CONSTANT, value=int(np.median(gray)))
    corners, ids, _ = det.detectMarkers(g)
    if ids is None:
        return {}
    out = {}
    for i, c in zip(ids.ravel(), corners):
        c = c.reshape(4, 2).astype(np.float64) - PAD_PX
        if int(i) in out:  # the same id twice in one image: ambiguous, keep neither
            out[int(i)] = None
            continue
        out[int(i)] = c
    return {k: v for k, v in out.items() if v is not None}
