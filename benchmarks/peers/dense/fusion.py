"""The pairs' points fused into the baseline's products.

- **per pair**: its points (frame w) converted to the dataset's projected CRS and datum, binned
  into the output grid's cells, each cell the median of its points' heights;
- **DSM**: each cell the median of the pairs' cell heights (lower median), where at least
  :data:`MIN_PAIRS` pairs give one; no hole filling, so the holes count against completeness;
- **orthophoto**: each DSM cell's point projected into the image whose centre is nearest in plan
  (the most nadir view of it) with the AT's orientation, its colour taken bilinearly;
- **cloud**: the DSM's cells with the orthophoto's colour (class 1, unclassified).
"""

from __future__ import annotations

import numpy as np

MIN_PAIRS = 2


def _groups(cells: np.ndarray, z: np.ndarray):
    """``cells`` and ``z`` sorted by cell then height, each cell's first index and count."""
    order = np.lexsort((z, cells))
    c, zz = cells[order], z[order]
    starts = np.flatnonzero(np.r_[True, c[1:] != c[:-1]])
    return c, zz, starts, np.diff(np.r_[starts, len(c)])


def cell_medians(cells: np.ndarray, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The distinct ``cells`` (int64 keys) and the (lower) median of ``z`` in each."""
    return fuse(cells, z, min_pairs=1)


def fuse(cells: np.ndarray, z: np.ndarray, min_pairs: int = MIN_PAIRS) -> tuple[np.ndarray, np.ndarray]:
    """Cells seen by at least ``min_pairs`` pairs and their (lower) median height (``cells`` repeats
    once per pair that gives the cell)."""
    if not len(cells):
        return cells, z
    c, zz, starts, counts = _groups(cells, z)
    keep = counts >= min_pairs
    return c[starts][keep], zz[starts + (counts - 1) // 2][keep]
