"""Vertical-error statistics accumulated window by window in bounded memory.

The mean and RMSE come from exact sums (float64). The median, NMAD and the linear errors LE90 and
LE95 come from a histogram of the signed errors in :data:`BIN_M` bins over ±:data:`RANGE_M`
(errors beyond it fall in the end bins and are counted in ``clipped``), so they are exact to
half a bin (0.05 mm) whatever the number of cells: a 1 km² DSM at 5 cm is 4 x 10^8 cells.

- NMAD = 1.4826 median(|e - median(e)|) (Höhle & Höhle 2009, the robust accuracy measure for DEMs);
- LE90, LE95: the 90 % and 95 % quantiles of |e| (the linear error at 90 %, 95 % confidence);
- after removing the best-fit vertical offset: the offset is the mean (the least-squares fit of a
  constant), and the same statistics are taken of ``e - mean`` (the RMSE is then the standard
  deviation; NMAD does not change).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

BIN_M = 1.0e-4
RANGE_M = 50.0
NBINS = int(round(2 * RANGE_M / BIN_M))
NMAD_K = 1.4826


@dataclass(frozen=True)
class VerticalStats:
    n: int
    mean_m: float
    rmse_m: float
    std_m: float
    median_m: float
    nmad_m: float
    le90_m: float
    le95_m: float
    le90_offset_removed_m: float  # of e - mean
    le95_offset_removed_m: float
    clipped: int  # errors beyond ±RANGE_M

    def to_dict(self) -> dict:
        return asdict(self)


class GroupedHistograms:
    """:class:`ErrorHistogram` of ``n`` groups at once: one ``bincount`` per window for all."""

    def __init__(self, n: int):
        self.n = n
        self.counts = np.zeros(n * NBINS, np.int64)
        self.count = np.zeros(n, np.int64)
        self.s1 = np.zeros(n)
        self.s2 = np.zeros(n)
        self.clipped = np.zeros(n, np.int64)

    def add(self, groups: np.ndarray, e: np.ndarray) -> None:
        """Errors ``e`` (m) of cells in ``groups`` (int, 0..n-1)."""
        if not len(e):
            return
        g = groups.astype(np.int64)
        i = np.floor((e + RANGE_M) / BIN_M).astype(np.int64)
        out = (i < 0) | (i >= NBINS)
        np.clip(i, 0, NBINS - 1, out=i)
        self.counts += np.bincount(g * NBINS + i, minlength=self.n * NBINS)
        self.count += np.bincount(g, minlength=self.n)
        self.s1 += np.bincount(g, weights=e, minlength=self.n)
        self.s2 += np.bincount(g, weights=e * e, minlength=self.n)
        if out.any():
            self.clipped += np.bincount(g[out], minlength=self.n)

    def group(self, k: int) -> ErrorHistogram:
        h = ErrorHistogram()
        h.counts = self.counts[k * NBINS : (k + 1) * NBINS]
        h.n, h.s1, h.s2, h.clipped = int(self.count[k]), float(self.s1[k]), float(self.s2[k]), int(self.clipped[k])
        return h

    def merged(self) -> ErrorHistogram:
        h = ErrorHistogram()
        h.counts = self.counts.reshape(self.n, NBINS).sum(axis=0)
        h.n, h.s1, h.s2, h.clipped = int(self.count.sum()), float(self.s1.sum()), float(self.s2.sum()), int(
            self.clipped.sum())  # fmt: skip
        return h


class ErrorHistogram:
    def __init__(self):
        self.counts = np.zeros(NBINS, np.int64)
        self.n = 0
        self.s1 = 0.0
        self.s2 = 0.0
        self.clipped = 0

    @staticmethod
    def _quantile(values: np.ndarray, counts: np.ndarray, q: float) -> float:
        order = np.argsort(values, kind="stable")
        c = np.cumsum(counts[order])
        k = int(np.searchsorted(c, q * c[-1], side="left"))
        return float(values[order][min(k, len(c) - 1)])

    def stats(self) -> VerticalStats | None:
        if self.n == 0:
            return None
        nz = np.flatnonzero(self.counts)
        centres = -RANGE_M + (nz + 0.5) * BIN_M
        cnt = self.counts[nz]
        mean = self.s1 / self.n
        rmse = float(np.sqrt(self.s2 / self.n))
        std = float(np.sqrt(max(self.s2 / self.n - mean * mean, 0.0)))
        med = self._quantile(centres, cnt, 0.5)
        nmad = NMAD_K * self._quantile(np.abs(centres - med), cnt, 0.5)
        a = np.abs(centres)
        b = np.abs(centres - mean)
        return VerticalStats(self.n, float(mean), rmse, std, med, float(nmad), self._quantile(a, cnt, 0.9),
                             self._quantile(a, cnt, 0.95), self._quantile(b, cnt, 0.9), self._quantile(b, cnt, 0.95),
                             self.clipped)  # fmt: skip
