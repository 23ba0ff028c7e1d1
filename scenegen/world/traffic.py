"""Traffic: cars driving along the roads between exposures, seeded, the truth following.

Every road of the terrain (:func:`scenegen.world.parcels.roads`, straight centre lines) carries two
lanes, one per direction, their centres ``LANE_M`` = 1.75 m either side of the centre line
(a 3.5 m lane, right-hand traffic: a car has the centre line on its left). Cars arrive as a
Poisson process: along a lane the gaps between them are exponential with mean ``v / q``
(``q`` the flow in vehicles per hour per lane, ``v`` the lane's speed), the textbook model of
free-flowing traffic well below capacity (a two-lane rural road carries up to about 1,700
vehicles per hour per lane; 200-600 is ordinary daytime traffic). Each lane's cars drive at
one speed, drawn once around the scenario's ``speed_mps`` (±10 %), so none overtakes; a car's
position is ``s₀ + v t`` along its lane, wrapped over a stretch of ``EXTENT_FACTOR`` times the
roads' extent, so the whole traffic is a function of the seed and the time only (a frame
renders the same on any worker and after any resume; each frame at its mid-exposure time).

A car is a body of 4.5 × 1.8 × 0.8 m above 0.3 m of ground clearance with a cabin of
2.4 × 1.6 × 0.6 m on it, set back 0.3 m, with its heading along the lane, standing on the
rendered terrain under its centre. Paint colours follow the world's car-colour shares (white
35 %, black 19 %, grey 18 %, silver 9 %, blue 7 %, red 7 %, other 5 %: the industry's yearly
colour-popularity reports), the cabin darker (glass). Shaded by Lambert from the scene's sun
and sky when the world is lit (else the clean look's fixed shading); they receive no cast
shadows, and cast theirs on the ground at every exposure (:mod:`scenegen.world.moving_shadows`: a
moving caster cannot be baked into the ground textures).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .objects import MeshPart
from .parcels import roads
from .relief import surface_height
from .terrain import TerrainSpec

LANE_M = 1.75  # lane centre from the road's centre line (m)
EXTENT_FACTOR = 3.0  # cars drive over +- this many times the roads' extent, wrapped
BODY = (4.5, 1.8, 0.8)  # length, width, height (m)
CLEARANCE_M = 0.3
CABIN = (2.4, 1.6, 0.6)
CABIN_BACK_M = 0.3  # the cabin's centre behind the body's
# sRGB paint colours and their shares (white, black, grey, silver, blue, red, other: green-beige)
PAINT = np.array([[235, 235, 232], [22, 22, 24], [105, 108, 112], [175, 178, 182], [30, 60, 130],
                  [160, 20, 25], [120, 110, 70]], dtype=float)  # fmt: skip
PAINT_SHARE = np.array([0.35, 0.19, 0.18, 0.09, 0.07, 0.07, 0.05])
GLASS = np.array([40.0, 45.0, 50.0])


@dataclass(frozen=True)
class Lane:
    """One lane's cars: origin and unit direction of travel (2,), speed (m/s), their
    positions along it at t = 0 (m), paint (k, 3) sRGB."""

    origin: np.ndarray
    direction: np.ndarray
    speed_mps: float
    s0: np.ndarray
    paint: np.ndarray


@dataclass(frozen=True)
class Traffic:
    lanes: tuple[Lane, ...]
    half_length_m: float  # the wrapped stretch: s in [-half, half)

    def cars_at(self, t_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Every car at ``t_s``: centres (n, 2) in w (m), unit headings (n, 2), paint (n, 3)."""
        L = self.half_length_m
        xy, head, paint = [], [], []
        for lane in self.lanes:
            s = np.mod(lane.s0 + lane.speed_mps * t_s + L, 2 * L) - L
            xy.append(lane.origin + s[:, None] * lane.direction)
            head.append(np.broadcast_to(lane.direction, (len(s), 2)))
            paint.append(lane.paint)
        if not xy:
            return np.zeros((0, 2)), np.zeros((0, 2)), np.zeros((0, 3))
        return np.concatenate(xy), np.concatenate(head), np.concatenate(paint)


def traffic(spec: TerrainSpec, flow_veh_h: float, speed_mps: float, rng: np.random.Generator) -> Traffic:
    """The cars of every lane (module docstring), drawn from ``rng``."""
    half = EXTENT_FACTOR * spec.road_extent_m
    lanes = []
    for px, py, ang in roads(spec):
        d = np.array([np.cos(ang), np.sin(ang)])
        left = np.array([-d[1], d[0]])
        for sign in (1.0, -1.0):  # along the line's direction, then against it
            v = float(speed_mps * (1 + 0.1 * (2 * rng.random() - 1)))
            gap = v / (flow_veh_h / 3600.0)  # mean spacing (m)
            n_max = int(4 * 2 * half / gap) + 10
            s = -half + np.cumsum(rng.exponential(gap, n_max))
            s = s[s < half]
            paint = PAINT[rng.choice(len(PAINT), size=len(s), p=PAINT_SHARE)]
            # right-hand traffic: the centre line on the car's left, so the lane is to its right
            origin = np.array([px, py]) - sign * LANE_M * left
            lanes.append(Lane(origin, sign * d, v, s, paint))
    return Traffic(tuple(lanes), half)


