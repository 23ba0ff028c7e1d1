"""Scenario configuration: frozen dataclasses loaded from TOML, unknown keys rejected.

A scenario is a name (one of :func:`named`) or a TOML file. A file may start from a
named scenario with ``extends = "NAME"`` and override any field; every field not given
keeps its default. Each field's unit is in its comment and in its name.
"""

import contextlib
import dataclasses
import math
import os
import tomllib
import typing
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

from .errors import ScenarioError
from .realism import PRESET_NAMES, RealismConfig, resolve, resolve_world


@dataclass(frozen=True)
class AnchorConfig:
    lat_deg: float = 37.5838  # geodetic latitude of the map origin (deg, WGS-84)
    lon_deg: float = 127.0587  # longitude (deg)
    h_m: float = 40.0  # ellipsoidal height of the map datum (m)
    epsg: int = 0  # the dataset's projected CRS; 0: the anchor's WGS-84 UTM zone (scenegen.survey.projection)
    geoid_undulation_m: float = 0.0  # geoid above the ellipsoid at the block (m): EXIF altitude = h - this


@dataclass(frozen=True)
class CameraConfig:
    preset: str = "gd155000c-17mm"  # gd155000c-17mm | paper-b-vision
    downscale: float = 1.0  # >= 1: fewer pixels, same field of view
    k1: float = 0.0  # Brown distortion on normalised coordinates (OpenCV model)
    k2: float = 0.0
    p1: float = 0.0
    p2: float = 0.0
    mount: str = "nadir"  # nadir | forward (see scenegen.geometry.axes.MOUNTS)
    lever_arm_m: tuple[float, float, float] = (
        0.0,
        0.0,
        0.0,
    )  # camera centre in body FRD (m), as the rig's owner knows it
    # the rig as it is, against what its owner is told (docs/calibration.md); all zero: told = true
    focal_error_um: float = 0.0  # true principal distance minus the nominal (um)
    pp_error_um: tuple[float, float] = (0.0, 0.0)  # true principal point minus the nominal, sensor x right, y down (um)
    k1_error: float = 0.0  # true Brown coefficients minus the nominal k1, k2, p1, p2 (OpenCV model)
    k2_error: float = 0.0
    p1_error: float = 0.0
    p2_error: float = 0.0
    boresight_deg: tuple[float, float, float] = (
        0.0,
        0.0,
        0.0,
    )  # the camera turned off its mount about its x, y, z (deg)
    lever_arm_error_m: tuple[float, float, float] = (0.0, 0.0, 0.0)  # true lever arm minus lever_arm_m, body FRD (m)
    certificate_sigma_px: float = 0.0  # > 0: the true lens also drawn around the nominal by its certificate (px)
    shutter: str = "global"  # global | rolling: lines exposed one after another (scenegen.camera.shutter)
    readout_ms: float = 0.0  # rolling: first line to last (ms); 0: readout_camera's measured time
    readout_camera: str = ""  # rolling: a camera of scenegen.camera.shutter.READOUT_MS (e.g. dji-fc6310)
    readout: str = "top-down"  # rolling: which line is read first: top-down | bottom-up | left-right | right-left
    metadata: bool = True  # EXIF and XMP in every image, from the measured EO (scenegen.survey; docs/survey.md)
    make: str = "uavbench"  # EXIF Make
    model: str = ""  # EXIF Model; empty: the camera preset's name


@dataclass(frozen=True)
class FlightConfig:
    kind: str = "strips"  # strips | figure8
    altitude_m: float = 200.0  # above the map datum (m)
    speed_mps: float = 10.0  # ground speed (m/s)
    frame_rate_hz: float = 2.0  # exposures per second (Hz)
    azimuth_deg: float = 90.0  # heading of the first strip / of the figure-eight axis (deg from north)
    ramp_m: float = 10.0  # clothoid length into and out of every turn (m)
    wobble_deg: tuple[float, float, float] = (0.5, 0.5, 0.3)  # roll, pitch, yaw wobble amplitude (deg)
    wobble_hz: tuple[float, float, float] = (0.13, 0.11, 0.07)  # wobble frequencies (Hz)
    strip_count: int = 1  # strips: number of parallel strips
    strip_length_m: float = 800.0  # strips: ground length each strip's footprints cover (m)
    sidelap: float = 0.2  # strips: side overlap between neighbouring strips (fraction)
    turn_radius_m: float = 25.0  # strips: radius of the U-turns (m)
    run_in_m: float = 30.0  # strips: straight flight before the first and after the last exposure (m)
    cross_strip: bool = False  # strips: one more strip across the block's middle, flown last (scenegen.flight.flights)
    oblique_strip_deg: float = 0.0  # strips: one more strip, parallel, its camera rolled this much toward the block
    radius_m: float = 150.0  # figure8: loop radius (m)
    laps: int = 1  # figure8: number of laps


