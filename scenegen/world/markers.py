"""Fiducial landmarks: ArUco markers laid on the terrain at surveyed positions.

A marker is a planar square of ``side_m`` (the outer edge of its black border) inside a
white quiet zone of one module, fitted to the local terrain plane and lifted just above
it. Its true corners are recorded in frame w in OpenCV's ArUco order: top-left,
top-right, bottom-right, bottom-left of the marker image; the image's top edge faces
the direction ``yaw`` (rad, counter-clockwise from north... see :func:`marker_corners`).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from ..errors import ScenarioError
from .fbm import hash_unit
from .objects import MeshPart
from .parcels import landcover_points, road_distance
from .relief import surface_height
from .terrain import FOREST, URBAN, WATER, TerrainSpec

PX_PER_MODULE = 16
# linear reflectance of a printed matte target's black and white (the lit world; the clean
# look keeps the code values 0 and 255): matte white paint or PVC reflects 0.75-0.85 in the
# visible, matte black 0.03-0.05 (e.g. the grey scales of photographic targets: white
# 0.8-0.9, black ~0.03)
MARKER_ALBEDO = (0.04, 0.80)


@dataclass(frozen=True)
class Survey:
    """Surveyed markers: ids (m,), corners (m, 4, 3) in w (m), centres (m, 3), yaw (m,) rad."""

    dictionary: str
    side_m: float
    ids: np.ndarray
    corners_w: np.ndarray
    centres_w: np.ndarray
    yaw: np.ndarray


def aruco_dictionary(name: str):
    if not name.startswith("DICT_") or not hasattr(cv2.aruco, name):
        raise ScenarioError(
            f"markers.dictionary: expected an OpenCV ArUco dictionary name such as DICT_4X4_250, got {name!r}"
        )
    return cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, name))


def marker_bits(name: str) -> int:
    return int(aruco_dictionary(name).markerSize)


def marker_image(name: str, marker_id: int) -> np.ndarray:
    """Marker with a one-module white quiet zone, grey uint8 (side, side)."""
    d = aruco_dictionary(name)
    bits = int(d.markerSize)
    inner = cv2.aruco.generateImageMarker(d, int(marker_id), (bits + 2) * PX_PER_MODULE)
    return cv2.copyMakeBorder(
        inner, PX_PER_MODULE, PX_PER_MODULE, PX_PER_MODULE, PX_PER_MODULE, cv2.BORDER_CONSTANT, value=255
    )


def _plane_frame(spec, cx, cy, half):
    """Least-squares terrain plane around (cx, cy): height at centre and slopes, plus the
    lift that keeps the plane above the surface."""
    g = np.linspace(-half, half, 7)
    GX, GY = np.meshgrid(cx + g, cy + g)
    Z = surface_height(spec, GX.ravel(), GY.ravel())
    M = np.column_stack([np.ones(Z.size), GX.ravel() - cx, GY.ravel() - cy])
    coef, *_ = np.linalg.lstsq(M, Z, rcond=None)
    lift = max(float(np.max(Z - M @ coef)), 0.0) + 0.02
    return coef[0] + lift, coef[1], coef[2]


def marker_corners(spec: TerrainSpec, cx, cy, yaw, side_m, quiet_m):
    """Black-border corners (4, 3) and quiet-zone corners (4, 3) in ArUco order.

    The marker's "up" (its image's top edge) points along azimuth ``yaw`` measured
    counter-clockwise from north (+y of w).
    """
    z0, sx, sy = _plane_frame(spec, cx, cy, side_m / 2 + quiet_m)
    up = np.array([-np.sin(yaw), np.cos(yaw)])
    right = np.array([np.cos(yaw), np.sin(yaw)])

    def square(h):
        loc = [(-h, h), (h, h), (h, -h), (-h, -h)]  # TL, TR, BR, BL as (right, up)
        xy = np.array([[cx, cy] + a * right + b * up for a, b in loc])
        z = z0 + sx * (xy[:, 0] - cx) + sy * (xy[:, 1] - cy)
        return np.column_stack([xy, z])

    return square(side_m / 2), square(side_m / 2 + quiet_m)


def texel_points(outer: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Points ``(n, n, 3)`` in w of the texel centres of a marker's ``n x n`` texture (row 0
    along the top edge TL-TR of the quiet-zone corners ``outer`` (4, 3), TL TR BR BL) and the
    quad's upward unit normal (3,)."""
    tl, tr, _, bl = np.asarray(outer, dtype=float)
    t = (np.arange(n) + 0.5) / n
    pts = tl + t[None, :, None] * (tr - tl) + t[:, None, None] * (bl - tl)
    nrm = np.cross(tr - tl, tl - bl)  # right x up
    return pts, nrm / np.linalg.norm(nrm)


