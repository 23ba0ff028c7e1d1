"""Cause masks: what every pixel of a frame shows, so that the truth can say which tie points
lie on things that move.

``masks/NNNNNN.png`` (8-bit grey, the sensor's pixel grid like the image and the depth; the
world at mid-exposure like the depth) holds one code per pixel:

====  ============  =============================================================
code  name          moves between exposures
====  ============  =============================================================
0     none          (nothing drawn: beyond the far plane)
1     ground        no (terrain, roads and water are one surface)
2     building      no
3     tree          when the scenario's ``[wind]`` is enabled (crowns sway)
4     vehicle       yes (``[traffic]``)
5     marker        no
====  ============  =============================================================

A dataset has masks when its world moves (``[wind]`` or ``[traffic]`` enabled). The codes
come from the renderer's mesh names (``terrain_I_J``, ``walls_I_J``, ``roofs_I_J``,
``trees_I_J``, ``vehicles``, ``marker_ID``) in a flat-colour pass of the same scene.
"""

from __future__ import annotations

NONE, GROUND, BUILDING, TREE, VEHICLE, MARKER = range(6)
NAMES = ("none", "ground", "building", "tree", "vehicle", "marker")
_PREFIX = (("terrain_", GROUND), ("walls_", BUILDING), ("roofs_", BUILDING), ("trees_", TREE),
           ("vehicles", VEHICLE), ("marker_", MARKER))  # fmt: skip


def code_of(mesh_name: str) -> int:
    """The cause code of a mesh part by its name."""
    for prefix, code in _PREFIX:
        if mesh_name.startswith(prefix):
            return code
    raise KeyError(f"mesh {mesh_name!r} has no cause code")


def wanted(scenario) -> bool:
    """True when the scenario's world moves (wind or traffic): its frames get cause masks."""
    return bool(scenario.wind.enabled or scenario.traffic.enabled)


def moving_codes(wind_enabled: bool, traffic_enabled: bool) -> tuple[int, ...]:
    """The codes of what moves between exposures in a world with that wind and traffic."""
    return tuple(c for c, on in ((TREE, wind_enabled), (VEHICLE, traffic_enabled)) if on)
