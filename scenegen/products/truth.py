"""``uavbench truth DIR``: the truth products of a rendered dataset, in ``DIR/truth/products/``.

=====================  ========================================================================
file                   content
=====================  ========================================================================
``dsm.tif``            float32 m, nodata -9999: the first surface of the static world
``dtm.tif``            float32 m, nodata -9999: bare earth
``ortho.tif``          RGBA uint8 (alpha 0 outside the block): the true orthophoto
``classes.tif``        uint8 ASPRS codes (:mod:`.classes`), 0 outside the block
``land_cover.tif``     uint8 terrain parcel classes, 255 outside the block
``cloud.las``          LAS 1.4 (format 7): the DSM's cells every ``cloud_spacing_m`` and the
                       buildings' walls sampled at the same spacing, with RGB and ASPRS class
``products.json``      the grid, CRS, datum, spacing, each file's bytes and sha256, the dataset's
                       content key they were made from, sizes and times (written last)
=====================  ========================================================================

Every raster is a cloud-optimised GeoTIFF on one grid (:mod:`.grid`) in the dataset's projected
CRS; heights are ellipsoidal minus ``[anchor] geoid_undulation_m`` (the images' EXIF datum).
The block is every cell whose surface point some image sees (:mod:`.tiles`).

Windows of 2048 cells run as tasks on a process pool, each worker with its own orthographic
renderer; the parent writes them in order, so memory holds a few windows whatever the block's
size, and the files' bytes do not depend on the number of workers. The tile textures are made
once and shared (:mod:`scenegen.run.tile_cache`, in ``truth/products/.cache``, removed at the
end). A run that is killed leaves no product under its own name and no ``products.json``; the
next run starts again. Products made from the same dataset with the same settings are kept.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import DatasetError
from ..io import dataset as ds
from ..io.records import NUM, read_json
from ..run import parallel
from ..run.progress import Progress
from . import classes as cls_mod
from .geotiff import CogWriter
from .grid import GRID_SCHEMA, ProductGrid, grid_from_dict, projected_from_w, w_from_projected
from .las import LasWriter

FOLDER = "truth/products"
RECORD = "products.json"
FORMAT, VERSION = "uavbench-truth-products", 1
NODATA = -9999.0
RASTERS = ("dsm.tif", "dtm.tif", "ortho.tif", "classes.tif", "land_cover.tif")
CLOUD = "cloud.las"
RECORD_SCHEMA = {
    "format": str, "version": int, "dataset": str, "gsd_m": NUM, "cloud_spacing_m": NUM, "grid": GRID_SCHEMA,
    "crs": str, "heights": str, "undulation_m": NUM, "cells_covered": int, "points": int,
    "files": {"*": {"bytes": int, "sha256": str}}, "image_gsd_m": NUM,
}  # fmt: skip


@dataclass(frozen=True)
class Products:
    """A dataset's truth products as ``products.json`` records them (verified on reading)."""

    folder: Path
    grid: ProductGrid
    crs_name: str
    heights: str
    undulation_m: float
    cloud_spacing_m: float
    image_gsd_m: float
    cells_covered: int
    points: int

    def path(self, name: str) -> Path:
        return self.folder / name


class Context:
    """What a worker needs to make windows: the scene (with the shared tile cache), the cameras,
    the grid and the CRS; the orthographic renderers, one per window size, made on first use."""

    def __init__(self, root: Path, grid: ProductGrid | None = None, cache_dir: Path | None = None):
        from ..plan import make_plan
        from ..run.tile_cache import TileCache, world_key
        from ..scenario import of_dataset
        from ..survey.projection import map_crs
        from ..world import canopy
        from .tiles import views

        d = ds.Dataset(root, verify=False)
        s = of_dataset(d)
        plan = make_plan(s)
        self.plan = plan
        self.scene = plan.scene()
        if cache_dir is not None:
            key = world_key(self.scene.spec, self.scene.lighting, self.scene.exclusions, self.scene.clumps)
            self.scene.tile_cache = TileCache(cache_dir, key)
        self.anchor = plan.anchor
        self.crs = map_crs(s.anchor.lat_deg, s.anchor.lon_deg, s.anchor.epsg)
        self.undulation_m = float(s.anchor.geoid_undulation_m)
        self.canopy = None
        if s.canopy.enabled:
            self.canopy = canopy.CanopyField(self.scene.spec, self.scene.exclusions, self.scene.tile_cache)
        lo, hi = self.scene.z_range
        self.views = views(plan.camera, plan.C_wc, plan.pos_w, lo, hi)
        self.grid = grid
        self._renderers: dict = {}

    def renderer(self, rows: int, cols: int):
        from ..render import OrthoRenderer

        if (rows, cols) not in self._renderers:
            self._renderers[(rows, cols)] = OrthoRenderer(self.scene, cols, rows)
        return self._renderers[(rows, cols)]

    def image_gsd_m(self) -> float:
        """The images' nominal GSD: the camera's pixel at the flight's height above the datum."""
        alt = float(np.median(self.plan.pos_w[:, 2]))
        return float(self.plan.camera.gsd_m(alt))


