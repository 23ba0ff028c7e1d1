"""Time and peak memory of scoring a 1 km² DSM at 5 cm (the issue's target: <= 60 s, <= 4 GB on
2 cores): ``python -m benchmarks.perf.score_dsm [--side-m 1000] [--out /tmp/score-dsm]``.

Builds a synthetic truth (no rendering: a sloping plane with box buildings, 20,000 x 20,000 cells
of 5 cm, its class and land-cover rasters, as :mod:`scenegen.products.truth` writes them) and a
pipeline DSM of the same ground at 10 cm in the neighbouring UTM zone with noise and holes; then
times :func:`benchmarks.products.dsm.score_dsm` on it alone (the truth's writing is set-up) and
reads the peak resident memory of the process tree while it runs (:mod:`benchmarks.resources`).
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

import numpy as np

from benchmarks.products.dsm import score_dsm
from benchmarks.resources import PeakMemory
from scenegen.products import classes
from scenegen.products.geotiff import CogWriter
from scenegen.products.grid import ProductGrid
from scenegen.products.truth import NODATA, Products

EPSG, W0, N0 = 32652, 330000.0, 4161000.0


def _surface(e, n):
    z = 50.0 + 0.02 * (e - W0) - 0.01 * (n - N0)
    lot = (np.floor((e - W0) / 24.0) + np.floor((n - N0) / 24.0)) % 3 == 0
    box = lot & ((e - W0) % 24 < 12) & ((n - N0) % 24 < 12)
    return z + 6.0 * box, box


def make_truth(folder: Path, side_m: float) -> Products:
    gsd = 0.05
    n = int(round(side_m / gsd))
    g = ProductGrid(EPSG, W0, N0, gsd, n, n)
    w = {k: CogWriter(folder / f"{k}.tif", g, dt, 1, nd, {}) for k, dt, nd in
         (("dsm", "float32", NODATA), ("classes", "uint8", 0), ("land_cover", "uint8", 255))}  # fmt: skip
    for r0, c0, rows, cols in g.windows():
        e, nn = g.centres(r0, c0, rows, cols)
        E, N = np.meshgrid(e, nn)
        z, box = _surface(E, N)
        w["dsm"].write(r0, c0, z.astype(np.float32))
        w["classes"].write(r0, c0, np.where(box, classes.BUILDING, classes.GROUND).astype(np.uint8))
        w["land_cover"].write(r0, c0, np.full(z.shape, 2, np.uint8))
    for x in w.values():
        x.close()
    return Products(folder, g, f"EPSG:{EPSG}", "synthetic", 0.0, 0.1, 0.05, n * n, 0)


def make_pipeline(path: Path, side_m: float, rng: np.random.Generator) -> None:
    import rasterio
    from rasterio.transform import from_origin
    from rasterio.warp import transform as warp_xy
    from rasterio.windows import Window

    x, y = warp_xy(f"EPSG:{EPSG}", f"EPSG:{EPSG + 1}", [W0, W0 + side_m, W0, W0 + side_m], [N0, N0, N0 - side_m,
                                                                                          N0 - side_m])  # fmt: skip
    cell = 0.10
    x0, y1 = min(x), max(y)
    cols, rows = int((max(x) - x0) / cell) + 1, int((y1 - min(y)) / cell) + 1
    prof = dict(driver="GTiff", width=cols, height=rows, count=1, dtype="float32", crs=f"EPSG:{EPSG + 1}",
                transform=from_origin(x0, y1, cell, cell), nodata=NODATA, tiled=True, compress="deflate")  # fmt: skip
    with rasterio.open(path, "w", **prof) as dst:
        for r0 in range(0, rows, 1024):
            h = min(1024, rows - r0)
            X, Y = np.meshgrid(x0 + (np.arange(cols) + 0.5) * cell, y1 - (r0 + np.arange(h) + 0.5) * cell)
            e, n = warp_xy(f"EPSG:{EPSG + 1}", f"EPSG:{EPSG}", X.ravel(), Y.ravel())
            z, _ = _surface(np.asarray(e).reshape(X.shape), np.asarray(n).reshape(X.shape))
            z = z + 0.05 + rng.normal(0, 0.03, z.shape)
            z[rng.random(z.shape) < 0.05] = NODATA
            dst.write(z.astype(np.float32)[None], window=Window(0, r0, cols, h))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--side-m", type=float, default=1000.0)
    ap.add_argument("--out", default="/tmp/uavbench-score-dsm")
    a = ap.parse_args(argv)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(20261225)
    t = time.monotonic()
    pr = make_truth(out / "truth", a.side_m)
    make_pipeline(out / "pipeline.tif", a.side_m, rng)
    setup = time.monotonic() - t
    load = os.getloadavg()
    with PeakMemory() as mem:
        t = time.monotonic()
        s = score_dsm(pr, out / "pipeline.tif")
        wall = time.monotonic() - t
    e = s.overall.errors
    print(f"score_dsm: {pr.grid.width} x {pr.grid.height} cells ({pr.grid.width * pr.grid.height / 1e6:.0f} M) of "
          f"{pr.grid.gsd_m:g} m; pipeline at 0.10 m in EPSG:{EPSG + 1}")  # fmt: skip
    print(f"  wall {wall:.1f} s, peak RSS {mem.peak_mb:.0f} MB (set-up {setup:.0f} s); load before "
          f"{load[0]:.2f} {load[1]:.2f} {load[2]:.2f}; cores {os.cpu_count()}")  # fmt: skip
    print(f"  completeness {100 * s.overall.completeness:.2f} %, mean {e.mean_m:+.4f} m, NMAD {e.nmad_m:.4f} m, "
          f"RMSE {e.rmse_m:.4f} m")  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
