"""Why a tie point is a true outlier: a moving thing, water, a repetitive texture, or other.

The truth knows, for every observation, where its track's true ground point appears in that
image (``tiepoints_truth.csv``: measured minus true, ``outlier`` above 3 px). An outlier's cause:

====  ===========  ==========================================================================
code  name         the observation ...
====  ===========  ==========================================================================
0     (inlier)     is not an outlier
1     moving       lies on something that moved between exposures (the mask: a car, a
                   car's shadow, a crown swaying in the wind; ``scenegen.world.masks``)
2     water        lies on water with waves and sun glint (the mask's water)
3     repetitive   lies where the image looks like the place it should be, elsewhere: the
                   25 x 25 px grey patches around the observed and the true position do not
                   overlap and correlate at ``REPETITIVE_NCC`` or more (crop rows, slab
                   joints, dashed lines, roof tiles)
4     other        none of these (a feature on a silhouette against shifted background, a
                   chance descriptor match, a true position outside the image)
====  ===========  ==========================================================================

The first that applies wins, in that order. The patch is about what a SIFT descriptor spans at
its finest scales (4 x 4 cells of 3 sigma each, sigma 1.6-2 px); the threshold 0.8 is one that
two random, non-overlapping places of a meadow texture reach fewer than 1 in 1,000 times
(tests/test_causes.py), while two periods of a crop row or two joints of a slab grid reach it
by construction.
"""

from __future__ import annotations

import numpy as np

INLIER, MOVING, WATER, REPETITIVE, OTHER = range(5)
NAMES = ("inlier", "moving", "water", "repetitive", "other")
REPETITIVE_NCC = 0.8
HALF_PX = 12  # the patch is 2 * HALF_PX + 1 pixels square


def ncc(gray: np.ndarray, a_uv: np.ndarray, b_uv: np.ndarray, half: int = HALF_PX) -> np.ndarray:
    """Normalised cross-correlation of the grey patches around pixel positions ``a_uv`` and
    ``b_uv`` (n, 2) of one image (nearest pixel centres); NaN where the patches overlap, one
    leaves the image or is flat."""
    h, w = gray.shape
    out = np.full(len(a_uv), np.nan)
    g = gray.astype(np.float32)
    for i, (a, b) in enumerate(zip(np.rint(a_uv).astype(int), np.rint(np.nan_to_num(b_uv, nan=-1e9)).astype(int),
                                   strict=True)):  # fmt: skip
        if np.max(np.abs(a - b)) <= 2 * half:  # overlapping patches correlate by sharing pixels
            continue
        if min(a[0], a[1], b[0], b[1]) < half or max(a[0], b[0]) >= w - half or max(a[1], b[1]) >= h - half:
            continue
        pa = g[a[1] - half : a[1] + half + 1, a[0] - half : a[0] + half + 1]
        pb = g[b[1] - half : b[1] + half + 1, b[0] - half : b[0] + half + 1]
        pa, pb = pa - pa.mean(), pb - pb.mean()
        den = float(np.sqrt((pa * pa).sum() * (pb * pb).sum()))
        if den > 0:
            out[i] = float((pa * pb).sum()) / den
    return out


def classify(gray_of, img_idx, uv, proj, bad, mask_cause, moving_codes, water_code, map_fn=map) -> np.ndarray:
    """The outlier cause (module docstring) of every observation: ``img_idx`` (n,) image of each,
    ``uv`` (n, 2) measured pixel, ``proj`` (n, 2) the true point's projection there (NaN when it
    has none), ``bad`` (n,) outlier flags, ``mask_cause`` (n,) mask code under it (-1: no masks).
    ``gray_of(k)`` reads image k in grey (the pipeline's reader: an unreadable image is its error);
    called for the images that hold outliers the masks do not explain, one task per image through
    ``map_fn`` (an executor's ``map`` spreads them over processes: ``gray_of`` must then pickle)."""
    out = np.where(bad, OTHER, INLIER)
    out[bad & np.isin(mask_cause, [c for c in moving_codes if c != water_code])] = MOVING
    out[bad & (mask_cause == water_code) & np.isin(water_code, moving_codes)] = WATER
    left = np.flatnonzero(out == OTHER)
    sels = [left[img_idx[left] == k] for k in np.unique(img_idx[left])]
    tasks = [(gray_of, int(img_idx[sel[0]]), uv[sel], proj[sel]) for sel in sels]
    for sel, r in zip(sels, map_fn(_ncc_task, tasks), strict=True):
        out[sel[r >= REPETITIVE_NCC]] = REPETITIVE
    return out


def _ncc_task(args) -> np.ndarray:
    gray_of, k, a_uv, b_uv = args
    return ncc(gray_of(k), a_uv, b_uv)


def counts(cause: np.ndarray) -> dict[str, int]:
    """Outliers per cause name."""
    return {name: int(np.sum(cause == code)) for code, name in enumerate(NAMES) if code != INLIER}
