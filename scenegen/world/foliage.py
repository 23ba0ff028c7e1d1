"""Leaf clumps: a tree crown as a cluster of foliage clumps, not one smooth ellipsoid.

Broadleaf and most conifer crowns are not solid: their leaves sit in clusters at the ends
of the branches, with gaps and deep shade between them (the foliage clumping that
canopy radiative-transfer models carry as a clumping index, 0.5-0.9 for forest stands;
Chen and Black 1992, Nilson 1971). From above, a crown is a bumpy outline of sunlit
clusters over dark hollows, and what a camera sees of it changes with the view: one
cluster hides another from one side and not from the other. That is what the clean
look's smooth ellipsoid (:func:`scenegen.world.objects.tree_crowns`) cannot show.

Model: each crown's ellipsoid envelope (horizontal semi-axis ``R``, vertical ``R_z``)
holds a core ellipsoid of 0.6 ``R`` x 0.6 ``R_z`` (the inner crown, where branches and old
leaves fill it) and :data:`CLUMPS_PER_CROWN` outer clumps, spheroids of horizontal radius
0.30-0.45 ``R`` (0.5-1.5 m on paper A's trees of ``R`` 1.6-3.4 m: a branch's cluster) and
vertical radius 0.8 of that, centred at 0.55-0.75 of the envelope in seeded directions
(from the tree's lattice index: the same crown in every tile, frame and worker). The
clumps stay inside the envelope grown by a clump's radius, so the crown's size, and its
objects' margin, barely change.

Everything that treats crowns treats the clumps as they are drawn: the mesh
(:func:`scenegen.world.objects.trees` with ``clumps``), the cast shadows onto the ground and
onto the other clumps (:func:`scenegen.world.shadows.crowns_block` on the clump ellipsoids:
exact ray-quadric tests, so a clump in the shade of another is dark, the self-shading),
and the wind (a clump sways with its tree's stem). Depth, masks and tie-point truth come
from the rendered mesh as ever.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .fbm import hash_unit

CLUMPS_PER_CROWN = 12  # outer foliage clumps per crown (plus the core)
CORE_SCALE = 0.6  # the core ellipsoid's semi-axes as a fraction of the envelope's
CLUMP_RADIUS = (0.30, 0.45)  # outer clump's horizontal radius as a fraction of the crown's R (range)
CLUMP_FLATNESS = 0.8  # outer clump's vertical radius over its horizontal one
CLUMP_DEPTH = (0.55, 0.75)  # outer clump centre's distance from the crown centre, fraction of the envelope


@dataclass(frozen=True)
class Clumps:
    """The foliage clumps of a set of crowns: ellipsoids with a vertical axis, (m,) arrays."""

    crown: np.ndarray  # index of the crown each clump belongs to (into the crowns given)
    x: np.ndarray  # centre in w (m)
    y: np.ndarray
    z: np.ndarray
    radius: np.ndarray  # horizontal semi-axis (m)
    rz: np.ndarray  # vertical semi-axis (m)
    spin: np.ndarray  # turn of the clump's mesh about its vertical axis (rad)

    def __len__(self):
        return len(self.x)


def clumps(crowns, salt: int) -> Clumps:
    """The clumps of ``crowns`` (:class:`scenegen.world.objects.Crowns`), seeded by each tree's
    lattice index and ``salt``: every crown's core, then :data:`CLUMPS_PER_CROWN` outer
    clumps per crown, crown by crown."""
    n, k = len(crowns), CLUMPS_PER_CROWN
    A = np.repeat(np.asarray(crowns.A), k)
    B = np.repeat(np.asarray(crowns.B), k)
    slot = np.tile(np.arange(k), n)
    # per clump: a direction uniform on the sphere, a depth and a size (hashes of the tree and slot)
    h = [hash_unit(A * 64 + slot, B, salt + m) for m in range(5)]
    cos_t = 2.0 * h[0] - 1.0
    sin_t = np.sqrt(np.clip(1.0 - cos_t * cos_t, 0.0, None))
    phi = 2.0 * np.pi * h[1]
    depth = CLUMP_DEPTH[0] + (CLUMP_DEPTH[1] - CLUMP_DEPTH[0]) * h[2]
    R = np.repeat(np.asarray(crowns.radius, float), k)
    Rz = np.repeat(np.asarray(crowns.rz, float), k)
    r = R * (CLUMP_RADIUS[0] + (CLUMP_RADIUS[1] - CLUMP_RADIUS[0]) * h[3])
    ox = depth * R * sin_t * np.cos(phi)
    oy = depth * R * sin_t * np.sin(phi)
    oz = depth * Rz * cos_t
    cx, cy, cz = (np.repeat(np.asarray(v, float), k) for v in (crowns.x, crowns.y, crowns.z))
    idx = np.arange(n)
    outer = np.repeat(idx, k)
    return Clumps(
        np.concatenate([idx, outer]),
        np.concatenate([np.asarray(crowns.x, float), cx + ox]),
        np.concatenate([np.asarray(crowns.y, float), cy + oy]),
        np.concatenate([np.asarray(crowns.z, float), cz + oz]),
        np.concatenate([CORE_SCALE * np.asarray(crowns.radius, float), r]),
        np.concatenate([CORE_SCALE * np.asarray(crowns.rz, float), CLUMP_FLATNESS * r]),
        2.0 * np.pi * np.concatenate([hash_unit(np.asarray(crowns.A), np.asarray(crowns.B), salt + 5), h[4]]),
    )