@dataclass(frozen=True)
class TerrainConfig:
    texel_m: float = 0.03  # texture texel on the ground (m); keep it <= the GSD
    tile_texels: int = 1024  # texels along a tile side
    dem_cells: int = 32  # DEM cells along a tile side
    relief_m: float = 30.0  # amplitude of the relief (m)
    relief_cell_m: float = 400.0  # longest relief wavelength (m)
    field_cell_m: float = 70.0  # mean land-cover parcel size (m)
    class_weights: tuple[float, float, float, float, float, float] = (0.04, 0.34, 0.2, 0.1, 0.17, 0.15)
    # ^ relative frequency of water, crop, meadow, bare soil, forest, urban parcels
    road_count: int = 3  # straight roads crossing the block


@dataclass(frozen=True)
class MarkerConfig:
    placement: str = "grid"  # grid | path | none
    dictionary: str = "DICT_4X4_250"  # OpenCV ArUco dictionary
    side_m: float = 0.0  # black-border side (m); 0: 45 pixels at the flight altitude
    spacing_m: float = 60.0  # grid spacing, or mean spacing along the path (m)
    lateral_m: float = 40.0  # path: largest offset from the ground track (m)
    checkpoints: str = "alternate"  # which markers are checkpoints, never given to a pipeline: alternate | none | all


@dataclass(frozen=True)
class SensorConfig:
    eo_position_sigma_m: float = 2.25  # GPS/IMU EO position error per axis (m, 1 sigma)
    eo_attitude_sigma_deg: float = 2.0  # GPS/IMU EO error per angle omega, phi, kappa (deg)
    eo_correlation_s: float = 0.0  # 0: independent per image; > 0: Gauss-Markov time constant (s)
    gps_rate_hz: float = 4.0  # GPS fixes per second (Hz)
    gps_position_sigma_m: float = 2.25  # GPS position error per axis (m)
    gps_velocity_sigma_mps: float = 0.1  # GPS velocity error per axis (m/s)
    imu_rate_hz: float = 100.0  # IMU samples per second (Hz)
    accel_bias_mg: float = 5.0  # accelerometer bias, per axis (milli-g, 1 sigma random constant)
    accel_vrw_mps_rthr: float = 0.1  # velocity random walk (m/s/sqrt(h))
    gyro_bias_dph: float = 100.0  # gyro bias, per axis (deg/h, 1 sigma random constant)
    gyro_arw_deg_rthr: float = 0.5  # angle random walk (deg/sqrt(h))
    align_sigma_deg: tuple[float, float, float] = (0.1, 0.1, 5.0)  # initial roll, pitch, yaw error (deg)
    trigger_latency_ms: float = 0.0  # mid-exposure after the autopilot's stamp, mean (ms; docs/clocks.md)
    trigger_jitter_ms: float = 0.0  # its standard deviation, drawn per exposure (ms)
    camera_clock_offset_ms: float = 0.0  # the camera's clock minus GNSS time (ms): the EXIF DateTimeOriginal's
    gnss_mode: str = (
        ""  # "": paper A's EO errors (eo_position_sigma_m) | single | rtk-float | rtk-fixed | ppk (docs/gnss.md)
    )
    gnss_baseline_km: float = 1.0  # rover to base station (the modes' ppm terms)
    gnss_fix_loss_per_h: float = 0.0  # rtk-fixed, ppk: how often the fix is lost, falling back to float (per hour)
    gnss_float_s: float = 30.0  # mean time until the fix is regained (s)


@dataclass(frozen=True)
class RenderConfig:
    image_format: str = "png"  # png (lossless 8-bit RGB)
    depth: bool = True  # write depth/NNNNNN.exr (needed for tie-point truth; not for navigation)
    depth_compression: str = "zip"  # zip (any OpenEXR reader) | htj2k (lossless, ~3x smaller; OpenEXR >= 3.4 reads it)
    blur_sigma_px: float = 0.0  # optical blur, Gaussian sigma (px)
    noise_sigma_dn: float = 0.0  # sensor noise, Gaussian sigma (8-bit digital numbers)
    workers: int = 0  # render processes; 0: one per core


@dataclass(frozen=True)
class LightConfig:
    enabled: bool = False  # shade from the sun and sky with cast shadows (else the clean look's fixed hillshade)
    sun: str = "date"  # date: from date, local time and the anchor (NOAA) | direct: azimuth_deg, elevation_deg
    date: str = "2026-06-15"  # local date of the flight (YYYY-MM-DD)
    local_time: str = "10:00"  # local time of the flight's middle (HH:MM)
    utc_offset_h: float = 9.0  # local time zone (h east of UTC; the paper scenarios' anchor is in Korea)
    azimuth_deg: float = 135.0  # direct: the sun's azimuth (deg clockwise from north)
    elevation_deg: float = 45.0  # direct: the sun's elevation (deg)
    diffuse_fraction: float = 0.15  # the sky's share of the irradiance on level ground (cloud cover: towards 1)
    shadows: bool = True  # cast shadows from crowns, buildings and relief


@dataclass(frozen=True)
class WindConfig:
    enabled: bool = False  # the tree crowns sway between exposures (scenegen.world.wind)
    speed_mps: float = 3.0  # wind speed at the crowns (m/s)
    from_deg: float = 270.0  # the direction the wind comes from (deg clockwise from north, as weather reports give it)


