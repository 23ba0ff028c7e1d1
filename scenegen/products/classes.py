"""The class codes of the truth products: the ASPRS standard point classes of LAS 1.4 (R15,
table 17), used by the class raster and the point cloud alike.

====  ===============  =====================================================================
code  ASPRS name       what of the world
====  ===============  =====================================================================
0     never classified  (the class raster's nodata: outside the block)
2     ground           terrain: meadow, soil, the crops' bare ground, forest floor, urban ground
3     low vegetation   the crops' canopy (where a parcel's plants stand above the ground)
5     high vegetation  the trees' crowns
6     building         roofs and walls
9     water            the ponds (at rest)
11    road surface     the roads' asphalt
64    (user: marker)   a survey marker's plate (LAS 1.4 leaves 64-255 to the user)
====  ===============  =====================================================================

The land-cover raster carries the terrain's own parcel classes instead
(:data:`scenegen.world.terrain.CLASS_NAMES`: water, crop, meadow, soil, forest, urban; 255 is its
nodata), so a product's error can be split both ways: by what the surface is and by the parcel
it stands on.
"""

from __future__ import annotations

NEVER_CLASSIFIED, GROUND, LOW_VEGETATION, HIGH_VEGETATION, BUILDING, WATER, ROAD, MARKER = 0, 2, 3, 5, 6, 9, 11, 64
NAMES = {GROUND: "ground", LOW_VEGETATION: "low vegetation", HIGH_VEGETATION: "high vegetation",
         BUILDING: "building", WATER: "water", ROAD: "road", MARKER: "marker"}  # fmt: skip
LAND_COVER_NODATA = 255