_CTX: dict = {}


def _context(root: str, grid: dict, cache_dir: str) -> Context:
    key = (root, tuple(sorted(grid.items())), cache_dir)
    if key not in _CTX:
        _CTX.clear()
        _CTX[key] = Context(Path(root), grid_from_dict(grid), Path(cache_dir))
    return _CTX[key]


def _window_task(root: str, grid: dict, cache_dir: str, window: tuple[int, int, int, int]):
    """A pool task: the products of one window (:func:`scenegen.products.tiles.window_products`)."""
    os.environ.setdefault("PYOPENGL_PLATFORM", "osmesa")
    from .tiles import window_products

    return window_products(_context(root, grid, cache_dir), *window)


def read_products(root) -> Products:
    """The truth products of dataset ``root``, refused in one line when missing, made from another
    state of the dataset (stale) or changed since (a file's size or sha256)."""
    root = Path(root)
    folder = root / FOLDER
    rec_path = folder / RECORD
    if not rec_path.is_file():
        raise DatasetError(f"{root}: no truth products ({FOLDER}/{RECORD}); make them with 'uavbench truth {root}'")
    r = read_json(rec_path, RECORD_SCHEMA)
    if r["format"] != FORMAT or r["version"] != VERSION:
        raise DatasetError(f"{rec_path}: format {r['format']!r} v{r['version']}, expected {FORMAT!r} v{VERSION}")
    d = ds.Dataset(root)
    if r["dataset"] != d.content_key:
        raise DatasetError(f"{rec_path}: made from another state of the dataset (stale): run 'uavbench truth {root}'")
    for name in (*RASTERS, CLOUD):
        if name not in r["files"]:
            raise DatasetError(f"{rec_path}: files: no {name!r}")
    for name, e in r["files"].items():
        p = ds.safe_path(folder, name)
        if not p.is_file():
            raise DatasetError(f"{rec_path}: {name} is listed but missing")
        if p.stat().st_size != e["bytes"] or ds.sha256_file(p) != e["sha256"]:
            raise DatasetError(f"{p}: changed since it was made (size or sha256): run 'uavbench truth {root}'")
    return Products(folder, grid_from_dict(r["grid"]), r["crs"], r["heights"], float(r["undulation_m"]),
                    float(r["cloud_spacing_m"]), float(r["image_gsd_m"]), r["cells_covered"],
                    r["points"])  # fmt: skip


@dataclass(frozen=True)
class TruthResult:
    folder: Path
    made: bool  # False: the products were up to date
    seconds: float
    grid: ProductGrid
    cells_covered: int
    points: int
    bytes: dict  # file name -> bytes


def _up_to_date(root: Path, gsd_m: float, spacing_m: float) -> Products | None:
    """The products of ``root`` when they are whole, of the dataset as it is and of these settings."""
    if not (root / FOLDER / RECORD).is_file():
        return None
    try:
        p = read_products(root)
    except DatasetError:
        return None
    return p if p.grid.gsd_m == gsd_m and p.cloud_spacing_m == spacing_m else None