@dataclass(frozen=True)
class TrafficConfig:
    enabled: bool = False  # cars drive along the roads between exposures (scenegen.world.traffic)
    flow_veh_h: float = 400.0  # vehicles per hour per lane (ordinary daytime traffic on a two-lane road)
    speed_mps: float = 13.9  # the lanes' mean speed (m/s; 50 km/h)


@dataclass(frozen=True)
class WaterConfig:
    enabled: bool = False  # waves on the ponds and the sun's glint on them (scenegen.world.water)
    fetch_m: float = 70.0  # the distance the wind blows over the water (m; the parcels' size)


@dataclass(frozen=True)
class FoliageConfig:
    enabled: bool = False  # tree crowns as clusters of leaf clumps that shade one another (scenegen.world.foliage)


@dataclass(frozen=True)
class LandCoverConfig:
    enabled: bool = False  # meadow, soil and roads painted to aerial photographs' statistics (world.land_cover)


@dataclass(frozen=True)
class CanopyConfig:
    enabled: bool = False  # the row crops stand 0.3-1 m above the ground, seen with parallax (scenegen.world.canopy)


@dataclass(frozen=True)
class Scenario:
    name: str
    seed: int = 1  # one seed for everything; sensors get child generators
    description: str = ""
    anchor: AnchorConfig = field(default_factory=AnchorConfig)
    camera: CameraConfig = field(default_factory=CameraConfig)
    flight: FlightConfig = field(default_factory=FlightConfig)
    terrain: TerrainConfig = field(default_factory=TerrainConfig)
    markers: MarkerConfig = field(default_factory=MarkerConfig)
    sensors: SensorConfig = field(default_factory=SensorConfig)
    render: RenderConfig = field(default_factory=RenderConfig)
    realism: RealismConfig = field(default_factory=RealismConfig)  # the physical camera (scenegen.realism)
    light: LightConfig = field(default_factory=LightConfig)  # sun, sky and shadows (scenegen.world.light)
    wind: WindConfig = field(default_factory=WindConfig)  # crowns swaying (scenegen.world.wind)
    traffic: TrafficConfig = field(default_factory=TrafficConfig)  # cars on the roads (scenegen.world.traffic)
    water: WaterConfig = field(default_factory=WaterConfig)  # waves and sun glint (scenegen.world.water)
    foliage: FoliageConfig = field(default_factory=FoliageConfig)  # crowns as leaf clumps (scenegen.world.foliage)
    land_cover: LandCoverConfig = field(default_factory=LandCoverConfig)  # photographs' textures (world.land_cover)
    canopy: CanopyConfig = field(default_factory=CanopyConfig)  # the crops' canopy height (scenegen.world.canopy)


CHOICES = {
    "camera.preset": ("gd155000c-17mm", "paper-b-vision"),
    "camera.mount": ("nadir", "forward"),
    "camera.shutter": ("global", "rolling"),
    "camera.readout": ("top-down", "bottom-up", "left-right", "right-left"),
    "flight.kind": ("strips", "figure8"),
    "markers.placement": ("grid", "path", "none"),
    "markers.checkpoints": ("alternate", "none", "all"),
    "render.image_format": ("png",),
    "render.depth_compression": ("zip", "htj2k"),
    "realism.preset": PRESET_NAMES,
    "realism.exposure": ("manual", "auto"),
    "realism.image_format": ("png", "jpeg"),
    "light.sun": ("date", "direct"),
}


def _coerce(path: str, hint, value):
    origin = typing.get_origin(hint)
    if hint is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ScenarioError(f"{path}: expected a number, got {value!r}")
        try:
            v = float(value)
        except OverflowError:
            v = math.inf
        if not math.isfinite(v):
            raise ScenarioError(f"{path}: expected a finite number, got {value!r}")
        return v
    if hint is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ScenarioError(f"{path}: expected an integer, got {value!r}")
        return value
    if hint is bool:
        if not isinstance(value, bool):
            raise ScenarioError(f"{path}: expected true or false, got {value!r}")
        return value
    if hint is str:
        if not isinstance(value, str):
            raise ScenarioError(f"{path}: expected a string, got {value!r}")
        allowed = CHOICES.get(path)
        if allowed and value not in allowed:
            raise ScenarioError(f"{path}: expected one of {', '.join(allowed)}, got {value!r}")
        return value
    if origin is tuple:
        args = typing.get_args(hint)
        if not isinstance(value, (list, tuple)) or len(value) != len(args):
            raise ScenarioError(f"{path}: expected a list of {len(args)} numbers, got {value!r}")
        return tuple(_coerce(f"{path}[{i}]", a, v) for i, (a, v) in enumerate(zip(args, value)))
    if dataclasses.is_dataclass(hint):
        return _build(hint, value, path)
    raise TypeError(hint)  # pragma: no cover


