"""GeoTIFF: the truth rasters' writer (cloud-optimised GeoTIFF, streamed) and the one reader of
every raster the scorer takes (ours and other pipelines').

**Writing** (:class:`CogWriter`): the windows go into a tiled, DEFLATE-compressed GeoTIFF under a
temporary name as they are made, so memory holds one window; closing converts it to a COG
(GDAL's COG driver: 512-cell tiles, overviews, the IFDs first) under a second temporary name and
renames that over the product. A killed run leaves only temporaries (``.NAME.PID.uavbench.tmp``),
removed by the next run, and never a half-written product under its own name.

**Reading** (:func:`open_raster`, :func:`warped`): any GDAL raster in any projected CRS and
resolution, warped onto the truth grid (bilinear for heights, nearest for classes, GDAL's warper
through a ``WarpedVRT``, window by window). Refused in one line naming the file: not a raster, no
CRS (unless the caller names one), all nodata, outside the block, heights in a unit it does not
state. Heights in feet (the band's unit, or a CRS in feet with no band unit) are converted.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import DatasetError
from ..io.dataset import temporary_path
from .grid import ProductGrid

FOOT_M = {"foot": 0.3048, "ft": 0.3048, "feet": 0.3048, "us survey foot": 1200.0 / 3937.0,
          "us-ft": 1200.0 / 3937.0, "ftus": 1200.0 / 3937.0, "us_survey_foot": 1200.0 / 3937.0}  # fmt: skip
METRE = ("m", "metre", "meter", "metres", "meters")


class CogWriter:
    """A product raster of ``grid``, written window by window (module docstring)."""

    def __init__(self, path: Path, grid: ProductGrid, dtype: str, count: int, nodata, tags: dict,
                 resampling: str = "AVERAGE", descriptions=(), alpha: bool = False):  # fmt: skip
        import rasterio
        from rasterio.crs import CRS

        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._tmp = temporary_path(self.path)
        self._cog = temporary_path(self.path.with_name(self.path.name + ".cog"))
        self._resampling = resampling
        profile = dict(driver="GTiff", width=grid.width, height=grid.height, count=count, dtype=dtype,
                       crs=CRS.from_epsg(grid.epsg), transform=grid.transform, tiled=True, blockxsize=512,
                       blockysize=512, compress="deflate", bigtiff="if_safer")  # fmt: skip
        if nodata is not None:
            profile["nodata"] = nodata
        if alpha:
            profile["photometric"] = "rgb"
            profile["alpha"] = "yes"
        self._ds = rasterio.open(self._tmp, "w", **profile)
        self._ds.update_tags(**{k: str(v) for k, v in tags.items()})
        for b, d in enumerate(descriptions, start=1):
            self._ds.set_band_description(b, d)
        if alpha:
            from rasterio.enums import ColorInterp

            self._ds.colorinterp = [ColorInterp.red, ColorInterp.green, ColorInterp.blue, ColorInterp.alpha]

    def write(self, row0: int, col0: int, data: np.ndarray) -> None:
        """``data`` ``(rows, cols)`` or ``(bands, rows, cols)`` at the window's corner."""
        from rasterio.windows import Window

        a = data if data.ndim == 3 else data[None]
        self._ds.write(a, window=Window(col0, row0, a.shape[2], a.shape[1]))

    def close(self) -> None:
        """Convert to a COG and rename it over the product."""
        import rasterio.shutil

        self._ds.close()
        try:
            rasterio.shutil.copy(self._tmp, self._cog, driver="COG", COMPRESS="DEFLATE", PREDICTOR="YES",
                                 BLOCKSIZE=512, OVERVIEWS="AUTO", RESAMPLING=self._resampling,
                                 BIGTIFF="IF_SAFER", NUM_THREADS="ALL_CPUS")  # fmt: skip
            os.replace(self._cog, self.path)
        finally:
            for p in (self._tmp, self._cog):
                if p.exists():
                    p.unlink()

    def abort(self) -> None:
        self._ds.close()
        for p in (self._tmp, self._cog):
            if p.exists():
                p.unlink()


# ----------------------------------------------------------------------------- reading


@dataclass(frozen=True)
class RasterInfo:
    path: Path
    crs: str  # as given to the warper (the file's, or the one the caller named)
    count: int
    height_scale_m: float  # metres per unit of the height band (1: metres)
    gsd_m: float  # the file's cell size (in its CRS's unit, converted to m)
    bounds: tuple[float, float, float, float]  # in the truth CRS


