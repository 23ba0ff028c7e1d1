"""The plan of a dataset: a pure function of the resolved scenario (:func:`make_plan`).

It fixes the camera as it is and as its owner is told (the rig), the flight and its exposures,
the true camera poses, the terrain, the marker survey and the draws every file of the dataset
is made from (the measured EO, the stamps, the waves, the wind, the traffic). The metadata files
(:mod:`scenegen.metadata`) and the frames (:mod:`scenegen.generate`) are written from it.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from .camera import shutter
from .camera.optics import LENS_DISTORTION
from .errors import ScenarioError
from .flight import flights
from .flight.gps_imu import MeasuredEO, measured_eo, sensor_rng
from .flight.rig import Rig, rig
from .flight.trajectory import Wobble
from .geometry import camera as camera_mod
from .geometry.axes import MOUNTS, opk_from_C_wc
from .geometry.camera import Camera
from .geometry.earth import Anchor
from .io.frames import FrameFormat
from .scenario import Scenario, local_datetime
from .scene import Lighting, SceneModel
from .world import markers, water
from .world.light import Sun, solar_position
from .world.terrain import TerrainSpec, salt
from .world.traffic import Traffic, traffic
from .world.water import Waves
from .world.wind import Wind

MARKER_PX = 45  # default marker side in pixels at the flight altitude


@dataclass(frozen=True)
class Plan:
    scenario: Scenario
    camera: Camera
    anchor: Anchor
    flight: flights.Flight
    C_bc: np.ndarray  # (3, 3) camera mounting, as mounted (the rig's boresight in it)
    C_wc: np.ndarray  # (m, 3, 3) true camera attitudes
    pos_w: np.ndarray  # (m, 3) true projection centres (m)
    terrain: TerrainSpec
    survey: markers.Survey | None
    rig: Rig  # the camera, mount and lever arm as they are and as the owner is told (scenegen.flight.rig)

    @property
    def frames(self) -> int:
        return len(self.flight.exposure_t)

    @property
    def lighting(self) -> Lighting | None:
        """The sun and sky of the scenario's [light] table (None: the clean look)."""
        li = self.scenario.light
        if not li.enabled:
            return None
        return Lighting(self.sun, li.diffuse_fraction, li.shadows)

    @property
    def sun(self) -> Sun:
        """The sun the scenario's [light] table describes, whether or not it shades the world
        (the water's glint needs it either way)."""
        li = self.scenario.light
        if li.sun == "direct":
            sun = Sun(np.radians(li.azimuth_deg), np.radians(li.elevation_deg))
        else:
            a = self.scenario.anchor
            sun = solar_position(local_datetime(li), a.lat_deg, a.lon_deg)
            if sun.elevation_rad < np.radians(1.0):
                raise ScenarioError(
                    f"light: the sun is {np.degrees(sun.elevation_rad):.1f} deg high at {li.date} {li.local_time} "
                    f"(UTC{li.utc_offset_h:+g}); choose a daytime local_time or sun = 'direct'"
                )
        return sun

    @property
    def waves(self) -> Waves | None:
        """The waves on the ponds, raised by the scenario's [wind] (whether or not it sways the
        crowns), when its [water] is enabled (None: still, unlit water)."""
        wa, w = self.scenario.water, self.scenario.wind
        if not wa.enabled:
            return None
        to = np.radians((w.from_deg + 180.0) % 360.0)
        return water.waves(w.speed_mps, to, wa.fetch_m, self.terrain.texel_m, sensor_rng(self.scenario.seed, "water"))

    @property
    def wind(self) -> Wind | None:
        """The wind of the scenario's [wind] table at the crowns (None: the crowns stand still)."""
        w = self.scenario.wind
        if not w.enabled or w.speed_mps <= 0:
            return None
        return Wind(w.speed_mps, np.radians((w.from_deg + 180.0) % 360.0), salt(self.terrain, 401))

    @property
    def traffic(self) -> Traffic | None:
        """The cars of the scenario's [traffic] table (None: empty roads)."""
        tr = self.scenario.traffic
        if not tr.enabled:
            return None
        return traffic(self.terrain, tr.flow_veh_h, tr.speed_mps, sensor_rng(self.scenario.seed, "traffic"))

    @property
    def stamps(self) -> np.ndarray:
        """The autopilot's stamp of every exposure (s, GNSS time; docs/clocks.md): the true
        mid-exposure less the trigger's latency, its jitter drawn per exposure (the generator
        ``sensor_rng(seed, "trigger")``); the true times when the scenario has no latency."""
        se, t = self.scenario.sensors, self.flight.exposure_t
        lag = np.full(len(t), se.trigger_latency_ms * 1e-3)
        if se.trigger_jitter_ms > 0:
            lag = lag + sensor_rng(self.scenario.seed, "trigger").standard_normal(len(t)) * se.trigger_jitter_ms * 1e-3
        return t - lag if np.any(lag) else t

    @property
    def measured_eo(self) -> MeasuredEO:
        """The GPS/IMU EO of the exposures (the dataset's draw 0): eo/measured.csv and the EXIF. The
        rig records the pose at its stamp (:attr:`stamps`), not at the exposure; the errors are
        drawn at the exposures' times (the same draws with or without a latency)."""
        se = self.scenario.sensors
        C_wc, pos_w = self.C_wc, self.pos_w
        stamps = self.stamps
        if stamps is not self.flight.exposure_t:  # a trigger latency: the poses at the stamps
            at = [self.camera_at(float(ts)) for ts in stamps]
            C_wc, pos_w = np.array([a[0] for a in at]), np.array([a[1] for a in at])
        C_wc, pos_w = self.rig.told_pose(C_wc, pos_w)  # the nominal mount and lever arm on the body's pose
        opk = opk_from_C_wc(C_wc)
        return measured_eo(self.scenario.seed, self.flight.exposure_t, pos_w, opk, se)

    def camera_at(self, t: float):
        """The true camera at time ``t`` (s): ``C_wc`` (3, 3), ``pos_w`` (3,) (m), its centre's
        velocity ``vel_w`` (m/s) and its angular rate ``omega_c`` (rad/s, camera axes). The
        trajectory is defined over the flight only; an exposure (or a rolling shutter's readout)
        of the first and last frames reaches past its ends, where the motion continues at the
        end's velocity and body rate (a frame at t = 0 or at the end would otherwise have no
        smear to draw)."""
        import cv2

        lever = self.rig.lever_b_m
        traj = self.flight.trajectory
        tc = min(max(t, 0.0), traj.duration_s)
        st = traj.at(tc)
        C_wb, pos, omega_b = st.C_wb[0], st.pos_w[0], st.omega_wb_b[0]
        if t != tc:
            C_wb = C_wb @ cv2.Rodrigues(omega_b * (t - tc))[0]
            pos = pos + st.vel_w[0] * (t - tc)
        vel = st.vel_w[0] + C_wb @ np.cross(omega_b, lever)
        return C_wb @ self.C_bc, pos + C_wb @ lever, vel, self.C_bc.T @ omega_b

    def scene(self) -> SceneModel:
        return SceneModel(
            self.terrain, self.survey, self.lighting, self.wind, self.traffic, self.scenario.foliage.enabled
        )


