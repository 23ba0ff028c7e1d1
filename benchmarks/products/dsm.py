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

from .stats import ErrorHistogram, VerticalStats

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


def score_dsm(pr: Products, path, crs: str | None = None, heights: str = "exif") -> DsmScore:
    import rasterio

    if heights not in ("exif", "ellipsoidal"):
        raise ValueError(f"--heights: expected exif or ellipsoidal, got {heights!r}")
    g = pr.grid
    info = open_raster(path, g, crs)
    shift = pr.undulation_m if heights == "ellipsoidal" else 0.0
    f = 1
    while max(g.width, g.height) / f > PREVIEW_PX:
        f *= 2
    preview = np.full((-(-g.height // f), -(-g.width // f)), np.nan)
    hist = {"all": ErrorHistogram()}
    cells = {"all": 0}
    valid = {"all": 0}
    cls_codes = sorted(cls_mod.NAMES)
    for c in cls_codes:
        hist[f"c{c}"], cells[f"c{c}"], valid[f"c{c}"] = ErrorHistogram(), 0, 0
    for k in range(len(CLASS_NAMES)):
        hist[f"l{k}"], cells[f"l{k}"], valid[f"l{k}"] = ErrorHistogram(), 0, 0
    any_valid = False
    with rasterio.open(pr.path("dsm.tif")) as tdsm, rasterio.open(pr.path("classes.tif")) as tcls, \
            rasterio.open(pr.path("land_cover.tif")) as tlc, warped(info, g) as vrt:  # fmt: skip
        from rasterio.windows import Window

        for r0, c0, rows, cols in g.windows(2048):
            win = Window(c0, r0, cols, rows)
            truth = tdsm.read(1, window=win).astype(np.float64)
            block = truth != NODATA
            if not block.any():
                continue
            pipe = read_window(vrt, 1, r0, c0, rows, cols)
            pv = np.asarray(pipe.filled(np.nan), np.float64) * info.height_scale_m - shift
            have = np.isfinite(pv) & ~np.ma.getmaskarray(pipe)
            any_valid |= bool(have.any())
            ok = block & have
            e = pv - truth
            err = np.where(ok, e, np.nan)
            preview[r0 // f : r0 // f + -(-rows // f), c0 // f : c0 // f + -(-cols // f)] = _block_mean(err, f)
            cl = tcls.read(1, window=win)
            lc = tlc.read(1, window=win)
            groups = [("all", block)] + [(f"c{c}", block & (cl == c)) for c in cls_codes] + \
                     [(f"l{k}", block & (lc == k)) for k in range(len(CLASS_NAMES))]  # fmt: skip
            for key, m in groups:
                cells[key] += int(m.sum())
                mv = m & ok
                valid[key] += int(mv.sum())
                hist[key].add(e[mv])
    if not any_valid:
        raise DatasetError(f"{path}: holds no valid height over the block (all nodata there)")

    def group(key, name):
        return GroupScore(name, cells[key], valid[key] / cells[key] if cells[key] else 0.0, hist[key].stats())

    by_class = tuple(group(f"c{c}", cls_mod.NAMES[c]) for c in cls_codes if cells[f"c{c}"])
    by_lc = tuple(group(f"l{k}", CLASS_NAMES[k]) for k in range(len(CLASS_NAMES)) if cells[f"l{k}"])
    return DsmScore(str(path), info.crs if len(info.crs) < 80 else info.crs[:77] + "...", info.gsd_m, heights,
                    group("all", "all"), by_class, by_lc, preview, g.gsd_m * f)  # fmt: skip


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
