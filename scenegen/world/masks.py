"""Cause masks: what every pixel of a frame shows, so that the truth can say which tie points
lie on things that move.

``masks/NNNNNN.png`` (8-bit grey, the sensor's pixel grid like the image and the depth; the
world at mid-exposure like the depth) holds one code per pixel:

====  ==============  ===========================================================
code  name            moves between exposures
====  ==============  ===========================================================
0     none            (nothing drawn: beyond the far plane)
1     ground          no (terrain, roads and water are one surface)
2     building        no
3     tree            when the scenario's ``[wind]`` is enabled (crowns sway)
4     vehicle         yes (``[traffic]``)
5     marker          no
6     water           when the scenario's ``[water]`` is enabled (waves, sun glint)
7     vehicle_shadow  yes (``[traffic]`` in a lit world with shadows: a car's shadow on the
                      ground or a marker, :mod:`scenegen.world.moving_shadows`)
====  ==============  ===========================================================

A dataset has masks when its world moves (``[wind]``, ``[traffic]`` or ``[water]`` enabled). The
codes come from the renderer's mesh names (``terrain_I_J``, ``walls_I_J``, ``roofs_I_J``,
``trees_I_J``, ``vehicles``, ``marker_ID``) in a flat-colour pass of the same scene; water is
ground whose texture is water (:func:`scenegen.world.water.in_view`), marked only where the ponds have
waves (with ``[water]`` off it stays ground: still and unlit by the sun's glint); a car's shadow
is ground, water or marker in a car's shadow at the exposure (:mod:`scenegen.world.moving_shadows`).
"""

from __future__ import annotations

NONE, GROUND, BUILDING, TREE, VEHICLE, MARKER, WATER, VEHICLE_SHADOW = range(8)
NAMES = ("none", "ground", "building", "tree", "vehicle", "marker", "water", "vehicle_shadow")
_PREFIX = (("terrain_", GROUND), ("walls_", BUILDING), ("roofs_", BUILDING), ("trees_", TREE),
           ("vehicles", VEHICLE), ("marker_", MARKER))  # fmt: skip


def code_of(mesh_name: str) -> int:
    """The cause code of a mesh part by its name."""
    for prefix, code in _PREFIX:
        if mesh_name.startswith(prefix):
            return code
    raise KeyError(f"mesh {mesh_name!r} has no cause code")


def wanted(scenario) -> bool:
    """True when the scenario's world moves (wind, traffic or waves): its frames get cause masks."""
    return bool(scenario.wind.enabled or scenario.traffic.enabled or scenario.water.enabled)


def moving_codes(wind_enabled: bool, traffic_enabled: bool, water_enabled: bool = False) -> tuple[int, ...]:
    """The codes of what moves between exposures in a world with that wind, traffic and water."""
    moves = ((TREE, wind_enabled), (VEHICLE, traffic_enabled), (WATER, water_enabled),
             (VEHICLE_SHADOW, traffic_enabled))  # fmt: skip
    return tuple(c for c, on in moves if on)
