"""``uavbench score DIR --points F.las|F.laz|F.ply``: a pipeline's point cloud against the truth.

As ETH3D (Schöps et al. 2017) and Tanks and Temples (Knapitsch et al. 2017) define them, at each
tolerance τ:

- **accuracy** (precision): the share of the pipeline's points within τ of the true surface;
- **completeness** (recall): the share of the truth cloud's points within τ of a pipeline point;
- **F-score**: their harmonic mean.

A pipeline point's distance to the true surface is the smaller of two: its distance to the nearest
point of the truth cloud (``cloud.las``: the surface every ``cloud_spacing_m`` and the walls), and
its distance to the DSM's tangent plane at the nearest cell (the cell's height and the gentler of
the two one-sided slopes along each axis, so a roof's edge does not tilt the plane into a wall).
The second makes the accuracy exact on the top surface at tolerances finer than the truth cloud's
spacing. Points outside the block (no truth DSM under them) are not scored and are counted.
Split by class: accuracy by the class of the nearest truth point, completeness by the truth
point's own class. Tolerances: :data:`TOLERANCES_M` and :data:`TOLERANCES_GSD` times the images' GSD.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from scenegen.errors import DatasetError
from scenegen.products import classes as cls_mod
from scenegen.products.las import read_points
from scenegen.products.truth import CLOUD, NODATA, Products

TOLERANCES_M = (0.02, 0.05, 0.10, 0.20)
TOLERANCES_GSD = (1.0, 2.0, 5.0)


@dataclass(frozen=True)
class AtTolerance:
    tolerance_m: float
    label: str  # "5 cm" or "2 GSD"
    accuracy: float
    completeness: float
    f_score: float
    by_class: dict  # class name -> (accuracy or None, completeness or None)


@dataclass(frozen=True)
class PointScore:
    input: str
    points: int
    points_scored: int  # inside the block
    truth_points: int
    median_distance_m: float  # of the scored points to the true surface
    tolerances: tuple[AtTolerance, ...]

    def at(self, label: str) -> AtTolerance:
        return next(t for t in self.tolerances if t.label == label)

    def to_dict(self) -> dict:
        return {"input": self.input, "points": self.points, "points_scored": self.points_scored,
                "truth_points": self.truth_points, "median_distance_m": self.median_distance_m,
                "tolerances": [t.__dict__ for t in self.tolerances]}  # fmt: skip


def _f(a: float, c: float) -> float:
    return 0.0 if a + c == 0 else 2 * a * c / (a + c)


def surface_distance(grid, dsm_path, xyz: np.ndarray) -> np.ndarray:
    """Each point's distance to the DSM's tangent plane at its nearest cell (module docstring);
    NaN outside the block. Window by window: memory holds one window of the DSM."""
    import rasterio
    from rasterio.windows import Window

    out = np.full(len(xyz), np.nan)
    row, col = grid.cell_of(xyz[:, 0], xyz[:, 1])
    inside = (row >= 0) & (row < grid.height) & (col >= 0) & (col < grid.width)
    W = 2048
    key = np.where(inside, (row // W) * (grid.width // W + 1) + col // W, -1)
    order = np.argsort(key, kind="stable")
    ks = key[order]
    starts = np.flatnonzero(np.r_[True, ks[1:] != ks[:-1]])
    ends = np.r_[starts[1:], len(ks)]
    g = grid.gsd_m
    with rasterio.open(dsm_path) as src:
        for s, e in zip(starts, ends):
            if ks[s] < 0:
                continue
            sel = order[s:e]
            r, c = row[sel], col[sel]
            r0, c0 = max(int(r.min()) - 1, 0), max(int(c.min()) - 1, 0)
            r1, c1 = min(int(r.max()) + 2, grid.height), min(int(c.max()) + 2, grid.width)
            h = src.read(1, window=Window(c0, r0, c1 - c0, r1 - r0)).astype(np.float64)
            h[h == NODATA] = np.nan
            hp = np.pad(h, 1, constant_values=np.nan)
            rr, cc = r - r0 + 1, c - c0 + 1
            z0 = hp[rr, cc]

            def gentler(a, b):
                a, b = np.where(np.isfinite(a), a, np.inf), np.where(np.isfinite(b), b, np.inf)
                m = np.where(np.abs(a) <= np.abs(b), a, b)
                return np.where(np.isfinite(m), m, 0.0)

            gx = gentler(hp[rr, cc + 1] - z0, z0 - hp[rr, cc - 1]) / g
            gy = gentler(hp[rr - 1, cc] - z0, z0 - hp[rr + 1, cc]) / g  # north is row - 1
            ec = grid.west_m + (c + 0.5) * g
            nc = grid.north_m - (r + 0.5) * g
            p = xyz[sel]
            plane = z0 + gx * (p[:, 0] - ec) + gy * (p[:, 1] - nc)
            out[sel] = np.abs(p[:, 2] - plane) / np.sqrt(1 + gx * gx + gy * gy)
    return out


def score_points(pr: Products, path, crs: str | None = None) -> PointScore:
    g = pr.grid
    xyz, _ = read_points(path, g.epsg, crs)
    truth, tcls = read_points(pr.path(CLOUD), g.epsg)
    d_surf = surface_distance(g, pr.path("dsm.tif"), xyz)
    scored = np.isfinite(d_surf)
    if not scored.any():
        raise DatasetError(f"{path}: none of its {len(xyz)} points lies over the block (wrong CRS or datum?)")
    p = xyz[scored]
    t_tree = cKDTree(truth)
    d_nn, i_nn = t_tree.query(p, k=1, workers=-1)
    d = np.minimum(d_surf[scored], d_nn)
    p_cls = tcls[i_nn]
    d_comp, _ = cKDTree(p).query(truth, k=1, workers=-1)
    tols = [(t, f"{t * 100:g} cm") for t in TOLERANCES_M] + [(k * pr.image_gsd_m, f"{k:g} GSD") for k in TOLERANCES_GSD]
    out = []
    codes = [c for c in sorted(cls_mod.NAMES) if (tcls == c).any()]
    for t, label in tols:
        acc = float(np.mean(d <= t))
        comp = float(np.mean(d_comp <= t))
        by = {}
        for c in codes:
            a = p_cls == c
            b = tcls == c
            by[cls_mod.NAMES[c]] = (float(np.mean(d[a] <= t)) if a.any() else None,
                                    float(np.mean(d_comp[b] <= t)) if b.any() else None)  # fmt: skip
        out.append(AtTolerance(float(t), label, acc, comp, _f(acc, comp), by))
    return PointScore(str(path), len(xyz), int(scored.sum()), len(truth), float(np.median(d)), tuple(out))