def _build(cls, data, path: str):
    if not isinstance(data, dict):
        raise ScenarioError(f"{path}: expected a table, got {data!r}")
    hints = typing.get_type_hints(cls)
    names = [f.name for f in dataclasses.fields(cls)]
    kwargs = {}
    for key, value in data.items():
        full = f"{path}.{key}" if path else key
        if key not in hints:
            raise ScenarioError(f"{full}: unknown key; allowed: {', '.join(names)}")
        kwargs[key] = _coerce(full, hints[key], value)
    try:
        return cls(**kwargs)
    except TypeError as e:
        raise ScenarioError(f"{path or 'scenario'}: {e}") from None


def _merge(base: dict, over: dict) -> dict:
    out = dict(base)
    for k, v in over.items():
        out[k] = _merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out


def _check_shutter(s: "Scenario") -> None:
    """A rolling shutter's readout is given once (a time or a measured camera), a global shutter
    has none, and the world's effects that place pixels through one pose per frame are off."""
    from .camera.shutter import READOUT_MS

    c = s.camera
    _check_range("camera.readout_ms", c.readout_ms, 0.0, 500.0)
    if c.shutter == "global":
        if c.readout_ms or c.readout_camera or c.readout != "top-down":
            raise ScenarioError("camera: readout_ms, readout_camera and readout need shutter = 'rolling'")
        return
    if bool(c.readout_ms) == bool(c.readout_camera):
        raise ScenarioError("camera: a rolling shutter takes either readout_ms or readout_camera (one of them)")
    if c.readout_camera and c.readout_camera not in READOUT_MS:
        raise ScenarioError(
            f"camera.readout_camera: expected one of {', '.join(sorted(READOUT_MS))}, got {c.readout_camera!r}"
        )
    on = [name for name, t in (("canopy", s.canopy), ("water", s.water), ("traffic", s.traffic)) if t.enabled]
    if on:
        raise ScenarioError(
            f"camera.shutter = 'rolling': not modelled with {', '.join(on)} yet (they place pixels through one "
            "pose per frame; issue 41); switch them off or use a global shutter"
        )


def _check_range(path, value, lo=None, hi=None, lo_open=False, hi_open=False):
    bad = (lo is not None and (value < lo or (lo_open and value == lo))) or (
        hi is not None and (value > hi or (hi_open and value == hi))
    )
    if bad:
        a = "(" if lo_open else "["
        b = ")" if hi_open else "]"
        raise ScenarioError(
            f"{path}: expected a value in {a}{lo if lo is not None else '-inf'}, "
            f"{hi if hi is not None else 'inf'}{b}, got {value!r}"
        )


def _check_rig(c: CameraConfig) -> None:
    """The rig's errors against what its owner is told: each within what a calibrated survey
    camera can be off by (docs/calibration.md)."""
    _check_range("camera.focal_error_um", c.focal_error_um, -RIG_IO_MAX_UM, RIG_IO_MAX_UM)
    for axis, v in zip("xy", c.pp_error_um):
        _check_range(f"camera.pp_error_um ({axis})", v, -RIG_IO_MAX_UM, RIG_IO_MAX_UM)
    for k in ("k1_error", "k2_error", "p1_error", "p2_error"):
        _check_range(f"camera.{k}", getattr(c, k), -RIG_DISTORTION_MAX, RIG_DISTORTION_MAX)
    for axis, v in zip("xyz", c.boresight_deg):
        _check_range(f"camera.boresight_deg ({axis})", v, -RIG_BORESIGHT_MAX_DEG, RIG_BORESIGHT_MAX_DEG)
    for axis, v in zip("xyz", c.lever_arm_error_m):
        _check_range(f"camera.lever_arm_error_m ({axis})", v, -RIG_LEVER_ERROR_MAX_M, RIG_LEVER_ERROR_MAX_M)
    _check_range("camera.certificate_sigma_px", c.certificate_sigma_px, 0.0, RIG_CERTIFICATE_MAX_PX)


def _check_gnss(se: SensorConfig) -> None:
    from .flight.gnss import CARRIER_PHASE_FIXED, MODES

    if se.gnss_mode and se.gnss_mode not in MODES:
        raise ScenarioError(f'sensors.gnss_mode: expected one of {", ".join(MODES)} (or ""), got {se.gnss_mode!r}')
    _check_range("sensors.gnss_baseline_km", se.gnss_baseline_km, 0.0, GNSS_BASELINE_MAX_KM)
    _check_range("sensors.gnss_fix_loss_per_h", se.gnss_fix_loss_per_h, 0.0, 3600.0)
    _check_range("sensors.gnss_float_s", se.gnss_float_s, 1.0, 3600.0)
    if se.gnss_fix_loss_per_h > 0 and se.gnss_mode not in CARRIER_PHASE_FIXED:
        raise ScenarioError(
            f"sensors.gnss_fix_loss_per_h: only a fixed solution loses its fix (gnss_mode = "
            f"{' or '.join(map(repr, CARRIER_PHASE_FIXED))}), got gnss_mode = {se.gnss_mode!r}"
        )