def _acceptable(spec, x, y, clear_m):
    cls = landcover_points(spec, np.array([x]), np.array([y]))[0]
    rd, _ = road_distance(spec, np.array([x]), np.array([y]))
    return cls not in (WATER, FOREST, URBAN) and rd[0] > 3.5 + clear_m


def survey(
    spec: TerrainSpec, dictionary: str, side_m: float, candidates_xy, rng: np.random.Generator, min_separation_m: float
) -> Survey:
    """Markers at the given candidate positions (n, 2), each moved (up to 25 tries, within
    ``min_separation_m / 2``) off water, forest, buildings and roads; ids in order."""
    d = aruco_dictionary(dictionary)
    cap = int(d.bytesList.shape[0])
    bits = int(d.markerSize)
    quiet = side_m / (bits + 2)
    clear = side_m * 0.75 + quiet
    placed = []
    for x, y in np.asarray(candidates_xy, dtype=float):
        for k in range(25):
            px, py = (x, y) if k == 0 else (x, y) + rng.uniform(-0.5, 0.5, 2) * min_separation_m
            if _acceptable(spec, px, py, clear) and all(
                np.hypot(px - qx, py - qy) >= min_separation_m for qx, qy, _ in placed
            ):
                placed.append((px, py, rng.uniform(-np.pi, np.pi)))
                break
    if len(placed) > cap:
        raise ScenarioError(f"markers.count: {len(placed)} markers exceed the {cap} ids of {dictionary}")
    corners, centres, yaws = [], [], []
    for px, py, yaw in placed:
        c, _ = marker_corners(spec, px, py, yaw, side_m, quiet)
        corners.append(c)
        centres.append(c.mean(axis=0))
        yaws.append(yaw)
    n = len(placed)
    return Survey(
        dictionary,
        float(side_m),
        np.arange(n),
        np.array(corners).reshape(n, 4, 3),
        np.array(centres).reshape(n, 3),
        np.array(yaws),
    )


def grid_candidates(x0, x1, y0, y1, spacing_m, seed: int) -> np.ndarray:
    """A jittered grid of candidate positions over a rectangle (m)."""
    xs = np.arange(x0 + spacing_m / 2, x1, spacing_m)
    ys = np.arange(y0 + spacing_m / 2, y1, spacing_m)
    X, Y = np.meshgrid(xs, ys)
    i, j = np.meshgrid(np.arange(len(xs)), np.arange(len(ys)))
    jx = (hash_unit(i, j, seed) - 0.5) * 0.5 * spacing_m
    jy = (hash_unit(i, j, seed + 1) - 0.5) * 0.5 * spacing_m
    return np.column_stack([(X + jx).ravel(), (Y + jy).ravel()])


def marker_parts(spec: TerrainSpec, s: Survey, shading_of=None) -> tuple[list[MeshPart], dict[str, np.ndarray]]:
    """One textured quad per marker (its quiet zone included) and the marker textures.

    ``shading_of(x, y)``: the shading function (``scenegen.scene.SceneModel.shading``:
    points and normals to ``E / E_ref``) for the ground at (x, y); with it every texel is
    the target's albedo (:data:`MARKER_ALBEDO`) under that light, shadows included, as an
    sRGB code; without it, the code values 0 and 255 (the clean look)."""
    from ..colour import srgb_from_linear

    bits = marker_bits(s.dictionary)
    quiet = s.side_m / (bits + 2)
    parts, textures = [], {}
    for k, mid in enumerate(s.ids):
        cx, cy = s.centres_w[k, :2]
        _, outer = marker_corners(spec, cx, cy, s.yaw[k], s.side_m, quiet)
        key = f"marker_{int(mid)}"
        grey = marker_image(s.dictionary, int(mid))
        if shading_of is not None:
            pts, nrm = texel_points(outer, grey.shape[0])
            flat = pts.reshape(-1, 3)
            ratio = shading_of(cx, cy)(flat, np.broadcast_to(nrm, flat.shape)).reshape(grey.shape)
            albedo = np.where(grey > 127, MARKER_ALBEDO[1], MARKER_ALBEDO[0])
            grey = srgb_from_linear(albedo * ratio)
        textures[key] = np.repeat(grey[..., None], 3, axis=2)
        uv = np.array([[0.0, 1.0], [1.0, 1.0], [1.0, 0.0], [0.0, 0.0]])  # TL, TR, BR, BL
        parts.append(MeshPart(key, outer, np.array([[3, 2, 1], [3, 1, 0]]), uv, key))
    return parts, textures