def _unit_box() -> tuple[np.ndarray, np.ndarray]:
    """A box's 12 triangles as unshared vertices (36, 3) and their normals, both in the car's
    (forward, right, up) coefficients with half-extents 1, wound outward in the world (the
    (forward, right, up) frame is left-handed: its triangles are wound against the check in
    that frame)."""
    corners = np.array([(a, b, e) for a in (-1, 1) for b in (-1, 1) for e in (-1, 1)], float)
    # corner index = 4 a' + 2 b' + e' with a', b', e' in {0, 1}; the normal in (f, r, u)
    quads = [(0, 2, 6, 4, (0, 0, -1)), (1, 5, 7, 3, (0, 0, 1)), (0, 4, 5, 1, (0, -1, 0)),
             (2, 3, 7, 6, (0, 1, 0)), (0, 1, 3, 2, (-1, 0, 0)), (4, 6, 7, 5, (1, 0, 0))]  # fmt: skip
    V, N = [], []
    for a, b, c, d, n in quads:
        for tri in ((a, b, c), (a, c, d)):
            p = corners[list(tri)]
            if np.dot(np.cross(p[1] - p[0], p[2] - p[0]), n) > 0:  # outward in the world
                p = p[::-1]
            V.append(p)
            N.append(np.repeat(np.array(n, float)[None], 3, axis=0))
    return np.concatenate(V), np.concatenate(N)


_UNIT_V, _UNIT_N = _unit_box()


def _boxes(centers: np.ndarray, headings: np.ndarray, size, z0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Boxes of ``size`` = (length, width, height) standing at heights ``z0`` (k,) on
    ``centers`` (k, 2), long side along ``headings`` (k, 2, unit): vertices and normals
    (k, 36, 3) each."""
    k = len(centers)
    f = np.column_stack([headings, np.zeros(k)])
    r = np.column_stack([headings[:, 1], -headings[:, 0], np.zeros(k)])  # to the right of the heading
    u = np.tile([0.0, 0.0, 1.0], (k, 1))
    basis = np.stack([f, r, u], axis=1)  # (k, 3 axes, 3 xyz)
    c = np.column_stack([centers, z0 + size[2] / 2])
    V = c[:, None, :] + np.einsum("va,kax->kvx", _UNIT_V * np.asarray(size) / 2, basis)
    return V, np.einsum("va,kax->kvx", _UNIT_N, basis)


def cars_in(spec: TerrainSpec, tr: Traffic, t_s: float, box_xy, margin_m: float = 0.0):
    """The cars whose centres lie within ``margin_m`` + a car's length of ``box_xy`` = (x0, x1,
    y0, y1) at ``t_s``: centres (k, 2), unit headings (k, 2), paint (k, 3) and the rendered
    terrain's height under each centre (k,), where the car stands."""
    xy, head, paint = tr.cars_at(t_s)
    x0, x1, y0, y1 = box_xy
    m = max(BODY[0], BODY[1]) + margin_m
    keep = (xy[:, 0] > x0 - m) & (xy[:, 0] < x1 + m) & (xy[:, 1] > y0 - m) & (xy[:, 1] < y1 + m)
    xy, head, paint = xy[keep], head[keep], paint[keep]
    return xy, head, paint, surface_height(spec, xy[:, 0], xy[:, 1]) if len(xy) else np.zeros(0)


ROOF_M = CLEARANCE_M + BODY[2] + CABIN[2]  # a car's height above the road


def car_solids(xy: np.ndarray, head: np.ndarray, ground: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The cars' two boxes each (body, then cabin; car by car) as oriented boxes: centres
    (2k, 3), axes (2k, 3, 3: forward, right, up as rows) and half-extents (2k, 3), in w (m)."""
    k = len(xy)
    f = np.column_stack([head, np.zeros(k)])
    r = np.column_stack([head[:, 1], -head[:, 0], np.zeros(k)])
    u = np.tile([0.0, 0.0, 1.0], (k, 1))
    axes = np.repeat(np.stack([f, r, u], axis=1), 2, axis=0)
    body_c = np.column_stack([xy, ground + CLEARANCE_M + BODY[2] / 2])
    cabin_c = np.column_stack([xy - CABIN_BACK_M * head, ground + CLEARANCE_M + BODY[2] + CABIN[2] / 2])
    centres = np.stack([body_c, cabin_c], axis=1).reshape(-1, 3)
    half = np.tile(np.array([BODY, CABIN], dtype=float) / 2, (k, 1))
    return centres, axes, half


def car_parts(spec: TerrainSpec, tr: Traffic, t_s: float, box_xy, shading) -> list[MeshPart]:
    """The cars inside ``box_xy`` = (x0, x1, y0, y1) at ``t_s`` as one mesh part (vertex
    colours, the plain ``paint`` texture); ``shading(normals (k, 3)) -> (k, 3)`` multipliers."""
    xy, head, paint, ground = cars_in(spec, tr, t_s, box_xy)
    if not len(xy):
        return []
    body = _boxes(xy, head, BODY, ground + CLEARANCE_M)
    cabin = _boxes(xy - CABIN_BACK_M * head, head, CABIN, ground + CLEARANCE_M + BODY[2])
    V, N = (np.stack([b, c], axis=1).reshape(-1, 3) for b, c in zip(body, cabin))  # car by car: body, cabin
    n = len(_UNIT_V)
    C = np.stack([np.repeat(paint[:, None, :], n, axis=1), np.broadcast_to(GLASS, (len(xy), n, 3))], axis=1)
    C = C.reshape(-1, 3) / 255.0
    colors = np.clip(C * shading(N), 0.0, 1.0)
    faces = np.arange(len(V)).reshape(-1, 3)
    return [MeshPart("vehicles", V, faces, np.zeros((len(V), 2)), "paint", colors)]
