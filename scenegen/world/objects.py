"""3D objects on the terrain: buildings (boxes with flat or gable roofs) and trees.

Objects are placed on global jittered lattices (hash of the lattice index), assigned to
the terrain tile that contains their base point, and avoid exclusion discs (markers).
Each object group comes as a :class:`MeshPart` with unshared vertices and baked,
per-vertex sun shading (the renderer draws unlit).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .fbm import hash_unit
from .foliage import Clumps
from .foliage import clumps as leaf_clumps
from .parcels import landcover_points
from .relief import surface_height
from .terrain import FOREST, MEADOW, URBAN, TerrainSpec, salt
from .wind import SwayingPart, crown_sway, deflection_shape

SUN_W = np.array([-0.5, -0.5, np.sqrt(0.5)])  # direction to the sun in w (unit)
LOT_M = 24.0  # building lot lattice (m)
TREE_M = 4.5  # tree lattice (m)


@dataclass(frozen=True)
class MeshPart:
    """A renderable triangle group in frame w (renderer-agnostic)."""

    name: str
    vertices: np.ndarray  # (k, 3) m, frame w
    faces: np.ndarray  # (t, 3) vertex indices
    uv: np.ndarray  # (k, 2) texture coordinates, v up (row 0 of a texture is v = 1)
    texture: str  # key into the scene's texture table
    colors: np.ndarray | None = None  # (k, 3) per-vertex multiplier in [0, 1]
    repeat: bool = False  # texture wraps (True) or clamps to its edge (False)
    # what moves between exposures (scenegen.world.wind.SwayingPart: vertices_at(rest, t)); None: static
    motion: object | None = None


def shade(normals) -> np.ndarray:
    """Lambert shading with ambient light, (k, 3) unit normals -> (k, 3) multipliers."""
    lam = np.clip(np.asarray(normals) @ SUN_W, 0.0, 1.0)
    return np.repeat((0.5 + 0.5 * lam)[:, None], 3, axis=1)


def _in_tile(spec, i, j, px, py):
    S = spec.tile_m
    return (px >= i * S) & (px < (i + 1) * S) & (py >= j * S) & (py < (j + 1) * S)


def _lattice(spec, i, j, cell, salt):
    S = spec.tile_m
    a = np.arange(int(np.floor(i * S / cell)) - 1, int(np.floor((i + 1) * S / cell)) + 1)
    b = np.arange(int(np.floor(j * S / cell)) - 1, int(np.floor((j + 1) * S / cell)) + 1)
    A, B = np.meshgrid(a, b)
    A, B = A.ravel(), B.ravel()
    px = (A + 0.5 + 0.6 * (hash_unit(A, B, salt) - 0.5)) * cell
    py = (B + 0.5 + 0.6 * (hash_unit(A, B, salt + 1) - 0.5)) * cell
    keep = _in_tile(spec, i, j, px, py)
    return A[keep], B[keep], px[keep], py[keep]


def _clear(px, py, radius, exclusions):
    ok = np.ones(len(px), dtype=bool)
    for ex, ey, er in exclusions:
        ok &= np.hypot(px - ex, py - ey) > er + radius
    return ok


@dataclass(frozen=True)
class Building:
    """One building: a box on the terrain with a flat or gable roof (a convex solid)."""

    xy: np.ndarray  # (4, 2) footprint corners in w (m), counter-clockwise
    z0: float  # base, below the lowest terrain point of the footprint (m)
    z1: float  # eaves (m)
    ridge: float  # ridge height above the eaves (m); 0 for a flat roof
    axis: np.ndarray  # (2, 2) the ridge's end points in w (m), along the long side


def building_solids(spec: TerrainSpec, i: int, j: int, exclusions=()) -> list[Building]:
    """The buildings whose lot lies in tile (i, j)."""
    s = salt(spec, 211)
    A, B, px, py = _lattice(spec, i, j, LOT_M, s)
    if len(px) == 0:
        return []
    urban = (landcover_points(spec, px, py) == URBAN) & (hash_unit(A, B, s + 2) < 0.8)
    urban &= _clear(px, py, 0.6 * LOT_M, exclusions)
    out = []
    for a, b, x, y in zip(A[urban], B[urban], px[urban], py[urban]):
        r = [hash_unit(a, b, s + k) for k in range(3, 9)]
        L, W = 8 + 7 * r[0], 7 + 6 * r[1]
        height = 3.5 + 10 * r[2] ** 2
        ang = r[3] * np.pi
        gable = r[4] < 0.6
        c, sn = np.cos(ang), np.sin(ang)
        loc = np.array([[-L / 2, -W / 2], [L / 2, -W / 2], [L / 2, W / 2], [-L / 2, W / 2]])
        xy = np.column_stack([x + c * loc[:, 0] - sn * loc[:, 1], y + sn * loc[:, 0] + c * loc[:, 1]])
        g = surface_height(spec, xy[:, 0], xy[:, 1])
        mid = np.array([[x + c * (-L / 2), y + sn * (-L / 2)], [x + c * (L / 2), y + sn * (L / 2)]])
        out.append(Building(xy, float(g.min() - 0.5), float(g.max() + height), 0.35 * W if gable else 0.0, mid))
    return out


def _default_shading(vertices, normals) -> np.ndarray:
    return shade(normals)


def buildings(spec: TerrainSpec, i: int, j: int, exclusions=(), shading=None) -> list[MeshPart]:
    """Wall and roof meshes of tile (i, j)'s buildings. ``shading(vertices (k, 3), normals
    (k, 3)) -> (k, 3)`` gives the per-vertex colour multipliers (default: the fixed sun)."""
    shading = shading or _default_shading
    walls_v, walls_uv, walls_n, roofs_v, roofs_uv, roofs_n = [], [], [], [], [], []
    for bd in building_solids(spec, i, j, exclusions):
        xy, z0, z1 = bd.xy, bd.z0, bd.z1
        for k in range(4):
            p, q = xy[k], xy[(k + 1) % 4]
            quad = np.array([[*p, z0], [*q, z0], [*q, z1], [*p, z1]])
            edge = np.hypot(*(q - p))
            walls_v.append(quad[[0, 1, 2, 0, 2, 3]])
            walls_uv.append(np.array([[0, z0], [edge, z0], [edge, z1], [0, z0], [edge, z1], [0, z1]]) / 4.0)
            n = np.array([q[1] - p[1], -(q[0] - p[0]), 0.0]) / edge
            walls_n.append(np.repeat(n[None], 6, axis=0))
        if bd.ridge > 0:
            mid = bd.axis
            P = lambda v, z: np.array([v[0], v[1], z])  # noqa: E731
            r0, r1 = P(mid[0], z1 + bd.ridge), P(mid[1], z1 + bd.ridge)
            c0, c1, c2, c3 = (P(xy[k], z1) for k in range(4))
            tris = [(c0, c1, r1), (c0, r1, r0), (c2, c3, r0), (c2, r0, r1), (c1, c2, r1), (c3, c0, r0)]
        else:
            c0, c1, c2, c3 = (np.array([*xy[k], z1]) for k in range(4))
            tris = [(c0, c1, c2), (c0, c2, c3)]
        for tri in tris:
            t = np.array(tri)
            n = np.cross(t[1] - t[0], t[2] - t[0])
            n = n / np.linalg.norm(n)
            roofs_v.append(t)
            roofs_uv.append(t[:, :2] / 6.0)
            roofs_n.append(np.repeat(n[None], 3, axis=0))
    if not walls_v:
        return []
    out = []
    for name, v, uv, nrm, tex in (
        ("walls", walls_v, walls_uv, walls_n, "wall"),
        ("roofs", roofs_v, roofs_uv, roofs_n, "roof"),
    ):
        V = np.concatenate(v)
        out.append(
            MeshPart(
                f"{name}_{i}_{j}",
                V,
                np.arange(len(V)).reshape(-1, 3),
                np.concatenate(uv),
                tex,
                shading(V, np.concatenate(nrm)),
                repeat=True,
            )
        )
    return out


def _ellipsoid_template():
    import trimesh

    ico = trimesh.creation.icosphere(subdivisions=1)
    return np.asarray(ico.vertices), np.asarray(ico.faces)


_TEMPLATE = None


@dataclass(frozen=True)
class Crowns:
    """Tree crowns: ellipsoids with a vertical axis, (n,) arrays."""

    A: np.ndarray  # lattice indices (for per-tree hashes)
    B: np.ndarray
    x: np.ndarray  # centre in w (m)
    y: np.ndarray
    z: np.ndarray
    radius: np.ndarray  # horizontal semi-axis (m)
    rz: np.ndarray  # vertical semi-axis (m)
    ground: np.ndarray  # terrain height under the centre (m)

    def __len__(self):
        return len(self.x)


def tree_crowns(spec: TerrainSpec, i: int, j: int, exclusions=()) -> Crowns:
    """The tree crowns whose base lies in tile (i, j)."""
    s = salt(spec, 307)
    A, B, px, py = _lattice(spec, i, j, TREE_M, s)
    if len(px):
        cls = landcover_points(spec, px, py)
        r = hash_unit(A, B, s + 2)
        keep = ((cls == FOREST) & (r < 0.8)) | (((cls == MEADOW) | (cls == URBAN)) & (r < 0.03))
        keep &= _clear(px, py, 4.0, exclusions)
        A, B, px, py = A[keep], B[keep], px[keep], py[keep]
    radius = 1.6 + 1.8 * hash_unit(A, B, s + 3)
    tall = 5 + 11 * hash_unit(A, B, s + 4)
    ground = surface_height(spec, px, py) if len(px) else np.zeros(0)
    rz = radius * (1.0 + 0.6 * hash_unit(A, B, s + 5))
    return Crowns(A, B, px, py, ground + tall, radius, rz, ground)


def crown_clumps(spec: TerrainSpec, i: int, j: int, exclusions=()) -> Clumps:
    """The leaf clumps of tile (i, j)'s crowns, indexed into :func:`tree_crowns` of the same tile."""
    return _clumps_of(spec, tree_crowns(spec, i, j, exclusions))


