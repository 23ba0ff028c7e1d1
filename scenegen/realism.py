"""Realism presets: the physical camera's parameters as data, with their sources.

A scenario's ``[realism]`` table names a preset and may override any field::

    [realism]
    preset = "survey"        # clean | survey | hard
    exposure_s = 0.002       # any field below, in its unit

``clean`` is the regression baseline (every physical effect off: the renderer's pinhole
image with the ``[render]`` table's Gaussian blur and noise, as before presets existed).
``survey`` is a sunny survey flight with a manual exposure chosen for the speed;
``hard`` is short of light: auto-exposure opens the exposure and raises the gain, so
motion blur and noise grow, JPEG at 80 %, strong vignetting. The signal chain that reads
these fields is :mod:`scenegen.frame`; each effect has its own module (optics,
motion_blur, image_sensor, colour, storage) and can be switched alone (the ablation).

Sources of the numbers (docs/realism/ has the tables with the reasoning):

- sensor of ``gd155000c-17mm`` (3.45 um pixels, 2456 x 2058, the Sony IMX250/IMX264
  class): EMVA 1288 sheets of cameras with these sensors give QE about 64 % (green, 525
  nm), saturation capacity 10.4-10.7 ke-, temporal dark noise 2.1-2.5 e-, dynamic range
  71-75 dB; we take 64 %, 10,500 e-, 2.3 e- (73.2 dB). Dark current, DSNU and PRNU are
  small for these sensors at room temperature (about 3 e-/s, 1 e-, 0.5 %).
- ``paper-b-vision`` (8 um pixels, 4000 x 3000): paper B names no sensor; we assume a
  CMOS sensor whose full well scales with pixel area from the above (56 ke-), with a
  higher read noise (5 e-) and QE 55 % (assumed, documented as such).
- optics: diffraction at the f-number (Airy, wavelength per colour channel), the pixel
  aperture (a box of the pitch times the fill factor; 1.0 for micro-lensed CMOS), and a
  lens blur term from a lens MTF50 (machine-vision lenses of the 17 mm / 2/3" class resolve
  about 90-120 lp/mm at the centre stopped down; we take 90 lp/mm for survey, 60 for hard).
- vignetting: the cos^4 law from the field angle, plus a lens term (a fraction of light lost
  at the image corner, 15 % survey, 40 % hard).
- lens distortion: Brown k1 for -0.3 % (17 mm machine-vision lens: data sheets give
  |distortion| below 0.5 %) and -1 % at the corner for paper B's 25 mm on a 32 x 24 mm sensor.
- light: spectral irradiance on level ground (the renderer's colours are those of level
  ground; slopes are shaded relative to it). ASTM G173 gives 1.53 W/m^2/nm at 550 nm on a
  sun-facing 37-degree tilt at AM1.5; on level ground with the sun 35-40 degrees up (a
  sunny mid-morning) the global irradiance is about 0.9 W/m^2/nm; an overcast or low-sun
  day about 0.15. Channel bandwidth 100 nm, lens transmission 0.9. At f/5.6 and 1 ms this
  puts an 18 % grey at 23 % of the IMX264's full well; the markers' matte white (0.80 in
  the lit world, :data:`scenegen.world.markers.MARKER_ALBEDO`) reaches the full well in full sun
  and clips a little, as it would on that camera; a perfect white (the clean markers' 255
  under the camera effects alone) clips more.
- auto-exposure (:mod:`scenegen.camera.exposure`): Basler's auto functions correct a fraction of
  the brightness error per frame ("gray value adjustment damping", 0.6836 by default, range
  0-0.78; docs.baslerweb.com); a survey camera triggered at 2 Hz updates once per frame, so
  the time constant is 0.5 s / -ln(1 - 0.6836) = 0.43 s.
- storage: most survey cameras write JPEG; 95 % for survey, 80 % for hard.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

PRESET_NAMES = ("clean", "survey", "hard")


@dataclass(frozen=True)
class RealismConfig:
    preset: str = "clean"  # clean | survey | hard; the values below are the preset's unless overridden
    # optics (scenegen.camera.optics)
    optics: bool = False  # point spread function: diffraction, pixel aperture, lens MTF
    f_number: float = 5.6  # aperture (f/N)
    fill_factor: float = 1.0  # pixel aperture width as a fraction of the pitch
    lens_mtf50_lp_mm: float = 90.0  # MTF50 of the lens alone (line pairs per mm on the sensor), on the axis
    lens_mtf50_corner_lp_mm: float = 0.0  # the same at the image corner (camera.optics; 0: the axis's everywhere)
    vignetting: bool = False  # cos^4 falloff and the lens term
    vignetting_lens_loss: float = 0.15  # fraction of light the lens loses at the image corner
    distortion: bool = False  # Brown distortion of the lens class (scenegen.camera.optics.LENS_DISTORTION)
    # motion (scenegen.camera.motion_blur)
    motion_blur: bool = False  # smear over the exposure from the true continuous motion
    # exposure and light (scenegen.camera.sensor)
    sensor: bool = False  # EMVA 1288 chain: photons, shot noise, dark current, read noise, FPN, ADC
    exposure: str = "manual"  # manual (exposure_s, gain_db) | auto (metered per frame)
    exposure_s: float = 0.001  # manual exposure time (s)
    gain_db: float = 0.0  # manual analogue gain above the base (dB)
    auto_target: float = 0.18  # auto: mean signal as a fraction of full scale
    auto_max_exposure_s: float = 0.004  # auto: longest exposure before the gain rises (s)
    auto_time_constant_s: float = 0.43  # auto: the controller's lag (s; camera.exposure; 0: every frame at once)
    irradiance_w_m2_nm: float = 0.9  # spectral irradiance on level ground, in band (W/m^2/nm)
    noise_terms: bool = True  # the sensor's noise (shot, dark current, read, DSNU, PRNU); false: its mean signal
    # colour (scenegen.colour)
    bayer: bool = False  # RGGB colour filter array and OpenCV demosaicing (else three full channels)
    # storage (scenegen.io.storage)
    image_format: str = "png"  # png (lossless) | jpeg
    jpeg_quality: int = 95  # JPEG quality (OpenCV's encoder, 0-100)

    @property
    def physical(self) -> bool:
        """True if any effect of the physical camera is on (else the clean look)."""
        return self.optics or self.vignetting or self.motion_blur or self.sensor or self.bayer

    @property
    def extension(self) -> str:
        return ".jpg" if self.image_format == "jpeg" else ".png"


# The presets (every field a preset sets; the rest keep the defaults above).
PRESETS: dict[str, dict] = {
    "clean": {},
    "survey": {
        "optics": True,
        "f_number": 5.6,
        "lens_mtf50_lp_mm": 90.0,
        "vignetting": True,
        "vignetting_lens_loss": 0.15,
        "distortion": True,
        "motion_blur": True,
        "sensor": True,
        "exposure": "manual",
        "exposure_s": 0.001,
        "gain_db": 0.0,
        "irradiance_w_m2_nm": 0.9,
        "bayer": True,
        "image_format": "jpeg",
        "jpeg_quality": 95,
    },
    "hard": {
        "optics": True,
        "f_number": 5.6,
        "lens_mtf50_lp_mm": 60.0,
        "vignetting": True,
        "vignetting_lens_loss": 0.4,
        "distortion": True,
        "motion_blur": True,
        "sensor": True,
        "exposure": "auto",
        "auto_target": 0.18,
        "auto_max_exposure_s": 0.004,
        "irradiance_w_m2_nm": 0.15,
        "bayer": True,
        "image_format": "jpeg",
        "jpeg_quality": 80,
    },
}

# The world's light of each preset (the scenario's [light] table; overrides win there too):
# survey, a sunny mid-morning in June at the anchor (NOAA sun); hard, a low sun of 15 degrees
# in haze (more sky light) with long shadows.
LIGHT_PRESETS: dict[str, dict] = {
    "clean": {},
    "survey": {"enabled": True, "sun": "date", "date": "2026-06-15", "local_time": "10:00", "diffuse_fraction": 0.15},
    "hard": {"enabled": True, "sun": "direct", "azimuth_deg": 110.0, "elevation_deg": 15.0, "diffuse_fraction": 0.3},
}


# The wind of each preset (the scenario's [wind] table; overrides win): survey, a light breeze
# (Beaufort 2, 1.6-3.3 m/s: "leaves rustle"), the weather survey flights are planned for;
# hard, a moderate to fresh breeze (Beaufort 4-5, 5.5-10.7 m/s: "small branches move, small
# trees begin to sway"), near the limit small survey UAVs are flown in.
WIND_PRESETS: dict[str, dict] = {
    "clean": {},
    "survey": {"enabled": True, "speed_mps": 3.0, "from_deg": 270.0},
    "hard": {"enabled": True, "speed_mps": 8.0, "from_deg": 250.0},
}


# The traffic of each preset (the scenario's [traffic] table; overrides win): survey, ordinary
# daytime traffic, 400 vehicles per hour per lane at 50 km/h (scenegen.world.traffic); hard, a busy
# road, 800 (still free-flowing, half a lane's capacity).
TRAFFIC_PRESETS: dict[str, dict] = {
    "clean": {},
    "survey": {"enabled": True, "flow_veh_h": 400.0, "speed_mps": 13.9},
    "hard": {"enabled": True, "flow_veh_h": 800.0, "speed_mps": 13.9},
}
# The water of each preset (the scenario's [water] table; overrides win): waves raised by the
# preset's wind, glinting in its sun (scenegen.world.water), on the ponds of survey and hard alike.
WATER_PRESETS = {
    "clean": {},
    "survey": {"enabled": True},
    "hard": {"enabled": True},
}
# The crowns of each preset (the scenario's [foliage] table): leaf clumps in survey and hard
# (scenegen.world.foliage); clean keeps the smooth ellipsoids.
FOLIAGE_PRESETS = {
    "clean": {},
    "survey": {"enabled": True},
    "hard": {"enabled": True},
}
# The land cover of each preset (the scenario's [land_cover] table): meadow, soil and roads
# painted to aerial photographs' statistics in survey and hard (scenegen.world.land_cover); clean keeps
# the procedural patterns.
LAND_COVER_PRESETS = {
    "clean": {},
    "survey": {"enabled": True},
    "hard": {"enabled": True},
}
# The crops' canopy of each preset (the scenario's [canopy] table): row crops standing 0.3-1 m
# above the soil in survey and hard, mid-June (scenegen.world.canopy); clean paints them on the ground.
CANOPY_PRESETS = {
    "clean": {},
    "survey": {"enabled": True},
    "hard": {"enabled": True},
}
WORLD_PRESETS = {
    "light": LIGHT_PRESETS, "wind": WIND_PRESETS, "traffic": TRAFFIC_PRESETS, "water": WATER_PRESETS,
    "foliage": FOLIAGE_PRESETS, "land_cover": LAND_COVER_PRESETS, "canopy": CANOPY_PRESETS,
}  # fmt: skip


def resolve_world(table: str, realism_table: dict | None, given: dict | None) -> dict:
    """The world table ``table`` (``"light"``, ``"wind"``, ``"traffic"``, ``"water"``, ``"foliage"``,
    ``"land_cover"``, ``"canopy"``) with the realism preset's values filled in (overrides win)."""
    name = (realism_table or {}).get("preset", "clean")
    return {**WORLD_PRESETS[table].get(name, {}), **(given or {})}