# physical limits (docs/scenario-limits.md gives each its reason)
OBLIQUE_MAX_DEG = 45.0  # an oblique strip's roll: past 45 degrees the far edge of the image reaches the horizon
GNSS_BASELINE_MAX_KM = 100.0  # rover to base: single-baseline RTK is specified to 30-50 km; PPK reaches further
DATUM_H_M = (-500.0, 9000.0)  # the map datum's ellipsoidal height: the Dead Sea's shore to above Everest
GEOID_UNDULATION_M = (-110.0, 90.0)  # EGM2008's extremes are -106 m (Indian Ocean) and +85 m (New Guinea)
LEVER_ARM_MAX_M = 10.0  # |each component| of the antenna-to-camera offset: beyond any survey airframe
RIG_IO_MAX_UM = 500.0  # |focal or principal-point error|: 3 % of a 17 mm lens, far past any certificate's
RIG_DISTORTION_MAX = 0.5  # |a Brown coefficient's error|: past a fisheye's k1 against a rectilinear nominal
RIG_BORESIGHT_MAX_DEG = 5.0  # |each boresight angle|: a camera mounted visibly crooked
RIG_CERTIFICATE_MAX_PX = 20.0  # a certificate's 1 sigma: 20x the USGS Tier I bound (1 px)
RIG_LEVER_ERROR_MAX_M = 1.0  # |each component| of a lever arm's error: a metre-wrong tape measure
MARKER_SIDE_MAX_M = 100.0  # a surveyed target's side; and at most half the markers' spacing (they must not touch)


