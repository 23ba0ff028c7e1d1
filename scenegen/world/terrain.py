"""Procedural terrain: its specification and land-cover classes. The terrain's parts are
:mod:`.relief` (the DEM and the tiles' meshes), :mod:`.parcels` (the land-cover parcels, roads and
ponds) and :mod:`.texture` (the tiles' texture with detail at the GSD, and the crops' canopy).

Everything is a pure function of map coordinates (frame w, metres) and the scenario
seed (:mod:`scenegen.world.fbm`), evaluated per tile on demand, so a block of any size
fits in memory and tiles are seamless. A tile ``(i, j)`` covers
``x in [i S, (i+1) S]``, ``y in [j S, (j+1) S]`` with ``S = tile_texels * texel_m``;
its mesh has ``dem_cells + 1`` vertices a side and its texture ``tile_texels`` texels
a side, stored in image orientation (row 0 is the north edge).
"""

from __future__ import annotations

from dataclasses import dataclass

WATER, CROP, MEADOW, SOIL, FOREST, URBAN = range(6)
CLASS_NAMES = ("water", "crop", "meadow", "soil", "forest", "urban")


@dataclass(frozen=True)
class TerrainSpec:
    seed: int  # scenario seed (the terrain's own salt is derived from it)
    texel_m: float  # texture texel size on the ground (m); <= the flight's GSD
    tile_texels: int = 1024  # texels along a tile side
    dem_cells: int = 32  # DEM cells along a tile side (mesh resolution)
    relief_m: float = 30.0  # amplitude of the large-scale relief (m)
    relief_cell_m: float = 400.0  # wavelength of the largest relief octave (m)
    field_cell_m: float = 70.0  # mean size of a land-cover parcel (m)
    class_weights: tuple[float, ...] = (0.04, 0.34, 0.2, 0.1, 0.17, 0.15)  # per class
    road_count: int = 3  # straight roads through the block
    road_extent_m: float = 500.0  # roads cross within this distance of the origin (m)
    land_cover: bool = False  # meadow, soil and roads painted to aerial photographs' statistics (land_cover)

    @property
    def tile_m(self) -> float:
        return self.tile_texels * self.texel_m


def salt(spec: TerrainSpec, k: int) -> int:
    """The seed of the terrain's random draw ``k`` (each part of it has its own)."""
    return (spec.seed * 1_000_003 + k) & 0x7FFFFFFFFFFFFFFF
