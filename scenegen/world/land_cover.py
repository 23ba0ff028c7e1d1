"""The land cover painted to the statistics of aerial photographs (``[land_cover]``: survey, hard).

The clean look's textures (:func:`scenegen.world.texture.tile_texture`) are procedural patterns
with more contrast at SIFT's scales than a photograph has (docs/realism/world.md "The land cover").
With ``[land_cover] enabled``, the classes that a set of real UAV photographs shows are
painted again to the statistics measured on those photographs
(``python -m benchmarks.studies.aerial_stats``; regions in
``benchmarks/studies/aerial_regions.toml``):

| class | imitates | RMS contrast in 64-texel windows (linear luminance) |
| --- | --- | --- |
| meadow | mown grass, as the photographs' lawns (no flowers) | 0.050 (1,568 windows) |
| soil | bare soil | 0.144 (24 windows) |
| roads | asphalt (the lines kept) | 0.035 (132 windows) |

The photographs: 11 nadir frames of OpenDroneMap-ja/odm_data_snowpeak (a senseFly eBee with a
Canon IXUS 125 HS, about 3.1 cm GSD from cars and parking bays, 12 July 2014, 08:25 local).
The GSD is the clean textures' texel (3 cm), so the windows cover the same ground.

Each repainted class keeps its albedo colour and per-parcel variation and is modulated in
linear light by ``exp(c F / F_WINDOW_STD)``: ``F`` is a sum of value-noise octaves of equal
amplitude with cells from 1 texel to 2^10 texels (3 cm to 30 m at 3 cm), each shifted by a
hashed fraction of its cell so the lattices do not line up. Equal variance per octave is a
power spectrum ``P(f) ~ f^-2``, the scale invariance of photographs of natural scenes (Field
1987; van der Schaaf and van Hateren 1996: 1.88 +- 0.43); the photographs' lawns measure 1.86
between 4 and 32 px, ``F`` 2.09. ``F_WINDOW_STD`` is the median standard deviation of ``F`` inside
64-texel windows, so that ``c`` is the contrast a window has; the exponential (log-luminance
scale-free, as photographs' is nearer than their luminance) keeps that contrast whatever the
window's level, which the larger octaves move by about ``c`` again between windows.

Not repainted, for want of a photograph of them in the set: crops (the set's only row field
is hay in windrows, 0.18), the forest floor under crowns, the urban class's concrete slabs,
the hedges and the water's body colour (its waves are ``[water]``'s).
"""

from __future__ import annotations

import numpy as np

from ..colour import linear_from_srgb_float, srgb_from_linear_float
from .fbm import hash_unit, value_noise_grid

MEADOW_CONTRAST = 0.050  # mown grass: RMS contrast of linear luminance in 64-texel windows
SOIL_CONTRAST = 0.144  # bare soil
ASPHALT_CONTRAST = 0.035  # the roads' asphalt
OCTAVES = 11  # cells 1, 2, 4, ... 1024 texels
# median std of scale_free() in 64-texel windows (0.099-0.102 over 36 tiles; tests/test_land_cover.py)
F_WINDOW_STD = 0.100


def scale_free(xs, ys, texel_m: float, salt: int) -> np.ndarray:
    """Equal-variance octaves of value noise on the grid ``ys (rows) x xs (cols)`` (m),
    shape ``(len(ys), len(xs))``: cells ``texel_m 2^o`` for ``o < OCTAVES``, each octave in
    [-1, 1] shifted by a hashed fraction of its cell; the sum divided by ``OCTAVES``."""
    xs, ys = np.asarray(xs, dtype=float), np.asarray(ys, dtype=float)
    out = np.zeros((len(ys), len(xs)))
    for o in range(OCTAVES):
        cell = texel_m * 2.0**o
        dx, dy = (float(hash_unit(o, k, salt)) * cell for k in (0, 1))
        out += value_noise_grid(xs + dx, ys + dy, cell, salt * 131 + o)
    return out / OCTAVES


def modulate(srgb, field_sel: np.ndarray, contrast: float) -> np.ndarray:
    """sRGB-coded colours ``srgb`` ((3,) or (n, 3), 0-255 floats) with their linear values
    multiplied by ``exp(contrast F / F_WINDOW_STD)`` (``F``: :func:`scale_free` at the n texels,
    ``field_sel`` (n,)), coded again: (n, 3) floats in [0, 255]."""
    lin = linear_from_srgb_float(np.asarray(srgb, dtype=np.float32))
    gain = np.exp((contrast / F_WINDOW_STD) * np.asarray(field_sel, dtype=np.float32))
    return srgb_from_linear_float(lin * gain[:, None]).astype(float)