def validate(s: Scenario) -> Scenario:
    """Range checks that the types alone cannot express; returns ``s``."""
    _check_range("anchor.lat_deg", s.anchor.lat_deg, -89.0, 89.0)
    _check_range("anchor.lon_deg", s.anchor.lon_deg, -180.0, 180.0)
    _check_range("anchor.h_m", s.anchor.h_m, *DATUM_H_M)
    _check_range("anchor.geoid_undulation_m", s.anchor.geoid_undulation_m, *GEOID_UNDULATION_M)
    _check_range("anchor.epsg", s.anchor.epsg, 0, 999_999)
    from .survey.projection import map_crs

    map_crs(s.anchor.lat_deg, s.anchor.lon_deg, s.anchor.epsg)  # a one-line refusal if it cannot serve
    for name in ("make", "model"):
        v = getattr(s.camera, name)
        if len(v) > 64 or not v.isprintable() or not v.isascii():
            raise ScenarioError(f"camera.{name}: expected at most 64 printable ASCII characters, got {v!r}")
    _check_range("camera.downscale", s.camera.downscale, 1.0, 64.0)
    for axis, v in zip("xyz", s.camera.lever_arm_m):
        _check_range(f"camera.lever_arm_m ({axis})", v, -LEVER_ARM_MAX_M, LEVER_ARM_MAX_M)
    _check_rig(s.camera)
    _check_shutter(s)
    _check_range("sensors.trigger_latency_ms", s.sensors.trigger_latency_ms, -1000.0, 1000.0)
    _check_range("sensors.trigger_jitter_ms", s.sensors.trigger_jitter_ms, 0.0, 100.0)
    _check_range("sensors.camera_clock_offset_ms", s.sensors.camera_clock_offset_ms, -86_400_000.0, 86_400_000.0)
    _check_gnss(s.sensors)
    f = s.flight
    _check_range("flight.altitude_m", f.altitude_m, 0.0, 10000.0, lo_open=True)
    _check_range("flight.speed_mps", f.speed_mps, 0.0, 300.0, lo_open=True)
    _check_range("flight.frame_rate_hz", f.frame_rate_hz, 0.0, 100.0, lo_open=True)
    _check_range("flight.ramp_m", f.ramp_m, 0.0)
    _check_range("flight.strip_count", f.strip_count, 1, 100)
    _check_range("flight.strip_length_m", f.strip_length_m, 0.0, lo_open=True)
    _check_range("flight.sidelap", f.sidelap, 0.0, 0.9, hi_open=True)
    _check_range("flight.turn_radius_m", f.turn_radius_m, 0.0, lo_open=True)
    _check_range("flight.run_in_m", f.run_in_m, 0.0)
    _check_range("flight.radius_m", f.radius_m, 0.0, lo_open=True)
    _check_range("flight.laps", f.laps, 1, 100)
    _check_range("flight.oblique_strip_deg", f.oblique_strip_deg, 0.0, OBLIQUE_MAX_DEG)
    if f.oblique_strip_deg and f.cross_strip:
        raise ScenarioError("flight.oblique_strip_deg: not with flight.cross_strip (one cure per block); set one")
    if f.oblique_strip_deg and f.run_in_m <= 0:
        raise ScenarioError("flight.oblique_strip_deg: needs flight.run_in_m > 0, where the camera is rolled")
    if f.oblique_strip_deg and f.kind != "strips":
        raise ScenarioError(f"flight.oblique_strip_deg: only for flight.kind = 'strips', got {f.kind!r}")
    t = s.terrain
    _check_range("terrain.texel_m", t.texel_m, 0.0, 10.0, lo_open=True)
    _check_range("terrain.tile_texels", t.tile_texels, 64, 4096)
    _check_range("terrain.dem_cells", t.dem_cells, 1, 1024)
    _check_range("terrain.relief_m", t.relief_m, 0.0, 1000.0)
    _check_range("terrain.relief_cell_m", t.relief_cell_m, 0.0, lo_open=True)
    _check_range("terrain.field_cell_m", t.field_cell_m, 5.0)
    if min(t.class_weights) < 0 or sum(t.class_weights) <= 0:
        raise ScenarioError(
            f"terrain.class_weights: expected non-negative weights with a positive sum, got {list(t.class_weights)}"
        )
    _check_range("terrain.road_count", t.road_count, 0, 100)
    _check_range("markers.spacing_m", s.markers.spacing_m, 1.0)
    _check_range("markers.side_m", s.markers.side_m, 0.0, min(MARKER_SIDE_MAX_M, s.markers.spacing_m / 2))
    _check_range("markers.lateral_m", s.markers.lateral_m, 0.0)
    se = s.sensors
    for name in (
        "eo_position_sigma_m",
        "eo_attitude_sigma_deg",
        "eo_correlation_s",
        "gps_position_sigma_m",
        "gps_velocity_sigma_mps",
        "accel_bias_mg",
        "accel_vrw_mps_rthr",
        "gyro_bias_dph",
        "gyro_arw_deg_rthr",
    ):
        _check_range(f"sensors.{name}", getattr(se, name), 0.0)
    _check_range("sensors.gps_rate_hz", se.gps_rate_hz, 0.0, 100.0, lo_open=True)
    _check_range("sensors.imu_rate_hz", se.imu_rate_hz, 1.0, 2000.0)
    if min(se.align_sigma_deg) < 0:
        raise ScenarioError(f"sensors.align_sigma_deg: expected non-negative angles, got {list(se.align_sigma_deg)}")
    _check_range("render.blur_sigma_px", s.render.blur_sigma_px, 0.0, 10.0)
    _check_range("render.noise_sigma_dn", s.render.noise_sigma_dn, 0.0, 50.0)
    _check_range("render.workers", s.render.workers, 0, 256)
    _check_range("seed", s.seed, 0, 2**63 - 1)
    r = s.realism
    _check_range("realism.f_number", r.f_number, 0.5, 64.0)
    _check_range("realism.fill_factor", r.fill_factor, 0.1, 1.0)
    _check_range("realism.lens_mtf50_lp_mm", r.lens_mtf50_lp_mm, 5.0, 1000.0)
    if r.lens_mtf50_corner_lp_mm != 0.0:
        _check_range("realism.lens_mtf50_corner_lp_mm", r.lens_mtf50_corner_lp_mm, 5.0, 1000.0)
    _check_range("realism.vignetting_lens_loss", r.vignetting_lens_loss, 0.0, 0.95)
    _check_range("realism.exposure_s", r.exposure_s, 1e-6, 1.0)
    _check_range("realism.gain_db", r.gain_db, 0.0, 48.0)
    _check_range("realism.auto_target", r.auto_target, 0.01, 0.9)
    _check_range("realism.auto_max_exposure_s", r.auto_max_exposure_s, 1e-5, 1.0)
    _check_range("realism.auto_time_constant_s", r.auto_time_constant_s, 0.0, 3600.0)
    _check_range("realism.irradiance_w_m2_nm", r.irradiance_w_m2_nm, 1e-4, 3.0)
    _check_range("realism.jpeg_quality", r.jpeg_quality, 1, 100)
    li = s.light
    _check_range("light.azimuth_deg", li.azimuth_deg, 0.0, 360.0)
    _check_range("light.elevation_deg", li.elevation_deg, 1.0, 90.0)
    _check_range("light.diffuse_fraction", li.diffuse_fraction, 0.0, 1.0)
    _check_range("light.utc_offset_h", li.utc_offset_h, -14.0, 14.0)
    _check_range("wind.speed_mps", s.wind.speed_mps, 0.0, 25.0)  # beyond a gale no survey flies
    _check_range("wind.from_deg", s.wind.from_deg, 0.0, 360.0)
    _check_range("traffic.flow_veh_h", s.traffic.flow_veh_h, 0.0, 2400.0, lo_open=True)  # above a lane's capacity
    _check_range("traffic.speed_mps", s.traffic.speed_mps, 0.5, 40.0)
    _check_range("water.fetch_m", s.water.fetch_m, 1.0, 1e5)
    try:
        local_datetime(li)
    except ValueError:
        raise ScenarioError(
            f"light.date / light.local_time: expected YYYY-MM-DD and HH:MM, got {li.date!r} {li.local_time!r}"
        ) from None
    _check_size(s)
    return s


def local_datetime(li: LightConfig):
    """The flight's middle as an aware datetime (its time zone from ``utc_offset_h``)."""
    from datetime import datetime, timedelta, timezone

    t = datetime.strptime(f"{li.date} {li.local_time}", "%Y-%m-%d %H:%M")
    return t.replace(tzinfo=timezone(timedelta(hours=li.utc_offset_h)))


MAX_FLIGHT_S = 6 * 3600.0  # longest flight (s): a UAV battery's hours, many times over
MAX_FRAMES = 100_000  # exposures per dataset
MAX_IMU_SAMPLES = 20_000_000  # IMU samples per dataset (about 1.5 GB of CSV)