# Effects one by one, for the ablation (``uavbench ablate``): name -> the fields it switches on.
EFFECTS: dict[str, tuple[str, ...]] = {
    "light": ("light",),  # world: sun and sky shading from the geometry, no cast shadows
    "shadows": ("light", "shadows"),  # world: the same with cast shadows
    "wind": ("wind",),  # world: the crowns sway between exposures
    "traffic": ("traffic",),  # world: cars drive along the roads
    "water": ("water",),  # world: waves and the sun's glint on the ponds (the preset's sun and wind)
    "foliage": ("foliage",),  # world: crowns as leaf clumps (alone: the clean look's fixed shading)
    "land_cover": ("land_cover",),  # world: meadow, soil and roads with aerial photographs' statistics
    "canopy": ("canopy",),  # world: the row crops stand above the ground (parallax between views)
    "optics": ("optics",),
    "vignetting": ("vignetting",),
    "distortion": ("distortion",),
    "motion_blur": ("motion_blur",),
    "sensor_noise": ("sensor",),
    "bayer": ("bayer",),
    "jpeg": ("image_format",),
}


def resolve(table: dict | None) -> dict:
    """A ``[realism]`` table with its preset's values filled in (overrides win)."""
    table = dict(table or {})
    name = table.get("preset", "clean")
    if not isinstance(name, str) or name not in PRESETS:
        from .errors import ScenarioError

        raise ScenarioError(f"realism.preset: expected one of {', '.join(PRESET_NAMES)}, got {name!r}")
    return {"preset": name, **PRESETS[name], **table}


