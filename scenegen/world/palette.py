"""The terrain's colours as data: each surface's base sRGB colour (0-255, before the light) and how
much its texture's noise layers modulate it (:func:`scenegen.world.texture.tile_texture`).

``big``, ``mid`` and ``det`` weight the coarse (9 m), middle (1.2 m) and fine (2-10 texel)
noise layers of a texel: its colour is ``rgb * (1 + big * n_big + mid * n_mid + det * detail)``,
then the parcel's own jitter where the surface has one. Under ``[land_cover]`` the meadow, soil and
asphalt take their base colour here and their texture from aerial photographs' statistics
(:mod:`scenegen.world.land_cover`). These are the clean look's colours, as the texture has drawn
them since the first renders. Moving them here changed no byte. The survey look's realism comes
from the light, the camera chain and the land cover's statistics, not from these numbers.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Paint:
    """A surface's base colour (sRGB 0-255, floats) and its noise layers' weights."""

    rgb: tuple[float, float, float]
    big: float = 0.0
    mid: float = 0.0
    det: float = 1.0
    grain: float = 0.0  # the texel-scale grain's weight (the road paint's only layer)


PAINTS: dict[str, Paint] = {
    "water": Paint((38.0, 66.0, 84.0), big=0.03, det=0.04),
    "crop_soil": Paint((122.0, 98.0, 72.0), mid=0.1, det=1.1),  # between the rows
    "crop_plants": Paint((72.0, 112.0, 44.0), mid=0.2, det=1.3),
    "meadow": Paint((96.0, 124.0, 62.0), big=0.18, mid=0.2, det=1.0),
    "meadow_flowers": Paint((205.0, 195.0, 120.0)),  # drawn flat over the meadow
    "soil": Paint((142.0, 116.0, 86.0), big=0.15, mid=0.25, det=1.2),
    "soil_stones": Paint((190.0, 185.0, 175.0)),  # drawn flat over the soil
    "forest_floor": Paint((46.0, 58.0, 32.0), mid=0.35, det=1.4),
    "concrete": Paint((132.0, 129.0, 122.0), mid=0.1, det=1.0),  # urban slabs, joints and stains besides
    "hedge": Paint((44.0, 68.0, 34.0), mid=0.35, det=1.1),
    "asphalt": Paint((78.0, 78.0, 82.0), mid=0.05, det=0.4),
    "road_paint": Paint((225.0, 225.0, 220.0), det=0.0, grain=0.03),  # edge and centre lines
}