def make_plan(s: Scenario) -> Plan:
    c = s.camera
    cam = camera_mod.preset(c.preset, c.downscale)
    k = (c.k1, c.k2, c.p1, c.p2)
    if s.realism.distortion and not any(k):  # the lens class's distortion (scenegen.camera.optics)
        k = LENS_DISTORTION[c.preset]
    cam = replace(cam, k1=k[0], k2=k[1], p1=k[2], p2=k[3])
    if c.shutter == "rolling":  # scenegen.camera.shutter
        cam = replace(cam, readout_s=shutter.readout_ms(c.readout_ms, c.readout_camera) * 1e-3, readout=c.readout)
    rg = rig(cam, MOUNTS[c.mount], c, sensor_rng(s.seed, "certificate") if c.certificate_sigma_px > 0 else None)
    cam = rg.true
    f = s.flight
    wob = Wobble(tuple(np.radians(f.wobble_deg)), f.wobble_hz)
    if f.kind == "strips":
        fl = flights.strips(
            cam, altitude_m=f.altitude_m, strip_count=f.strip_count, strip_length_m=f.strip_length_m,
            sidelap=f.sidelap, speed_mps=f.speed_mps, frame_rate_hz=f.frame_rate_hz,
            azimuth_rad=np.radians(f.azimuth_deg), turn_radius_m=f.turn_radius_m, ramp_m=f.ramp_m,
            run_in_m=f.run_in_m, wobble=wob, cross_strip=f.cross_strip, oblique_deg=f.oblique_strip_deg,
        )  # fmt: skip
    else:
        fl = flights.figure_eight(
            altitude_m=f.altitude_m, radius_m=f.radius_m, laps=f.laps, speed_mps=f.speed_mps,
            frame_rate_hz=f.frame_rate_hz, azimuth_rad=np.radians(f.azimuth_deg), ramp_m=f.ramp_m, wobble=wob,
        )  # fmt: skip
    st = fl.trajectory.at(fl.exposure_t)
    C_bc = rg.C_bc
    C_wc = st.C_wb @ C_bc
    pos = st.pos_w + np.einsum("nij,j->ni", st.C_wb, rg.lever_b_m)
    t = s.terrain
    spec = TerrainSpec(
        s.seed,
        t.texel_m,
        t.tile_texels,
        t.dem_cells,
        t.relief_m,
        t.relief_cell_m,
        t.field_cell_m,
        tuple(t.class_weights),
        t.road_count,
        land_cover=s.land_cover.enabled,
    )
    _check_clearance(pos, fl.exposure_t, spec)
    survey = _survey(s, cam, fl, spec)
    anchor = Anchor(np.radians(s.anchor.lat_deg), np.radians(s.anchor.lon_deg), s.anchor.h_m)
    return Plan(s, cam, anchor, fl, C_bc, C_wc, pos, spec, survey, rg)