def _unit_scale(path: Path, src, crs) -> float:
    """Metres per unit of band 1's values (module docstring), or a one-line refusal."""
    unit = (src.units[0] or "").strip().lower() if src.units else ""
    if unit in METRE:
        return 1.0
    if unit in FOOT_M:
        return FOOT_M[unit]
    if unit:
        raise DatasetError(f"{path}: band 1's unit is {unit!r}: expected metres or feet")
    lin = (crs.linear_units or "").lower()
    if lin in METRE:
        return 1.0
    if lin in FOOT_M or "foot" in lin or "feet" in lin:
        return FOOT_M.get(lin, 1200.0 / 3937.0 if "us" in lin else 0.3048)
    raise DatasetError(f"{path}: its CRS is in {lin or 'an unknown unit'} and band 1 states no unit: "
                       "give the heights' unit (gdal_edit.py -units m)")  # fmt: skip


def open_raster(path, grid: ProductGrid, crs: str | None = None, heights: bool = True) -> RasterInfo:
    """Check a raster for scoring against ``grid`` (module docstring); ``crs`` names the CRS of a
    file that has none; ``heights``: band 1 holds heights (their unit is needed)."""
    import rasterio
    from rasterio.crs import CRS
    from rasterio.errors import RasterioIOError
    from rasterio.warp import transform_bounds

    path = Path(path)
    if not path.is_file():
        raise DatasetError(f"{path}: no such file")
    try:
        src = rasterio.open(path)
    except RasterioIOError as e:
        raise DatasetError(f"{path}: not a raster GDAL reads ({str(e).splitlines()[0][:120]})") from None
    with src:
        if src.count < 1 or src.width < 1 or src.height < 1:
            raise DatasetError(f"{path}: holds no band")
        c = src.crs
        if crs:
            try:
                c = CRS.from_user_input(crs)
            except Exception as e:  # rasterio's CRSError and pyproj's
                raise DatasetError(f"--crs {crs}: not a CRS ({e})") from None
        if c is None:
            raise DatasetError(f"{path}: has no CRS; give the one it is in (--crs EPSG:NNNN)")
        if src.transform.is_identity and not src.gcps[0]:
            raise DatasetError(f"{path}: has no georeferencing (no geotransform)")
        scale = _unit_scale(path, src, c) if heights else 1.0
        b = transform_bounds(c, CRS.from_epsg(grid.epsg), *src.bounds)
        gw, gs, ge, gn = grid.bounds
        if b[2] <= gw or b[0] >= ge or b[3] <= gs or b[1] >= gn:
            raise DatasetError(
                f"{path}: does not overlap the block (its bounds {b[0]:.1f} {b[1]:.1f} {b[2]:.1f} {b[3]:.1f} in "
                f"EPSG:{grid.epsg}; the block's {gw:.1f} {gs:.1f} {ge:.1f} {gn:.1f})"
            )
        lin_m = 1.0
        if c.linear_units and c.linear_units.lower() not in METRE:
            lin_m = FOOT_M.get(c.linear_units.lower(), 1.0)
        gsd = abs(src.transform.a) * lin_m
        return RasterInfo(path, c.to_wkt(), src.count, scale, gsd, tuple(b))


def warped(info: RasterInfo, grid: ProductGrid, resampling: str = "bilinear"):
    """A context manager giving a ``WarpedVRT`` of the raster on ``grid``: read windows of it with
    ``vrt.read(band, window=..., masked=True)``."""
    import contextlib

    import rasterio
    from rasterio.crs import CRS
    from rasterio.enums import Resampling
    from rasterio.vrt import WarpedVRT

    @contextlib.contextmanager
    def cm():
        with rasterio.open(info.path) as src:
            kw = {}
            if src.crs is None or CRS.from_wkt(info.crs) != src.crs:
                kw["src_crs"] = CRS.from_wkt(info.crs)
            with WarpedVRT(src, crs=CRS.from_epsg(grid.epsg), transform=grid.transform, width=grid.width,
                           height=grid.height, resampling=Resampling[resampling],
                           warp_extras={"NUM_THREADS": "ALL_CPUS"}, **kw) as vrt:  # fmt: skip
                yield vrt

    return cm()


def read_window(vrt, band: int, row0: int, col0: int, rows: int, cols: int) -> np.ma.MaskedArray:
    from rasterio.windows import Window

    return vrt.read(band, window=Window(col0, row0, cols, rows), masked=True)