def _check_size(s: Scenario) -> None:
    """Refuse, before anything is allocated, a flight longer than the limits above (the
    path length is bounded from the plan's parameters: strips plus their turns, or the
    figure-eight's loops)."""
    f = s.flight
    if f.kind == "strips":
        turn = math.pi * max(f.turn_radius_m, 0.5 * f.strip_length_m) + 2 * f.ramp_m
        length = f.strip_count * (f.strip_length_m + 2 * f.run_in_m) + (f.strip_count - 1) * turn
    else:
        length = f.laps * (4 * math.pi * f.radius_m + 4 * f.radius_m + 4 * f.ramp_m)
    duration = length / f.speed_mps
    if duration > MAX_FLIGHT_S:
        raise ScenarioError(
            f"flight.speed_mps: {f.speed_mps} m/s over about {length:.0f} m is a {duration / 3600:.1f} h flight; "
            f"the limit is {MAX_FLIGHT_S / 3600:.0f} h"
        )
    if duration * f.frame_rate_hz > MAX_FRAMES:
        raise ScenarioError(
            f"flight.frame_rate_hz: {f.frame_rate_hz} Hz over a {duration:.0f} s flight is about "
            f"{duration * f.frame_rate_hz:.0f} frames; the limit is {MAX_FRAMES}"
        )
    if duration * s.sensors.imu_rate_hz > MAX_IMU_SAMPLES:
        raise ScenarioError(
            f"sensors.imu_rate_hz: {s.sensors.imu_rate_hz} Hz over a {duration:.0f} s flight is about "
            f"{duration * s.sensors.imu_rate_hz:.0f} samples; the limit is {MAX_IMU_SAMPLES}"
        )


def _named_dir():
    return resources.files("scenegen") / "scenarios"


def names() -> list[str]:
    return sorted(p.name[:-5] for p in _named_dir().iterdir() if p.name.endswith(".toml"))


def _read_toml(text: str, where: str) -> dict:
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise ScenarioError(f"{where}: not valid TOML ({e})") from None


MAX_EXTENDS = 32  # files in one extends chain


def _raw(name_or_path: str, chain: tuple[str, ...] = (), base_dir: Path | None = None) -> dict:
    """The scenario's TOML tables merged down its ``extends`` chain. A name is a named scenario;
    a path in an ``extends`` is read relative to the folder of the file that names it
    (``base_dir``). ``chain``: the files and names above this one, for a cycle's message."""
    p = Path(name_or_path)
    if base_dir is not None and name_or_path not in names() and not p.is_absolute():
        p = base_dir / p
    here = name_or_path if name_or_path in names() else str(p)
    key = f"name:{name_or_path}" if name_or_path in names() else f"file:{os.path.realpath(p)}"
    seen = [f"name:{c}" if c in names() else f"file:{os.path.realpath(c)}" for c in chain]
    if key in seen:
        raise ScenarioError(f"extends: a cycle: {' -> '.join((*chain[seen.index(key) :], here))}")
    if len(chain) > MAX_EXTENDS:
        raise ScenarioError(f"extends: a chain of more than {MAX_EXTENDS} files ({chain[0]} -> ... -> {here})")
    if name_or_path in names():
        data = _read_toml((_named_dir() / f"{name_or_path}.toml").read_text(), name_or_path)
        data.setdefault("name", name_or_path)
    elif p.suffix == ".toml" and p.is_file():
        try:
            text = p.read_text()
        except UnicodeDecodeError:
            raise ScenarioError(f"{p}: not a text (UTF-8) TOML file") from None
        data = _read_toml(text, str(p))
        if not data:
            raise ScenarioError(
                f'{p}: empty; a scenario file sets fields or starts from a named one (extends = "ci-at")'
            )
        data.setdefault("name", p.stem)
    else:
        where = f"{chain[-1]}: extends: " if chain else "scenario: "
        looked = f" (looked for {p})" if base_dir is not None and str(p) != name_or_path else ""
        raise ScenarioError(f"{where}expected a TOML file or one of {', '.join(names())}, got {name_or_path!r}{looked}")
    base = data.pop("extends", None)
    if base is not None:
        if not isinstance(base, str):
            raise ScenarioError(f"{here}: extends: expected a scenario name or a TOML file, got {base!r}")
        parent = _raw(base, (*chain, here), None if name_or_path in names() else p.parent)
        if "gates" in data:  # a file's own gates replace its base's (bands are tuned per scenario)
            parent.pop("gates", None)
        data = _merge(parent, data)
    return data


BENCHMARK_TABLES = ("run", "gates")  # read by the benchmark harness (benchmarks.spec), not part of a dataset


def _dataset_part(data: dict) -> dict:
    return {k: v for k, v in data.items() if k not in BENCHMARK_TABLES}


def benchmark_tables(name_or_path: str) -> dict:
    """The ``[run]`` and ``[gates]`` tables of a scenario (after ``extends``), unvalidated:
    how the benchmark harness runs and gates it. They do not change the dataset."""
    data = _raw(str(name_or_path))
    return {k: data[k] for k in BENCHMARK_TABLES if k in data}