MIN_CLEARANCE_M = 10.0  # the camera's least height above the terrain surface (docs/scenario-limits.md)


def _check_clearance(pos_w, t_s, spec: TerrainSpec) -> None:
    """Refuse a flight whose camera comes closer to the terrain than :data:`MIN_CLEARANCE_M` at
    an exposure (under it, the frames render black: the renderer sees the ground from below)."""
    from .world.relief import surface_height

    clear = pos_w[:, 2] - surface_height(spec, pos_w[:, 0], pos_w[:, 1])
    k = int(np.argmin(clear))
    if clear[k] < MIN_CLEARANCE_M:
        raise ScenarioError(
            f"flight: the camera is {clear[k]:.1f} m above the terrain at exposure {k} (t = {t_s[k]:.2f} s), "
            f"expected at least {MIN_CLEARANCE_M:.0f} m: raise flight.altitude_m or lower terrain.relief_m"
        )


def _survey(s: Scenario, cam: Camera, fl: flights.Flight, spec: TerrainSpec):
    m = s.markers
    if m.placement == "none":
        return None
    side = m.side_m or MARKER_PX * cam.gsd_m(s.flight.altitude_m)
    rng = sensor_rng(s.seed, "markers")
    traj = fl.trajectory
    if m.placement == "grid":
        st = traj.at(fl.exposure_t)
        w, h = cam.sensor_size_m
        half = 0.5 * max(w, h) * s.flight.altitude_m / cam.focal_m
        lo, hi = st.pos_w[:, :2].min(0) - half * 0.8, st.pos_w[:, :2].max(0) + half * 0.8
        cand = markers.grid_candidates(lo[0], hi[0], lo[1], hi[1], m.spacing_m, s.seed)
    else:
        n = int(traj.path.length / m.spacing_m)
        arc = np.sort(rng.uniform(0.0, traj.path.length, n))
        xy, th, _, _ = traj.path.evaluate(arc)
        off = rng.uniform(-m.lateral_m, m.lateral_m, n)
        cand = xy + off[:, None] * np.column_stack([-np.sin(th), np.cos(th)])
    sv = markers.survey(spec, m.dictionary, side, cand, rng, min_separation_m=max(3 * side, 0.4 * m.spacing_m))
    if len(sv.ids) == 0:
        raise ScenarioError(
            "markers: no marker could be placed (every candidate is on water, forest, "
            "buildings or roads); change markers.spacing_m or set placement = 'none'"
        )
    return sv


def frame_format(s: Scenario) -> FrameFormat:
    """How scenario ``s`` stores a frame's image and depth (its image names too)."""
    r = s.realism
    return FrameFormat(r.extension, r.image_format, r.jpeg_quality, s.render.depth_compression)
