"""The world the camera sees: the procedural terrain and its land cover (``terrain``,
``land_cover``, ``fbm``: the fractal noise they are made of), the crops' canopy (``canopy``),
buildings and trees (``objects``, ``foliage``), the surveyed markers (``markers``), the light
(``light``: sun and sky; ``shadows``: cast shadows baked into the tiles; ``moving_shadows``: the
shadows of what moves), what moves (``wind``, ``traffic``, ``water``) and what each pixel
shows (``masks``)."""
