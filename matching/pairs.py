"""Image pairs from the measured exterior orientation: predicted footprint overlap.

Footprints are the image borders cut with a horizontal plane (frame w) through the
*measured* projection centres and attitudes, never the truth.
"""

from __future__ import annotations

import numpy as np

from scenegen.geometry.camera import Camera, rays_c


def footprint(cam: Camera, C_wc, pos_w, ground_m: float, samples: int = 4) -> np.ndarray:
    """Ground polygon (k, 2) of one image on the plane z = ground_m, counter-clockwise."""
    w, h = cam.width_px - 1, cam.height_px - 1
    t = np.linspace(0, 1, samples, endpoint=False)
    border = np.concatenate(
        [
            np.column_stack([t * w, np.zeros_like(t)]),
            np.column_stack([np.full_like(t, w), t * h]),
            np.column_stack([w - t * w, np.full_like(t, h)]),
            np.column_stack([np.zeros_like(t), h - t * h]),
        ]
    )
    d = rays_c(cam, border) @ np.asarray(C_wc).T
    s = (ground_m - pos_w[2]) / np.where(d[:, 2] < -1e-6, d[:, 2], -1e-6)
    poly = pos_w[:2] + s[:, None] * d[:, :2]
    area2 = np.sum(poly[:, 0] * np.roll(poly[:, 1], -1) - np.roll(poly[:, 0], -1) * poly[:, 1])
    return poly if area2 > 0 else poly[::-1]


def polygon_area(p: np.ndarray) -> float:
    if len(p) < 3:
        return 0.0
    return 0.5 * abs(float(np.sum(p[:, 0] * np.roll(p[:, 1], -1) - np.roll(p[:, 0], -1) * p[:, 1])))


def clip_convex(subject: np.ndarray, clip: np.ndarray) -> np.ndarray:
    """Sutherland-Hodgman: ``subject`` clipped by the convex counter-clockwise ``clip``."""
    out = subject
    for i in range(len(clip)):
        a, b = clip[i], clip[(i + 1) % len(clip)]
        if len(out) == 0:
            break
        inp, out = out, []
        ex, ey = b[0] - a[0], b[1] - a[1]
        for j in range(len(inp)):
            p, q = inp[j], inp[(j + 1) % len(inp)]
            sp = ex * (p[1] - a[1]) - ey * (p[0] - a[0])  # > 0: left of the edge a -> b (inside)
            sq = ex * (q[1] - a[1]) - ey * (q[0] - a[0])
            if sp >= 0:
                out.append(p)
            if (sp >= 0) != (sq >= 0):
                t = sp / (sp - sq)
                out.append(p + t * (q - p))
        out = np.array(out).reshape(-1, 2)
    return np.asarray(out).reshape(-1, 2)


def overlap(pa: np.ndarray, pb: np.ndarray) -> float:
    """Intersection area over the smaller footprint's area."""
    inter = polygon_area(clip_convex(pa, pb))
    return inter / max(min(polygon_area(pa), polygon_area(pb)), 1e-12)


def select_pairs(
    cam: Camera, C_wc, pos_w, strip, ground_m: float, min_overlap: float, neighbours: int, cross_neighbours: int
) -> list[tuple[int, int, float]]:
    """Pairs ``(i, j, overlap)`` with i < j: for every image its ``neighbours`` largest
    overlaps within its strip and ``cross_neighbours`` with other strips, all at least
    ``min_overlap``."""
    n = len(pos_w)
    polys = [footprint(cam, C_wc[k], pos_w[k], ground_m) for k in range(n)]
    centre = np.array([p.mean(axis=0) for p in polys])
    radius = np.array([np.max(np.linalg.norm(p - c, axis=1)) for p, c in zip(polys, centre)])
    chosen = {}
    for i in range(n):
        dist = np.linalg.norm(centre - centre[i], axis=1)
        cand = np.nonzero((dist < radius + radius[i]) & (np.arange(n) != i))[0]
        scored = [(overlap(polys[i], polys[j]), j) for j in cand]
        scored = [(o, j) for o, j in scored if o >= min_overlap]
        same = sorted([(o, j) for o, j in scored if strip[j] == strip[i]], reverse=True)[:neighbours]
        other = sorted([(o, j) for o, j in scored if strip[j] != strip[i]], reverse=True)[:cross_neighbours]
        for o, j in same + other:
            key = (min(i, j), max(i, j))
            chosen[key] = max(chosen.get(key, 0.0), o)
    return [(a, b, o) for (a, b), o in sorted(chosen.items())]