_EXPOSURE = (
    "exposure", "exposure_s", "gain_db", "auto_target", "auto_max_exposure_s", "auto_time_constant_s",
    "irradiance_w_m2_nm",
)  # fmt: skip

# The preset's parameters that come with each camera effect when it is switched on alone
# (the exposure decides both the noise and the smear).
EFFECT_PARAMS: dict[str, tuple[str, ...]] = {
    "optics": ("f_number", "fill_factor", "lens_mtf50_lp_mm", "lens_mtf50_corner_lp_mm"),
    "vignetting": ("vignetting_lens_loss",),
    "distortion": (),
    "motion_blur": _EXPOSURE,
    "sensor_noise": _EXPOSURE,
    "bayer": (),
    "jpeg": ("jpeg_quality",),
}


def look_tables(preset: str) -> dict:
    """The scenario tables ``{"realism": ..., "light": ..., ...}`` of the whole look ``preset``:
    every ``[realism]`` field given and each world effect switched on or off as the look has
    it, so that a scenario with its own ``[realism]`` table (paper-b-figure8-clean's JPEG storage)
    extended by them gets the look itself, as :func:`effect_alone`'s tables do."""
    tables = {"realism": {**asdict(RealismConfig()), **resolve({"preset": preset})}}
    for k, presets in WORLD_PRESETS.items():
        tables[k] = {"enabled": False, **presets[preset]}
    return tables