def write_truth(root, gsd_m: float = 0.05, cloud_spacing_m: float | None = None, workers: int | None = None,
                progress_stream=None, executor=None) -> TruthResult:  # fmt: skip
    """Make (or keep, when up to date) the truth products of dataset ``root`` (module docstring);
    ``cloud_spacing_m`` defaults to twice the grid's cell."""
    from .tiles import grid_over_views

    t0 = time.monotonic()
    root = Path(root)
    if not (np.isfinite(gsd_m) and 0.005 <= gsd_m <= 10.0):
        raise ValueError(f"--gsd: expected 0.005 to 10 m, got {gsd_m:g}")
    spacing = float(cloud_spacing_m if cloud_spacing_m is not None else 2.0 * gsd_m)
    k = int(round(spacing / gsd_m))
    if k < 1 or abs(k * gsd_m - spacing) > 1e-9 * spacing:
        raise ValueError(f"--cloud-spacing: expected a whole multiple of --gsd {gsd_m:g} m, got {spacing:g} m")
    d = ds.Dataset(root)  # verified: the products are made from the dataset as it is
    folder = root / FOLDER
    p = _up_to_date(root, gsd_m, spacing)
    if p is not None:
        sizes = {n: p.path(n).stat().st_size for n in (*RASTERS, CLOUD)}
        return TruthResult(folder, False, time.monotonic() - t0, p.grid, p.cells_covered, p.points, sizes)
    folder.mkdir(parents=True, exist_ok=True)
    ds.remove_stale_temporaries(folder)
    if (folder / RECORD).exists():
        (folder / RECORD).unlink()  # the products are made again: never a record of half of them
    cache_dir = folder / ".cache"
    ctx = Context(root, None, cache_dir)
    grid = grid_over_views(ctx.crs, ctx.anchor, ctx.views, gsd_m, 0.0)
    ctx.grid = grid
    image_gsd = ctx.image_gsd_m()
    und = ctx.undulation_m
    heights = f"ellipsoidal (WGS-84) minus geoid undulation {und:g} m (the images' EXIF datum)"
    tags = {"PRODUCER": "uavbench truth", "HEIGHTS": heights, "DATASET": d.content_key}
    wr = {
        "dsm.tif": CogWriter(folder / "dsm.tif", grid, "float32", 1, NODATA, {**tags, "PRODUCT": "DSM"},
                             descriptions=("height (m)",)),
        "dtm.tif": CogWriter(folder / "dtm.tif", grid, "float32", 1, NODATA, {**tags, "PRODUCT": "DTM"},
                             descriptions=("height (m)",)),
        "ortho.tif": CogWriter(folder / "ortho.tif", grid, "uint8", 4, None, {**tags, "PRODUCT": "true orthophoto"},
                               alpha=True),
        "classes.tif": CogWriter(folder / "classes.tif", grid, "uint8", 1, cls_mod.NEVER_CLASSIFIED,
                                 {**tags, "PRODUCT": "ASPRS classes"}, resampling="NEAREST"),
        "land_cover.tif": CogWriter(folder / "land_cover.tif", grid, "uint8", 1, cls_mod.LAND_COVER_NODATA,
                                    {**tags, "PRODUCT": "land cover (water crop meadow soil forest urban = 0..5)"},
                                    resampling="NEAREST"),
    }  # fmt: skip
    w, s, _, _ = grid.bounds
    las = LasWriter(folder / CLOUD, grid.epsg, (w, s, 0.0), "uavbench truth")
    windows = list(grid.windows())
    covered = points = 0
    ok = False
    try:
        prog = Progress("truth windows", len(windows), progress_stream)
        with contextlib.ExitStack() as stack:
            ex = executor or stack.enter_context(parallel.pool(max(1, min(workers or parallel.cores(), len(windows)))))
            gd, cd = grid.to_dict(), str(cache_dir.resolve())
            futs = [ex.submit(_window_task, str(root.resolve()), gd, cd, win) for win in windows]
            for fut in futs:  # in order: the files' bytes do not depend on who finished first
                wp = fut.result()
                _write_window(wr, las, grid, wp, k)
                covered += int(wp.covered.sum())
                prog.update()
        for f in wr.values():
            f.close()
        _walls(ctx, las, grid, folder / "dsm.tif", spacing)
        points = las.count
        las.close()
        ok = True
    finally:
        if not ok:
            for f in wr.values():
                with contextlib.suppress(Exception):
                    f.abort()
            las.abort()
        shutil.rmtree(cache_dir, ignore_errors=True)
    files = {}
    for name in (*RASTERS, CLOUD):
        p = folder / name
        files[name] = {"bytes": p.stat().st_size, "sha256": ds.sha256_file(p)}
    rec = {"format": FORMAT, "version": VERSION, "dataset": d.content_key, "gsd_m": gsd_m, "cloud_spacing_m": spacing,
           "grid": grid.to_dict(), "crs": f"EPSG:{grid.epsg} ({ctx.crs.name})", "heights": heights,
           "undulation_m": und, "cells_covered": covered, "points": points, "image_gsd_m": image_gsd,
           "files": files}  # fmt: skip
    ds.atomic_write_text(folder / RECORD, ds.json_text(rec))
    return TruthResult(folder, True, time.monotonic() - t0, grid, covered, points,
                       {n: e["bytes"] for n, e in files.items()})  # fmt: skip


