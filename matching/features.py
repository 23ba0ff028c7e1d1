"""Feature extraction with grid bucketing, and the per-image feature cache.

Keypoints are ``xy (n, 2)`` float32 pixels (OpenCV convention), ``size (n,)``,
``angle (n,)`` deg, ``response (n,)`` and descriptors ``(n, d)`` (float32 for SIFT,
uint8 for the binary ORB and AKAZE).
"""

from __future__ import annotations

import io
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from scenegen.io.npz import read_npz

from .block import MatchingError
from .config import MatchConfig

# OpenCV's SIFT builds its first octave on the image doubled by a half-pixel-centred resize
# (pixel u of the doubled image samples the input at u / 2 - 0.25) and reports keypoints at
# u / 2, and every later octave is a subsampling of that one: each keypoint lies this far right
# of and below the place it found, in both axes. Subtracted once it is described (the
# descriptor is sampled where OpenCV found it); docs/matching.md, tests/test_matching.py.
SIFT_UPSCALE_SHIFT_PX = 0.25


def orb_place(xy: np.ndarray, octave: np.ndarray, width: int, height: int, scale_factor: float) -> np.ndarray:
    """Where ORB's keypoints ``xy (n, 2)`` px, found at pyramid levels ``octave (n,)``, lie in
    the image of ``width x height`` px.

    OpenCV's ORB makes level l by resizing level l - 1 to ``round(W / f^l) x round(H / f^l)``
    with a half-pixel-centred linear resize, so pixel u of level l samples the image at
    ``(u + 0.5) W / round(W / f^l) - 0.5``, and reports it at ``u f^l``: up to a pixel off at
    the top levels, differently in x and y, growing across the image where the rounded size's
    ratio is not ``f^l`` (docs/matching.md). Returns float32 (n, 2)."""
    level = np.asarray(octave, dtype=np.int64)
    s = float(scale_factor) ** level
    size = np.stack([np.rint(width / s), np.rint(height / s)], axis=1)  # OpenCV's cvRound: half to even, as rint
    ratio = np.array([width, height], dtype=float) / size
    return ((np.asarray(xy, dtype=float) / s[:, None] + 0.5) * ratio - 0.5).astype(np.float32)


@dataclass(frozen=True)
class Features:
    xy: np.ndarray  # (n, 2) px
    size: np.ndarray  # (n,) px
    angle: np.ndarray  # (n,) deg
    response: np.ndarray  # (n,)
    desc: np.ndarray  # (n, d)

    def __len__(self):
        return len(self.xy)


def _detector(name: str):
    """OpenCV's detector ``name`` and ``place(keypoints, width, height) -> (n, 2) float32``:
    where its keypoints lie in the image (SIFT: 0.25 px up and left of where it reports them;
    ORB: :func:`orb_place`; AKAZE: where it reports them, measured)."""
    if name == "sift":
        return cv2.SIFT_create(), lambda kps, w, h: _pts(kps) - np.float32(SIFT_UPSCALE_SHIFT_PX)
    if name == "orb":
        orb = cv2.ORB_create(nfeatures=100_000, fastThreshold=5)
        f = orb.getScaleFactor()
        return orb, lambda kps, w, h: orb_place(_pts(kps), [k.octave for k in kps], w, h, f).reshape(-1, 2)
    # OpenCV 5 moved AKAZE to the contrib module xfeatures2d
    make = cv2.AKAZE_create if hasattr(cv2, "AKAZE_create") else cv2.xfeatures2d.AKAZE_create
    return make(threshold=1e-4), lambda kps, w, h: _pts(kps) - np.float32(0.0)


def _pts(kps) -> np.ndarray:
    return np.array([k.pt for k in kps], np.float32).reshape(-1, 2)


def bucket(xy: np.ndarray, response: np.ndarray, width: int, height: int, grid: int, quota: int) -> np.ndarray:
    """Indices of at most ``quota`` strongest points per cell of a ``grid x grid`` partition."""
    cx = np.minimum((xy[:, 0] / width * grid).astype(int), grid - 1)
    cy = np.minimum((xy[:, 1] / height * grid).astype(int), grid - 1)
    cell = cy * grid + cx
    order = np.lexsort((-response, cell))
    sorted_cells = cell[order]
    start = np.searchsorted(sorted_cells, np.arange(grid * grid))
    rank = np.arange(len(order)) - start[sorted_cells]
    return np.sort(order[rank < quota])


def extract(gray: np.ndarray, cfg: MatchConfig) -> Features:
    """Detect on the whole image, keep the strongest per grid cell, describe the kept ones."""
    det, place = _detector(cfg.detector)
    kps = det.detect(gray, None)
    if not kps:
        return Features(
            np.zeros((0, 2), np.float32),
            np.zeros(0, np.float32),
            np.zeros(0, np.float32),
            np.zeros(0, np.float32),
            np.zeros((0, 128 if cfg.detector == "sift" else 32), np.uint8),
        )
    xy = np.array([k.pt for k in kps], np.float32)
    resp = np.array([k.response for k in kps], np.float32)
    h, w = gray.shape
    quota = max(1, cfg.max_features // (cfg.grid * cfg.grid))
    keep = bucket(xy, resp, w, h, cfg.grid, quota)
    kps, desc = det.compute(gray, [kps[i] for i in keep])
    return Features(
        place(kps, w, h),
        np.array([k.size for k in kps], np.float32),
        np.array([k.angle for k in kps], np.float32),
        np.array([k.response for k in kps], np.float32),
        desc,
    )


def to_bytes(f: Features, key: str = "") -> bytes:
    """An ``.npz`` of the features and the cache ``key`` they were computed for."""
    buf = io.BytesIO()
    np.savez(buf, xy=f.xy, size=f.size, angle=f.angle, response=f.response, desc=f.desc, key=np.array(key))
    return buf.getvalue()


_ARRAYS = ("xy", "size", "angle", "response", "desc")


def _checked(z: dict | None) -> Features | None:
    if z is None:
        return None
    f = Features(*(z[k] for k in _ARRAYS))
    n = len(f.xy)
    if f.xy.shape != (n, 2) or any(len(a) != n for a in (f.size, f.angle, f.response, f.desc)):
        return None
    return f


def read_checked(path) -> Features:
    """The features of an archive the stage has just made or checked (:func:`cached`). One damaged
    since (another process, a disk fault) is a one-line error naming the file, not a silent read."""
    try:
        data = Path(path).read_bytes()
    except OSError as e:
        raise MatchingError(f"{path}: cannot read ({e.strerror or e})") from None
    f = _checked(read_npz(data, _ARRAYS))
    if f is None:
        raise MatchingError(f"{path}: the features archive changed after it was checked; run matching again")
    return f


def kept_key(path) -> str | None:
    """The key one of matching's cached archives (features, marker detections, verified pairs:
    each an ``.npz`` with a ``key``) was made for, or None when it has none or does not read whole."""
    z = read_npz(path, ("key",))
    return None if z is None else str(z["key"])


def cached(path, key: str) -> Features | None:
    """The features cached at ``path`` if the file reads whole (:func:`scenegen.io.npz.read_npz`)
    and was computed for ``key`` (the image's content and the settings), else None: a truncated,
    damaged or stale entry is recomputed, never used."""
    z = read_npz(path, ("key", *_ARRAYS))
    if z is None or str(z["key"]) != key:
        return None
    return _checked(z)