def effect_alone(preset: str, effect: str) -> dict:
    """The scenario tables ``{"realism": ..., "light": ..., "wind": ..., "traffic": ..., "water": ...,
    "foliage": ..., "land_cover": ..., "canopy": ...}`` of the clean look with one effect of
    ``preset`` switched on, with the preset's parameters for it (:data:`EFFECT_PARAMS`; the sun
    comes with light and shadows, the wind's speed with wind, and water takes the preset's sun
    and wind for its glint and waves without their other effects)."""
    world = look_tables("clean")  # every world effect off
    out, full = world.pop("realism"), look_tables(preset)["realism"]
    if effect in EFFECT_PARAMS:
        for f in EFFECTS[effect] + EFFECT_PARAMS[effect]:
            out[f] = full[f]
    elif effect in ("light", "shadows"):
        world["light"] = {**LIGHT_PRESETS[preset], "shadows": effect == "shadows"}
    elif effect in WORLD_PRESETS:
        world[effect] = dict(WORLD_PRESETS[effect][preset])
        if effect == "water":  # the glint's sun and the waves' wind, without their other effects
            world["light"] = {**LIGHT_PRESETS[preset], "enabled": False}
            world["wind"] = {**WIND_PRESETS[preset], "enabled": False}
    else:
        raise KeyError(effect)
    out["preset"] = "clean"
    return {"realism": out, **world}


# Parts of an effect that a leave-one-out row can take away alone (``--without``; not an
# effect of their own: alone, each is its whole effect's row): name -> the realism field
# switched off.
PARTS: dict[str, str] = {
    "noise": "noise_terms",  # sensor_noise's noise terms; the EMVA chain's exposure, gain and ADC kept
}


def effect_removed(preset: str, effect: str) -> dict:
    """The scenario tables of the whole look ``preset`` (:func:`look_tables`) with one effect
    switched off, as the clean look has it: a camera effect's fields take the clean look's
    values (its clean stand-in, where it has one, takes its place: ``optics`` the Gaussian blur,
    ``sensor_noise`` the constant noise, ``jpeg`` PNG storage); ``light`` leaves the world
    unlit (and so unshadowed), ``shadows`` lit without cast shadows, any other world effect is
    disabled; a part of an effect (:data:`PARTS`: ``noise``) has its one field switched off.
    The leave-one-out rows of the ablation: what the look loses without it."""
    tables, clean = look_tables(preset), look_tables("clean")
    if effect in PARTS:
        tables["realism"][PARTS[effect]] = False
    elif effect in EFFECT_PARAMS:
        for f in EFFECTS[effect]:
            tables["realism"][f] = clean["realism"][f]
    elif effect == "shadows":
        tables["light"]["shadows"] = False
    elif effect in WORLD_PRESETS:
        tables[effect]["enabled"] = False
    else:
        raise KeyError(effect)
    return tables
