"""The world the camera sees: the procedural terrain (``terrain``: its spec and classes;
``relief``: the DEM and the tiles' meshes; ``parcels``: the land cover's parcels, roads and ponds;
``texture``: the tiles' texels; ``palette``: their colours; ``land_cover``: the aerial photographs'
statistics they follow; ``fbm``: the fractal noise they are made of), the crops' canopy (``canopy``),
buildings and trees (``objects``, ``foliage``), the surveyed markers (``markers``), the light
(``light``: sun and sky; ``shadows``: cast shadows baked into the tiles; ``moving_shadows``: the
shadows of what moves), what moves (``wind``, ``traffic``, ``water``) and what each pixel
shows (``masks``)."""
