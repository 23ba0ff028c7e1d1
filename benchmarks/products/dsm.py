"""``uavbench score DIR --dsm F.tif``: a pipeline's surface model against the truth DSM.

The file is warped onto the truth grid (any CRS and cell size: GDAL's bilinear warper,
:func:`scenegen.products.geotiff.warped`) and compared cell by cell over the block (the truth's
valid cells), window by window in bounded memory (:mod:`.stats`). Reported overall, by ASPRS class
and by land cover: the vertical error ``e = pipeline - truth`` (mean, RMSE, NMAD, LE90, LE95, before
and after removing the best-fit vertical offset) and the completeness (the share of the block's
cells where the pipeline gives a height). Heights are compared in the truth's datum: a file in
ellipsoidal heights (``heights="ellipsoidal"``) has ``[anchor] geoid_undulation_m`` taken off first.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from scenegen.errors import DatasetError
from scenegen.products import classes as cls_mod
from scenegen.products.geotiff import open_raster, read_window, warped
from scenegen.products.truth import NODATA, Products
from scenegen.world.terrain import CLASS_NAMES

from .stats import GroupedHistograms, VerticalStats

PREVIEW_PX = 2000  # the error map's longer side, at most


@dataclass(frozen=True)
class GroupScore:
    name: str
    cells: int  # of the block in this group
    completeness: float
    errors: VerticalStats | None

    def to_dict(self) -> dict:
        return {"name": self.name, "cells": self.cells, "completeness": self.completeness,
                "errors": self.errors.to_dict() if self.errors else None}  # fmt: skip


@dataclass(frozen=True)
class DsmScore:
    input: str
    crs: str
    gsd_m: float  # the file's own cell
    heights: str
    overall: GroupScore
    by_class: tuple[GroupScore, ...]
    by_land_cover: tuple[GroupScore, ...]
    preview: np.ndarray  # the error map (m, NaN where none), at most PREVIEW_PX a side
    preview_cell_m: float

    @property
    def offset_m(self) -> float:
        return self.overall.errors.mean_m if self.overall.errors else float("nan")

    def to_dict(self) -> dict:
        return {"input": self.input, "crs": self.crs, "gsd_m": self.gsd_m, "heights": self.heights,
                "overall": self.overall.to_dict(), "by_class": [g.to_dict() for g in self.by_class],
                "by_land_cover": [g.to_dict() for g in self.by_land_cover]}  # fmt: skip


def crs_label(wkt: str) -> str:
    """``EPSG:NNNN (name)`` of a CRS where it has a code, else its name."""
    from pyproj import CRS

    c = CRS.from_wkt(wkt)
    code = c.to_epsg()
    return f"EPSG:{code} ({c.name})" if code else c.name


def _block_mean(a: np.ndarray, f: int) -> np.ndarray:
    """Means of ``f`` x ``f`` blocks of ``a`` (NaN ignored; NaN where a block has none)."""
    h, w = a.shape
    H, W = -(-h // f) * f, -(-w // f) * f
    p = np.full((H, W), np.nan)
    p[:h, :w] = a
    p = p.reshape(H // f, f, W // f, f)
    cnt = np.isfinite(p).sum(axis=(1, 3))
    s = np.nansum(p, axis=(1, 3))
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(cnt > 0, s / np.maximum(cnt, 1), np.nan)


@dataclass
class _Part:
    """What a share of the windows adds up to (merged across the workers)."""

    hc: GroupedHistograms
    hl: GroupedHistograms
    cells_c: np.ndarray
    valid_c: np.ndarray
    cells_l: np.ndarray
    valid_l: np.ndarray
    preview: list  # [(r, c, block means)]
    any_valid: bool = False

    def merge(self, o: _Part) -> None:
        for h, oh in ((self.hc, o.hc), (self.hl, o.hl)):
            h.counts += oh.counts
            h.count += oh.count
            h.s1 += oh.s1
            h.s2 += oh.s2
            h.clipped += oh.clipped
        self.cells_c += o.cells_c
        self.valid_c += o.valid_c
        self.cells_l += o.cells_l
        self.valid_l += o.valid_l
        self.preview += o.preview
        self.any_valid |= o.any_valid


_CLASS_CODES = sorted(cls_mod.NAMES)
_OTHER = len(_CLASS_CODES)  # a class code the truth does not use (never inside our block)
_NLC = len(CLASS_NAMES)


def _part(pr: Products, info, windows, shift: float, f: int) -> _Part:
    """The errors of ``windows`` of the grid (a task: each worker opens the files itself)."""
    import rasterio
    from rasterio.windows import Window

    g = pr.grid
    lut = np.full(256, _OTHER, np.int64)
    lut[_CLASS_CODES] = np.arange(len(_CLASS_CODES))
    z = np.zeros
    p = _Part(GroupedHistograms(_OTHER + 1), GroupedHistograms(_NLC + 1), z(_OTHER + 1, np.int64),
              z(_OTHER + 1, np.int64), z(_NLC + 1, np.int64), z(_NLC + 1, np.int64), [])  # fmt: skip
    # GDAL's block cache at 256 MB a process (its default, 5 % of the RAM, is 1.2 GB here): a
    # window is read once, so a larger cache holds nothing that is read again
    with rasterio.Env(GDAL_CACHEMAX=256), rasterio.open(pr.path("dsm.tif")) as tdsm, \
            rasterio.open(pr.path("classes.tif")) as tcls, rasterio.open(pr.path("land_cover.tif")) as tlc, \
            warped(info, g) as vrt:  # fmt: skip
        for r0, c0, rows, cols in windows:
            win = Window(c0, r0, cols, rows)
            truth = tdsm.read(1, window=win).astype(np.float64)
            block = truth != NODATA
            if not block.any():
                continue
            pipe = read_window(vrt, 1, r0, c0, rows, cols)
            pv = np.asarray(pipe.filled(np.nan), np.float64) * info.height_scale_m - shift
            have = np.isfinite(pv) & ~np.ma.getmaskarray(pipe)
            p.any_valid |= bool(have.any())
            ok = block & have
            e = pv - truth
            p.preview.append((r0 // f, c0 // f, _block_mean(np.where(ok, e, np.nan), f)))
            gc = lut[tcls.read(1, window=win)]
            gl = np.minimum(tlc.read(1, window=win).astype(np.int64), _NLC)
            p.cells_c += np.bincount(gc[block], minlength=_OTHER + 1)
            p.cells_l += np.bincount(gl[block], minlength=_NLC + 1)
            p.valid_c += np.bincount(gc[ok], minlength=_OTHER + 1)
            p.valid_l += np.bincount(gl[ok], minlength=_NLC + 1)
            ev = e[ok]
            p.hc.add(gc[ok], ev)
            p.hl.add(gl[ok], ev)
    return p


def score_dsm(
    pr: Products, path, crs: str | None = None, heights: str = "exif", workers: int | None = None
) -> DsmScore:
    """The DSM's scores (module docstring); the windows are shared by ``workers`` processes
    (default: one per core, for more than four windows)."""
    if heights not in ("exif", "ellipsoidal"):
        raise ValueError(f"--heights: expected exif or ellipsoidal, got {heights!r}")
    from scenegen.run import parallel

    g = pr.grid
    info = open_raster(path, g, crs)
    shift = pr.undulation_m if heights == "ellipsoidal" else 0.0
    f = 1
    while max(g.width, g.height) / f > PREVIEW_PX:
        f *= 2
    windows = list(g.windows(2048))
    n = workers or parallel.cores()
    n = 1 if len(windows) <= 4 else max(1, min(n, len(windows)))
    if n == 1:
        p = _part(pr, info, windows, shift, f)
    else:
        with parallel.pool(n) as ex:
            futs = [ex.submit(_part, pr, info, windows[k::n], shift, f) for k in range(n)]
            p = futs[0].result()
            for fut in futs[1:]:
                p.merge(fut.result())
    if not p.any_valid:
        raise DatasetError(f"{path}: holds no valid height over the block (all nodata there)")
    preview = np.full((-(-g.height // f), -(-g.width // f)), np.nan)
    for r, c, m in p.preview:
        preview[r : r + m.shape[0], c : c + m.shape[1]] = m

    def group(name, cells, valid, hist):
        return GroupScore(name, int(cells), valid / cells if cells else 0.0, hist.stats())

    by_class = tuple(group(cls_mod.NAMES[c], p.cells_c[i], p.valid_c[i], p.hc.group(i))
                     for i, c in enumerate(_CLASS_CODES) if p.cells_c[i])  # fmt: skip
    by_lc = tuple(group(CLASS_NAMES[k], p.cells_l[k], p.valid_l[k], p.hl.group(k)) for k in range(_NLC) if p.cells_l[k])
    overall = group("all", p.cells_c.sum(), p.valid_c.sum(), p.hc.merged())
    return DsmScore(str(path), crs_label(info.crs), info.gsd_m, heights,
                    overall, by_class, by_lc, preview, g.gsd_m * f)  # fmt: skip


def error_map(s: DsmScore, out: Path) -> None:
    """The error map PNG: ``pipeline - truth`` per preview cell, diverging colours at ±3 NMAD."""
    from ..plots import _figure, _save

    plt, fig, ax = _figure(figsize=(10, 8))
    e = s.overall.errors
    lim = max(3.0 * e.nmad_m, 0.01) if e else 0.1
    im = ax.imshow(s.preview, cmap="RdBu_r", vmin=-lim, vmax=lim, interpolation="nearest")
    fig.colorbar(im, ax=ax, label="DSM error, pipeline - truth (m)", shrink=0.8)
    ax.set_title(f"{Path(s.input).name}: mean {e.mean_m:+.3f} m, RMSE {e.rmse_m:.3f} m, NMAD {e.nmad_m:.3f} m, "
                 f"completeness {100 * s.overall.completeness:.1f} %\n(cell {s.preview_cell_m:g} m; grey: no "
                 "pipeline height)", fontsize=9)  # fmt: skip
    ax.set_facecolor("0.8")
    ax.set_xticks([])
    ax.set_yticks([])
    _save(plt, fig, out)