def _refuse_conflicts(data: dict) -> None:
    """Fields a scenario file sets that contradict each other (one would win without a word)."""
    se = data.get("sensors")
    if isinstance(se, dict) and se.get("gnss_mode"):
        for k in ("eo_position_sigma_m", "gps_position_sigma_m"):
            if k in se:
                raise ScenarioError(
                    f"sensors.{k} conflicts with sensors.gnss_mode = {se['gnss_mode']!r}: the mode gives the "
                    "positions' errors (docs/gnss.md); remove one"
                )
    rend, real = data.get("render"), data.get("realism")
    if isinstance(rend, dict) and "image_format" in rend and (real is None or isinstance(real, dict)):
        resolved = resolve(real)
        fmt = resolved.get("image_format")
        if rend["image_format"] != fmt:
            own = isinstance(real, dict) and "image_format" in real
            src = "realism.image_format" if own else f"realism.preset {resolved['preset']!r}"
            raise ScenarioError(
                f"render.image_format = {rend['image_format']!r} conflicts with {fmt!r} from {src}: the images are "
                "stored as [realism] says; remove render.image_format or make them agree"
            )


@contextlib.contextmanager
def _naming(name_or_path: str):
    """A refusal inside names the scenario (file or name) it is about."""
    try:
        yield
    except ScenarioError as e:
        if str(name_or_path) in str(e):
            raise
        raise ScenarioError(f"{name_or_path}: {e}") from None


def load(name_or_path: str, seed: int | None = None) -> Scenario:
    """The resolved, validated scenario; ``seed`` overrides the file's. A refusal names the file."""
    with _naming(name_or_path):
        raw = _raw(str(name_or_path))
        _refuse_conflicts(raw)
        data = _dataset_part(raw)
        if seed is not None:
            data["seed"] = seed
        return from_dict(data)


def with_overrides(name_or_path: str, *overrides: dict) -> Scenario:
    """A scenario with nested overrides merged in, in order (``{"flight": {"strip_count": 1}}``),
    validated like a file: unknown keys are rejected."""
    with _naming(name_or_path):
        data = _raw(str(name_or_path))
        for over in overrides:
            data = _merge(data, over)
        _refuse_conflicts(data)
        return from_dict(_dataset_part(data))


def from_dict(data: dict) -> Scenario:
    if not isinstance(data, dict):
        raise ScenarioError(f"scenario: expected a table, got {type(data).__name__}")
    real = data.get("realism")
    if real is not None and not isinstance(real, dict):
        raise ScenarioError(f"realism: expected a table, got {real!r}")
    light = data.get("light")
    if light is not None and not isinstance(light, dict):
        raise ScenarioError(f"light: expected a table, got {light!r}")
    for name in ("wind", "traffic", "water", "foliage", "land_cover", "canopy"):
        if data.get(name) is not None and not isinstance(data[name], dict):
            raise ScenarioError(f"{name}: expected a table, got {data[name]!r}")
    # the preset's values, the file's overrides on top
    data = {
        **data,
        "realism": resolve(real),
        "light": resolve_world("light", real, light),
        "wind": resolve_world("wind", real, data.get("wind")),
        "traffic": resolve_world("traffic", real, data.get("traffic")),
        "water": resolve_world("water", real, data.get("water")),
        "foliage": resolve_world("foliage", real, data.get("foliage")),
        "land_cover": resolve_world("land_cover", real, data.get("land_cover")),
        "canopy": resolve_world("canopy", real, data.get("canopy")),
    }
    return validate(_build(Scenario, data, ""))


def of_dataset(d) -> Scenario:
    """The scenario of dataset ``d`` (a :class:`scenegen.io.dataset.Dataset`; its ``scenario.json``),
    validated field by field: one line naming the file and the field."""
    from .errors import DatasetError

    try:
        s = from_dict(d.json("scenario.json"))
    except ScenarioError as e:
        raise DatasetError(f"{d.root}/scenario.json: {e}") from None
    # the manifest keeps the resolved scenario it was written with: a field missing from
    # scenario.json reads as its default, which must be the value the dataset was made with
    try:
        m = from_dict(d.manifest["scenario"])
    except (ScenarioError, KeyError, TypeError):
        m = None
    if m is not None and m != s:
        raise DatasetError(
            f"{d.root}/scenario.json: {_first_difference(to_dict(s), to_dict(m))} differs from the scenario "
            "manifest.json was written with"
        )
    return s


def _first_difference(a: dict, b: dict, prefix: str = "") -> str:
    """The dotted path of the first field where two scenario dicts differ."""
    for k in a:
        if a[k] != b.get(k):
            if isinstance(a[k], dict) and isinstance(b.get(k), dict):
                return _first_difference(a[k], b[k], f"{prefix}{k}.")
            return f"{prefix}{k}"
    return prefix.rstrip(".") or "scenario"


def to_dict(s: Scenario) -> dict:
    def conv(v):
        if isinstance(v, tuple):
            return list(v)
        if isinstance(v, dict):
            return {k: conv(x) for k, x in v.items()}
        return v

    return conv(dataclasses.asdict(s))