def _clumps_of(spec: TerrainSpec, cr: Crowns) -> Clumps:
    return leaf_clumps(cr, salt(spec, 311))


def trees(spec: TerrainSpec, i: int, j: int, exclusions=(), shading=None, wind=None, clumps=False) -> list[MeshPart]:
    """The crown meshes of tile (i, j); ``shading`` as for :func:`buildings` (default: the
    fixed sun, with crowns darkened towards their underside); ``wind`` (a
    :class:`scenegen.world.wind.Wind`): the crowns sway (the part's ``motion``); ``clumps``: each
    crown drawn as its leaf clumps (:mod:`scenegen.world.foliage`), else as one ellipsoid."""
    global _TEMPLATE
    if _TEMPLATE is None:
        _TEMPLATE = _ellipsoid_template()
    tv, tf = _TEMPLATE
    s = salt(spec, 307)
    cr = tree_crowns(spec, i, j, exclusions)
    if len(cr) == 0:
        return []
    A, B = cr.A, cr.B
    if clumps:  # the ellipsoids drawn: the clumps, each with the crown it belongs to
        cl = _clumps_of(spec, cr)
        px, py, pz, radius, rz, spin, owner = cl.x, cl.y, cl.z, cl.radius, cl.rz, cl.spin, cl.crown
    else:
        px, py, pz, radius, rz = cr.x, cr.y, cr.z, cr.radius, cr.rz
        spin = hash_unit(A, B, s + 6) * 2 * np.pi
        owner = np.arange(len(px))
    n = len(px)
    cs, sn = np.cos(spin), np.sin(spin)
    lx = tv[None, :, 0] * cs[:, None] - tv[None, :, 1] * sn[:, None]
    ly = tv[None, :, 0] * sn[:, None] + tv[None, :, 1] * cs[:, None]
    V = np.stack(
        [
            px[:, None] + radius[:, None] * lx,
            py[:, None] + radius[:, None] * ly,
            pz[:, None] + rz[:, None] * tv[None, :, 2],
        ],
        axis=-1,
    )
    # flat faces: unshared vertices, normals of the scaled ellipsoid at each vertex
    F = tf[None, :, :] + (np.arange(n) * len(tv))[:, None, None]
    Vf = V.reshape(-1, 3)[F.reshape(-1)]
    nrm = np.stack(
        [lx / radius[:, None], ly / radius[:, None], np.broadcast_to(tv[None, :, 2], lx.shape) / rz[:, None]], axis=-1
    ).reshape(-1, 3)
    nrm = nrm[F.reshape(-1)]
    nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
    # per face, project the texture along the face's dominant normal axis (no stretching
    # on the steep sides); one repeat per 6 m, 2.3 cm per texel
    fn = np.cross(Vf[1::3] - Vf[0::3], Vf[2::3] - Vf[0::3])
    axis = np.repeat(np.argmax(np.abs(fn), axis=1), 3)
    uv = np.where((axis == 2)[:, None], Vf[:, [0, 1]], np.where((axis == 1)[:, None], Vf[:, [0, 2]], Vf[:, [1, 2]]))
    uv = uv / 6.0
    if shading is None:
        # crowns darken towards their underside (self-shadowing)
        occl = (0.55 + 0.45 * (nrm[:, 2] + 1) / 2)[:, None]
        colors = shade(nrm) * occl
    else:
        colors = shading(Vf, nrm)
    motion = None
    if wind is not None and wind.speed_mps > 0:
        L = cr.z - cr.ground
        crown = owner[np.repeat(np.arange(n), F.shape[1] * 3)]
        weight = deflection_shape((Vf[:, 2] - cr.ground[crown]) / L[crown])
        motion = SwayingPart(crown, weight, crown_sway(wind, A, B, L, L + cr.rz, cr.radius, cr.rz))
    faces = np.arange(len(Vf)).reshape(-1, 3)
    return [MeshPart(f"trees_{i}_{j}", Vf, faces, uv, "foliage", colors, repeat=True, motion=motion)]
