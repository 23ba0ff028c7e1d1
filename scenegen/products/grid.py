"""The truth products' grid: north-up square cells in the dataset's projected CRS, and the local
map from a window of it to the world's frame w.

The world is built in w, the local tangent frame (ENU) at the anchor; the products are in the
projected CRS (UTM of the anchor, or ``[anchor] epsg``; :mod:`scenegen.survey.projection`). A
conformal projection is, over a window of 100 m, a similarity to within a millimetre: a scale
(UTM's k, 0.9996-1.0004) and a rotation (the grid convergence, up to a few degrees). A window is
drawn by an orthographic camera over the plane normal to the ellipsoid's normal at the window's
centre, with its x axis along the grid's east and its pixel the cell's side times that scale
(:class:`WindowFrame`), so the window's cells are the camera's pixels, and each point the camera
finds is converted to easting, northing and height exactly (pyproj and the ellipsoid), not by the
similarity. What the similarity leaves (curvature of the grid, the plane against the ellipsoid)
is below a millimetre over a 2048-cell window at 5 cm (``tests/test_products.py`` measures it).
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np

from ..geometry.earth import Anchor, ecef_from_lla
from ..survey.projection import MapCrs

WINDOW_CELLS = 2048  # cells along a window's side (one orthographic view)


@dataclass(frozen=True)
class ProductGrid:
    """A north-up raster: ``width`` x ``height`` cells of ``gsd_m`` from the corner (west, north)."""

    epsg: int
    west_m: float
    north_m: float
    gsd_m: float
    width: int
    height: int

    @property
    def transform(self):
        from rasterio.transform import Affine

        return Affine(self.gsd_m, 0.0, self.west_m, 0.0, -self.gsd_m, self.north_m)

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        """(west, south, east, north) in m."""
        return (self.west_m, self.north_m - self.height * self.gsd_m, self.west_m + self.width * self.gsd_m,
                self.north_m)  # fmt: skip

    def centres(self, row0: int, col0: int, rows: int, cols: int) -> tuple[np.ndarray, np.ndarray]:
        """Easting ``(cols,)`` and northing ``(rows,)`` of the cells' centres of a window (m)."""
        e = self.west_m + (col0 + np.arange(cols) + 0.5) * self.gsd_m
        n = self.north_m - (row0 + np.arange(rows) + 0.5) * self.gsd_m
        return e, n

    def cell_of(self, easting, northing) -> tuple[np.ndarray, np.ndarray]:
        """Row and column (int) of the cells holding points (m); outside the grid they are < 0 or
        beyond its size."""
        col = np.floor((np.asarray(easting, float) - self.west_m) / self.gsd_m).astype(np.int64)
        row = np.floor((self.north_m - np.asarray(northing, float)) / self.gsd_m).astype(np.int64)
        return row, col

    def windows(self, size: int = WINDOW_CELLS) -> Iterator[tuple[int, int, int, int]]:
        """``(row0, col0, rows, cols)`` of the windows covering the grid, row by row."""
        for r in range(0, self.height, size):
            for c in range(0, self.width, size):
                yield r, c, min(size, self.height - r), min(size, self.width - c)

    def to_dict(self) -> dict:
        return {"epsg": self.epsg, "west_m": self.west_m, "north_m": self.north_m, "gsd_m": self.gsd_m,
                "width": self.width, "height": self.height}  # fmt: skip


GRID_SCHEMA = {"epsg": int, "west_m": float, "north_m": float, "gsd_m": float, "width": int, "height": int}


def grid_from_dict(d: dict) -> ProductGrid:
    return ProductGrid(int(d["epsg"]), float(d["west_m"]), float(d["north_m"]), float(d["gsd_m"]), int(d["width"]),
                       int(d["height"]))  # fmt: skip


def snapped_grid(crs: MapCrs, west: float, south: float, east: float, north: float, gsd_m: float) -> ProductGrid:
    """The grid of ``gsd_m`` cells whose edges are multiples of ``gsd_m`` covering the rectangle."""
    w = np.floor(west / gsd_m) * gsd_m
    n = np.ceil(north / gsd_m) * gsd_m
    cols = int(np.ceil((east - w) / gsd_m))
    rows = int(np.ceil((n - south) / gsd_m))
    return ProductGrid(crs.epsg, float(w), float(n), float(gsd_m), cols, rows)