def _write_window(wr: dict, las: LasWriter, grid: ProductGrid, wp, k: int) -> None:
    r0, c0 = wp.row0, wp.col0
    wr["dsm.tif"].write(r0, c0, np.where(wp.covered, wp.dsm, NODATA).astype(np.float32))
    wr["dtm.tif"].write(r0, c0, np.where(wp.covered, wp.dtm, NODATA).astype(np.float32))
    alpha = np.where(wp.covered, 255, 0).astype(np.uint8)
    wr["ortho.tif"].write(r0, c0, np.concatenate([np.moveaxis(wp.rgb, 2, 0), alpha[None]]))
    wr["classes.tif"].write(r0, c0, wp.classes)
    wr["land_cover.tif"].write(r0, c0, wp.land_cover)
    rows, cols = wp.dsm.shape
    rr = np.arange(rows)[(r0 + np.arange(rows)) % k == 0]
    cc = np.arange(cols)[(c0 + np.arange(cols)) % k == 0]
    R, C = np.meshgrid(rr, cc, indexing="ij")
    sel = wp.covered[R, C]
    R, C = R[sel], C[sel]
    e, n = grid.centres(r0, c0, rows, cols)
    xyz = np.column_stack([e[C], n[R], wp.dsm[R, C].astype(np.float64)])
    las.write(xyz, wp.rgb[R, C], wp.classes[R, C])


def wall_points_w(spec, exclusions, tiles, spacing_m: float) -> np.ndarray:
    """Points ``(n, 3)`` of w on the buildings' vertical faces (walls and gable ends) of scene
    ``tiles``, about ``spacing_m`` apart, above the terrain."""
    from ..world import objects, relief

    out = []
    for i, j in tiles:
        for part in objects.buildings(spec, i, j, exclusions):
            tri = part.vertices.reshape(-1, 3, 3)
            n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
            area2 = np.linalg.norm(n, axis=1)
            vert = np.abs(n[:, 2]) < 0.1 * area2
            for t in tri[vert]:
                a, b = t[1] - t[0], t[2] - t[0]
                na = max(1, int(np.ceil(np.linalg.norm(a) / spacing_m)))
                nb = max(1, int(np.ceil(np.linalg.norm(b) / spacing_m)))
                u, v = np.meshgrid((np.arange(na) + 0.5) / na, (np.arange(nb) + 0.5) / nb, indexing="ij")
                inside = u + v <= 1.0
                p = t[0] + u[inside][:, None] * a + v[inside][:, None] * b
                out.append(p)
    if not out:
        return np.zeros((0, 3))
    p = np.concatenate(out)
    return p[p[:, 2] > relief.surface_height(spec, p[:, 0], p[:, 1]) + 0.01]


def _walls(ctx: Context, las: LasWriter, grid: ProductGrid, dsm_path: Path, spacing: float) -> int:
    """The walls' points (class building) in covered cells, written to the cloud; their number."""
    import rasterio
    from rasterio.windows import Window

    from .tiles import scene_tiles

    spec = ctx.scene.spec
    wb, sb, eb, nb = grid.bounds
    corners = w_from_projected(ctx.anchor, ctx.crs, np.array([wb, eb, wb, eb]), np.array([sb, sb, nb, nb]),
                               np.full(4, ctx.anchor.h))  # fmt: skip
    tiles = scene_tiles(spec, corners)
    n = 0
    with rasterio.open(dsm_path) as dsm:
        for a in range(0, len(tiles), 64):
            p = wall_points_w(spec, ctx.scene.exclusions, tiles[a : a + 64], spacing)
            if not len(p):
                continue
            e, nn, h = projected_from_w(ctx.anchor, ctx.crs, p)
            row, col = grid.cell_of(e, nn)
            inside = (row >= 0) & (row < grid.height) & (col >= 0) & (col < grid.width)
            e, nn, h, row, col = e[inside], nn[inside], h[inside], row[inside], col[inside]
            if not len(e):
                continue
            r0, c0, r1, c1 = row.min(), col.min(), row.max() + 1, col.max() + 1
            win = dsm.read(1, window=Window(c0, r0, c1 - c0, r1 - r0))
            keep = win[row - r0, col - c0] != NODATA
            xyz = np.column_stack([e, nn, h - ctx.undulation_m])[keep]
            rgb = np.full((len(xyz), 3), 128, np.uint8)
            las.write(xyz, rgb, np.full(len(xyz), cls_mod.BUILDING, np.uint8))
            n += len(xyz)
    return n
