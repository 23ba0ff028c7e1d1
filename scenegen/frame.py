"""The camera's signal chain for one frame: from the renderer's pinhole view to the image
that is stored, wiring the effect modules in the order light takes through a camera.

    pinhole render at mid-exposure (sRGB-coded scene colours, z-depth)
    -> the crops' canopy raised above the ground (world)   canopy.relief
    -> linear reflectance                                   colour.linear_from_srgb
    -> the cars' shadows on the ground (world, [traffic])   moving_shadows.CarShadows
    -> the sun's glint on the ponds' waves (world, [water]) water.glint
    -> smear over the exposure (true motion)                motion_blur.smear
    -> lens distortion (a remap into the sensor's pixels)   optics.LENS_DISTORTION via the camera
    -> PSF: diffraction, lens, pixel aperture               optics.apply_psf
    -> irradiance, vignetting, photons, electrons, noise, ADC   image_sensor (EMVA 1288)
       (through the RGGB filter array when bayer = true)    cfa.mosaic_rggb / demosaic
    -> white balance, tone curve to 8 bits                  colour
    -> storage (PNG / JPEG)                                 storage (in io.frames.write_frame)

With every physical effect off (the ``clean`` preset) the chain is the one before presets
existed: the pinhole view, remapped through the distortion, then the ``[render]`` table's
Gaussian blur and Gaussian noise in DN. A physical effect replaces its clean stand-in:
``optics`` the Gaussian blur, ``sensor`` the Gaussian noise. Noise comes from the frame's
own child generator (``sensor_rng(seed, "sensor", k)``) and the fixed patterns from the
camera's (``sensor_rng(seed, "sensor-fpn")``): a frame depends only on the seed and its index.
"""

from __future__ import annotations

from dataclasses import replace

import cv2
import numpy as np

from . import colour
from .camera import cfa, exposure, motion_blur, optics, shutter
from .camera import sensor as image_sensor
from .flight.gps_imu import sensor_rng
from .geometry import camera as camera_mod
from .geometry.camera import Camera
from .run import heap
from .run.tile_cache import TileCache, world_key
from .world import canopy, moving_shadows, water
from .world import masks as masks_mod


def oversized_pinhole(cam: Camera):
    """A pinhole camera that covers the distorted view, and the remap tables into it."""
    u, v = np.meshgrid(np.arange(cam.width_px, dtype=float), np.arange(cam.height_px, dtype=float))
    uv = np.column_stack([u.ravel(), v.ravel()])
    rays = camera_mod.rays_c(cam, uv)
    f = cam.f_px
    px = rays[:, 0] * f
    py = rays[:, 1] * f
    cx = float(np.ceil(-px.min())) + 2
    cy = float(np.ceil(-py.min())) + 2
    w = int(np.ceil(px.max() + cx)) + 3
    h = int(np.ceil(py.max() + cy)) + 3
    pin = Camera(cam.name + "/pinhole", w, h, cam.pixel_pitch_m, cam.focal_m, cx, cy)
    mx = (px + cx).reshape(cam.height_px, cam.width_px).astype(np.float32)
    my = (py + cy).reshape(cam.height_px, cam.width_px).astype(np.float32)
    return pin, (mx, my)