def up_w(anchor: Anchor, lat, lon) -> np.ndarray:
    """The ellipsoid's normal (up) at geodetic (lat, lon) (rad), as a unit vector in w."""
    n_e = np.stack([np.cos(lat) * np.cos(lon), np.cos(lat) * np.sin(lon), np.sin(lat)], axis=-1)
    return n_e @ anchor.C_ew


def w_from_projected(anchor: Anchor, crs: MapCrs, easting, northing, h) -> np.ndarray:
    """Points of w (``(..., 3)``, m) at projected (E, N) and ellipsoidal height ``h``."""
    lat, lon = crs.lla_from_projected(easting, northing)
    lla = np.stack(np.broadcast_arrays(np.radians(lat), np.radians(lon), np.asarray(h, float)), axis=-1)
    return anchor.w_from_ecef(ecef_from_lla(lla))


def projected_from_w(anchor: Anchor, crs: MapCrs, p_w) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Easting, northing (m) and ellipsoidal height (m) of points of w ``(..., 3)``."""
    lla = anchor.lla_from_w(np.asarray(p_w, float))
    e, n = crs.projected_from_lla(np.degrees(lla[..., 0]), np.degrees(lla[..., 1]))
    return e, n, lla[..., 2]


@dataclass(frozen=True)
class WindowFrame:
    """The orthographic camera of one window (module docstring): its plane through ``centre_w``
    normal to ``up`` (the camera looks along -up), x along the grid's east, ``pixel_m`` (m of w
    per cell) and the camera's distance above the plane ``lift_m``."""

    centre_w: np.ndarray  # (3,) the window centre's point at the reference height
    x_w: np.ndarray  # (3,) unit: the grid's east in the plane
    y_w: np.ndarray  # (3,) unit: up x x (the grid's north, to the similarity's accuracy)
    up: np.ndarray  # (3,) unit
    pixel_m: float
    rows: int
    cols: int
    skew: float  # |north's image in the plane - y| per m of grid: the similarity's shear (< 1e-6)

    def pose_gl(self, lift_m: float) -> np.ndarray:
        T = np.eye(4)
        T[:3, 0], T[:3, 1], T[:3, 2] = self.x_w, self.y_w, self.up
        T[:3, 3] = self.centre_w + lift_m * self.up
        return T

    def plane_points(self) -> np.ndarray:
        """The cells' centres on the plane, ``(rows, cols, 3)`` in w (row 0 north)."""
        u = (np.arange(self.cols) + 0.5 - 0.5 * self.cols) * self.pixel_m
        v = (0.5 * self.rows - np.arange(self.rows) - 0.5) * self.pixel_m
        return (self.centre_w[None, None, :] + u[None, :, None] * self.x_w[None, None, :]
                + v[:, None, None] * self.y_w[None, None, :])  # fmt: skip

    def points_at(self, lift_m: float, distance) -> np.ndarray:
        """The points (``(rows, cols, 3)``, w) found ``distance`` ``(rows, cols)`` below the camera."""
        below = np.asarray(distance, float) - lift_m
        return self.plane_points() - below[..., None] * self.up[None, None, :]


def window_frame(anchor: Anchor, crs: MapCrs, grid: ProductGrid, row0: int, col0: int, rows: int, cols: int,
                 h_ref: float) -> WindowFrame:  # fmt: skip
    """The :class:`WindowFrame` of a window of ``grid`` at ellipsoidal height ``h_ref`` (m)."""
    e0 = grid.west_m + (col0 + 0.5 * cols) * grid.gsd_m
    n0 = grid.north_m - (row0 + 0.5 * rows) * grid.gsd_m
    d = 0.5 * max(rows, cols) * grid.gsd_m
    pts = w_from_projected(anchor, crs, np.array([e0, e0 + d, e0 - d, e0, e0]), np.array([n0, n0, n0, n0 + d, n0 - d]),
                           np.full(5, h_ref))  # fmt: skip
    lat, lon = crs.lla_from_projected(e0, n0)
    up = up_w(anchor, np.radians(lat), np.radians(lon))
    up = up / np.linalg.norm(up)

    def flat(v):
        return v - (v @ up) * up

    de = flat(pts[1] - pts[2]) / (2 * d)
    dn = flat(pts[3] - pts[4]) / (2 * d)
    k = float(np.linalg.norm(de))
    x = de / k
    y = np.cross(up, x)
    skew = float(np.linalg.norm(dn - k * y))
    return WindowFrame(pts[0], x, y, up, k * grid.gsd_m, rows, cols, skew)