class FrameRenderer:
    """Renders the plan's frames through the camera's signal chain (module docstring).

    Built once per worker process: the scene model, the renderer, the remap tables, the
    PSF kernels, the vignetting map and the sensor's fixed patterns; the process's freed
    arrays are kept for the next frame (:mod:`scenegen.run.heap`)."""

    def __init__(self, plan, tile_cache_dir=None):
        from .render import Renderer

        heap.keep_freed_memory()  # a frame's arrays reuse the last frame's memory (scenegen.run.heap)
        self.plan = plan
        self.real = plan.scenario.realism
        cam = plan.camera
        self.maps = None
        self.pinhole = replace(cam, k1=0.0, k2=0.0, p1=0.0, p2=0.0)
        if cam.has_distortion:
            self.pinhole, self.maps = oversized_pinhole(cam)
        alt = plan.scenario.flight.altitude_m
        scene = plan.scene()  # built once: material textures and marker meshes
        if tile_cache_dir is not None:  # tile textures made once for every worker (scenegen.run.tile_cache)
            key = world_key(scene.spec, scene.lighting, scene.exclusions, scene.clumps)
            scene.tile_cache = TileCache(tile_cache_dir, key)
        self.scene = scene
        self.canopy = None  # the crops' canopy heights (scenegen.world.canopy), shared through the tile cache
        if plan.scenario.canopy.enabled:
            self.canopy = canopy.CanopyField(scene.spec, scene.exclusions, scene.tile_cache)
        self._schedule = None  # auto-exposure of every frame, on first use
        self._last = None  # the frame rendered last (its scene is still set up, for mask())
        self.waves = plan.waves  # waves on the ponds (scenegen.world.water), or None
        self._water = None  # the water pixels of the frame rendered last (pinhole, flat) and their points
        lit = scene.lighting
        # the cars' shadows: cast per frame in a lit world with shadows (scenegen.world.moving_shadows)
        self.car_shadows = None
        if scene.traffic is not None and lit is not None and lit.shadows:
            self.car_shadows = moving_shadows.CarShadows(scene)
        self._labels = None  # the cause codes of the frame rendered last, when the shadows needed them
        self._shadow = None  # the pixels of that frame in a car's shadow (flat) and their factors
        if self.waves is not None:
            self.ponds = water.PondMap(scene.spec, scene)
            sun, d = plan.sun, plan.scenario.light.diffuse_fraction
            self.sun_w = sun.direction_w
            self.sun_over_ref = (1.0 - d) / max(float(self.sun_w[2]), 1e-3)  # E_sun / E_ref (scenegen.world.light)
        zr = scene.z_range
        far = 4.0 * (alt - zr[0]) + 100.0
        near = max(0.5, 0.25 * (alt - zr[1]))
        self.renderer = Renderer(scene, self.pinhole, znear_m=near, zfar_m=far, max_range_m=far)
        # a rolling shutter: every pinhole pixel's line time (scenegen.camera.shutter)
        self.times = shutter.pixel_times(cam, self.pinhole) if cam.readout_s > 0 else None
        self.last_rolling = None  # the RollingFrame of the frame rendered last (bands drawn, bound)
        r = self.real
        if r.optics:
            self.kernels = [
                optics.psf_kernel(cam.pixel_pitch_m, r.f_number, lam, r.lens_mtf50_lp_mm, r.fill_factor)
                for lam in optics.WAVELENGTH_M
            ]
        self.field_kernels = self.field_weights = None
        if r.optics and r.lens_mtf50_corner_lp_mm not in (0.0, r.lens_mtf50_lp_mm):  # centre to corner
            self.field_kernels = optics.field_kernels(
                cam.pixel_pitch_m, r.f_number, r.lens_mtf50_lp_mm, r.lens_mtf50_corner_lp_mm, r.fill_factor
            )
            self.field_weights = optics.field_weights(optics.field_height(cam))
        self.relative_illumination = optics.vignetting(cam, r.vignetting_lens_loss) if r.vignetting else None
        if r.sensor:
            self.spec = image_sensor.sensor_for(plan.scenario.camera.preset, cam.pixel_pitch_m)
            shape = (cam.height_px, cam.width_px) if r.bayer else (cam.height_px, cam.width_px, 3)
            self.fpn = image_sensor.fixed_patterns(shape, self.spec, sensor_rng(plan.scenario.seed, "sensor-fpn"))

    def record(self, k: int) -> dict:
        """What the camera's settings were for frame k (for its frame record): exposure time and
        gain when the sensor is simulated, else nothing."""
        if not self.real.sensor:
            return {}
        t, g = self.exposure(k)
        return {"exposure_s": t, "gain_db": g}

    def close(self) -> None:
        """Release the renderer's OpenGL context (idempotent)."""
        r, self.renderer = getattr(self, "renderer", None), None
        if r is not None:
            r.close()

    @property
    def masks(self) -> bool:
        """True when the world moves (wind or traffic): every frame gets a cause mask."""
        return masks_mod.wanted(self.plan.scenario)

    def mask(self, k: int) -> np.ndarray:
        """The cause mask of frame k (:mod:`scenegen.world.masks`, uint8, the sensor's pixels), of the
        world as :meth:`render` draws it for k. Right after ``render(k)`` it reads that frame's
        labels; otherwise frame k is rendered first (its image is dropped)."""
        if self._last != k:
            self.render(k)
        lab = self.renderer.labels() if self._labels is None else self._labels.copy()
        flat = lab.reshape(-1)
        if self._water is not None:
            idx = self._water[0]
            flat[idx[flat[idx] == masks_mod.GROUND]] = masks_mod.WATER
        if self._shadow is not None:
            flat[self._shadow[0]] = masks_mod.VEHICLE_SHADOW
        if self.maps is not None:
            mx, my = self.maps
            lab = cv2.remap(lab, mx, my, cv2.INTER_NEAREST, borderMode=cv2.BORDER_REPLICATE)
        return lab

    def render(self, k: int) -> tuple[np.ndarray, np.ndarray]:
        """The stored image of frame k (RGB uint8) and its z-depth (float32, m) in the sensor's pixels."""
        # the world as it is at mid-exposure (swaying crowns), the camera's pose then
        C_wc, pos_w, t = self.plan.C_wc[k], self.plan.pos_w[k], float(self.plan.flight.exposure_t[k])
        self._water = self._labels = self._shadow = None
        if self.times is None:
            rgb, depth = self.renderer.render(C_wc, pos_w, t)
        else:  # line by line, each band of lines at its own pose (the world as it is at t)
            rf = self._rolling(t)
            rgb, depth, self._labels, self.last_rolling = rf.rgb, rf.depth, rf.labels, rf
        if self.canopy is not None:
            rgb, depth, _ = canopy.relief(self.pinhole, C_wc, pos_w, rgb, depth, self.canopy)
        self._last = k
        if self.car_shadows is not None:
            self._labels = self.renderer.labels()
            self._shadow = self.car_shadows.in_view(self.pinhole, C_wc, pos_w, depth, self._labels, t)
        if self.waves is not None:
            self._water = water.in_view(self.ponds, self.pinhole, C_wc, pos_w, depth, self.scene.exclusions)
        if not self.real.physical:
            return self._clean(k, self._world_display(k, rgb), depth)
        return self._physical(k, rgb, depth)

    def _glint(self, k: int) -> np.ndarray | None:
        """The glint (linear units) at the water pixels of frame k (:attr:`_water`), or None."""
        if self._water is None:
            return None
        p = self.plan
        pts = self._water[1]
        lit = self.ponds.sunlit(pts[:, 0], pts[:, 1])
        if self._shadow is not None:  # no glint in a car's shadow
            lit = np.where(np.isin(self._water[0], self._shadow[0]), 0.0, lit)
        t = float(p.flight.exposure_t[k])
        view = p.pos_w[k][None, :] - pts
        dist = np.linalg.norm(view, axis=1)
        # a pixel's ground footprint: range over focal length, stretched by the view's obliquity
        fp = dist / self.pinhole.f_px / np.maximum(view[:, 2] / dist, 0.2)
        return water.glint(self.waves, pts, p.pos_w[k], t, self.sun_w, self.sun_over_ref, lit, fp)

    def _world_display(self, k: int, rgb: np.ndarray) -> np.ndarray:
        """``rgb`` (sRGB uint8, pinhole) with the cars' shadows and the glint of frame k applied in
        linear light at their pixels (the clean camera's path)."""
        flat = rgb.reshape(-1, 3)
        if self._shadow is not None:
            idx, fac = self._shadow
            flat[idx] = colour.srgb_from_linear(colour.linear_from_srgb(flat[idx]) * fac[:, None])
        g = self._glint(k)
        if g is not None:
            idx = self._water[0]
            flat[idx] = colour.srgb_from_linear(colour.linear_from_srgb(flat[idx]) + g[:, None])
        return rgb

    def _remap(self, img, depth):
        if self.maps is None:
            return img, depth
        mx, my = self.maps
        img = cv2.remap(img, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        depth = cv2.remap(depth, mx, my, cv2.INTER_NEAREST, borderMode=cv2.BORDER_REPLICATE)
        return img, depth

    def _clean(self, k, rgb, depth):
        rgb, depth = self._remap(rgb, depth)
        r = self.plan.scenario.render
        if r.blur_sigma_px > 0 or r.noise_sigma_dn > 0:
            img = rgb.astype(np.float32)
            if r.blur_sigma_px > 0:
                img = cv2.GaussianBlur(img, (0, 0), r.blur_sigma_px)
            if r.noise_sigma_dn > 0:  # in place: the same float32 operations without temporaries
                rng = sensor_rng(self.plan.scenario.seed, "render", k)
                noise = rng.standard_normal(img.shape, dtype=np.float32)
                noise *= np.float32(r.noise_sigma_dn)
                img += noise
            np.rint(img, out=img)
            rgb = np.clip(img, 0, 255, out=img).astype(np.uint8)
        return rgb, depth

    def exposure(self, k: int) -> tuple[float, float]:
        """Exposure time (s) and gain (dB) of frame k: the manual settings, or the auto-exposure
        schedule of the whole flight (:mod:`scenegen.camera.exposure`, computed once per worker)."""
        r = self.real
        if r.exposure == "manual" or not r.sensor:
            return r.exposure_s, r.gain_db
        if self._schedule is None:
            p, cam = self.plan, self.plan.camera
            refl = exposure.metered_reflectance(self.scene, cam, p.C_wc, p.pos_w)
            refl = np.where(np.isfinite(refl), refl, np.nanmedian(refl) if np.isfinite(refl).any() else 0.18)
            E = image_sensor.sensor_irradiance_w_m2(refl, r.irradiance_w_m2_nm, r.f_number)
            rate = image_sensor.photons(E, cam.pixel_pitch_m, 1.0, optics.WAVELENGTH_M[1]) * self.spec.qe[1]
            self._schedule = exposure.schedule(
                rate, p.flight.exposure_t, self.spec.full_well_e, r.auto_target, r.auto_max_exposure_s,
                r.auto_time_constant_s,
            )  # fmt: skip
        return float(self._schedule[0][k]), float(self._schedule[1][k])

    def _physical(self, k, rgb, depth):
        r, s = self.real, self.plan.scenario
        lin = colour.linear_from_srgb(rgb)
        if self._shadow is not None:
            lin.reshape(-1, 3)[self._shadow[0]] *= self._shadow[1][:, None]
        g = self._glint(k)
        if g is not None:
            lin.reshape(-1, 3)[self._water[0]] += g[:, None]
        t_exp, gain_db = self.exposure(k)
        if r.motion_blur:
            lin, _ = motion_blur.smear(self.pinhole, lin, depth, self._poses(k, t_exp))
        lin, depth = self._remap(lin, depth)
        if self.field_kernels is not None:
            lin = optics.apply_psf_field(lin, self.field_kernels, self.field_weights)
        elif r.optics:
            lin = optics.apply_psf(lin, self.kernels)
        elif s.render.blur_sigma_px > 0:  # the clean stand-in, on display values as in the clean look
            disp = cv2.GaussianBlur(colour.srgb_from_linear_float(lin), (0, 0), s.render.blur_sigma_px)
            lin = colour.linear_from_srgb_float(disp)
        if not r.sensor:
            if self.relative_illumination is not None:
                lin = lin * self.relative_illumination[..., None]
            if r.bayer:  # the filter array and demosaicing alone, on a noiseless 16-bit signal
                raw = np.rint(np.clip(cfa.mosaic_rggb(lin), 0, 1) * 65535).astype(np.uint16)
                lin = cfa.demosaic(raw).astype(np.float32) / 65535
            out = colour.srgb_from_linear(lin)
            if s.render.noise_sigma_dn > 0:
                rng = sensor_rng(s.seed, "render", k)
                noisy = out + rng.standard_normal(out.shape, dtype=np.float32) * np.float32(s.render.noise_sigma_dn)
                out = np.clip(np.rint(noisy), 0, 255).astype(np.uint8)
            return out, depth
        return self._sensor(k, lin, t_exp, gain_db), depth

    def _sensor(self, k, lin, t_exp, gain_db):
        r, cam, spec = self.real, self.plan.camera, self.spec
        rel = 1.0 if self.relative_illumination is None else self.relative_illumination[..., None]
        E = image_sensor.sensor_irradiance_w_m2(lin, r.irradiance_w_m2_nm, r.f_number, rel)
        ph = image_sensor.photons(E, cam.pixel_pitch_m, t_exp, np.asarray(optics.WAVELENGTH_M, np.float32))
        qe = np.asarray(spec.qe, np.float32)
        rng = sensor_rng(self.plan.scenario.seed, "sensor", k)

        def cap(photons, qe):
            if r.noise_terms:
                return image_sensor.capture(photons, qe, spec, t_exp, gain_db, self.fpn, rng)
            return image_sensor.capture_mean(photons, qe, spec, t_exp, gain_db)  # the same exposure, gain, ADC

        if r.bayer:
            site = cfa.channel_of_site(*ph.shape[:2])
            dn = cfa.demosaic(cap(cfa.mosaic_rggb(ph), qe[site]))
        else:
            dn = cap(ph, qe)
        full = 2**spec.adc_bits - 1 - spec.black_dn
        sig = (dn.astype(np.float32) - np.float32(spec.black_dn)) / np.float32(full)
        return colour.srgb_from_linear(sig * cfa.white_balance_gains(spec.qe))

    def _poses(self, k: int, t_exp: float):
        """``s -> (C_wc, pos_w)`` of the true camera at mid-exposure + ``s`` exposures."""
        t0 = float(self.plan.flight.exposure_t[k])
        return lambda s: self.plan.camera_at(t0 + s * t_exp)[:2]

    def _rolling(self, t: float) -> shutter.RollingFrame:
        """The rolling-shutter pinhole view of the image at time ``t`` (scenegen.camera.shutter)."""
        lo, hi = float(self.times.dt_s.min()), float(self.times.dt_s.max())
        samples = [self.plan.camera_at(t + d) for d in np.linspace(lo, hi, 9)]
        vel_c = np.max([np.abs(C.T @ v) for C, _, v, _ in samples], axis=0)
        omega_c = np.max([np.abs(om) for *_, om in samples], axis=0)
        self.renderer.hold([(C, c) for C, c, _, _ in samples[::4]], t)
        return shutter.render_rolling(
            self.renderer, lambda tt: self.plan.camera_at(tt)[:2], t, self.times, self.pinhole.f_px, (vel_c, omega_c),
            labels=self.masks,
        )  # fmt: skip
