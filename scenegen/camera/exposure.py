"""Auto-exposure along the flight: the camera's meter and its controller.

A machine-vision camera's auto-exposure meters the scene's mean signal and moves exposure
time and gain towards the setting that puts it at a target fraction of full scale, with a
time constant (it does not jump to the new setting at the next frame), so exposure and gain
drift along a flight as the ground under it gets brighter or darker.

- **Meter** (:func:`metered_reflectance`): the scene the renderer will draw, read on a grid of
  rays from the true camera at mid-exposure (``METER_GRID`` = 24 x 20 pixels spread over the
  frame, a real camera's metering grid). Each ray meets the terrain (the continuous relief;
  trees and buildings are ignored) and reads the green channel of the tile's texture there at
  ``METER_TEXELS`` per tile, shaded as the render is (the clean hillshade, or the sun, sky and
  cast shadows of :mod:`scenegen.world.light`), as linear reflectance. Read from the geometry, not
  the rendered pixels, so the whole flight's schedule exists before any frame is rendered:
  every worker and every resumed run give a frame the same exposure.
- **Controller** (:func:`schedule`): the wanted total exposure (time x gain, so that the
  metered mean photo-signal sits at ``target`` of the full well) is followed in log space by a
  first-order lag, ``L_k = L_{k-1} + (1 - exp(-dt / tau)) (W_k - L_{k-1})``, converged on the
  first frame; then split into the exposure first (up to the blur budget), then the gain (up
  to 24 dB), as a camera's auto-exposure does. ``tau = 0`` follows every frame
  at once.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from .. import colour
from ..geometry.camera import Camera, rays_c
from ..world import relief, terrain, texture

METER_GRID = (24, 20)  # metering points across and down the frame
METER_TEXELS = 64  # texels per tile of the meter's coarse texture
MAX_GAIN_DB = 24.0


def meter_rays_c(cam: Camera) -> np.ndarray:
    """The metering rays ``(n, 3)`` in frame c (unit z), a grid over the frame's pixels."""
    nu, nv = METER_GRID
    u = (np.arange(nu) + 0.5) * cam.width_px / nu
    v = (np.arange(nv) + 0.5) * cam.height_px / nv
    U, V = np.meshgrid(u, v)
    return rays_c(cam, np.column_stack([U.ravel(), V.ravel()]))


def ground_hits(spec: terrain.TerrainSpec, C_wc, pos_w, rays_c_: np.ndarray, iterations: int = 6) -> np.ndarray:
    """Where rays from a camera at ``pos_w`` (m) with attitude ``C_wc`` meet the relief: ``(n, 3)``
    in w (m), NaN for rays that do not point down. Fixed-point iteration on the ray's length."""
    d = rays_c_ @ np.asarray(C_wc).T
    down = d[:, 2] < -1e-6
    z = np.zeros(len(d))
    s = np.full(len(d), np.nan)
    for _ in range(iterations):
        s = np.where(down, (z - pos_w[2]) / np.where(down, d[:, 2], -1.0), np.nan)
        xy = pos_w[:2] + s[:, None] * d[:, :2]
        z = np.where(down, relief.height_points(spec, np.nan_to_num(xy[:, 0]), np.nan_to_num(xy[:, 1])), 0.0)
    return np.where(down[:, None], pos_w + s[:, None] * d, np.nan)


class Meter:
    """The meter of one scene: coarse shaded tile textures, built on demand and kept."""

    def __init__(self, scene, cam: Camera):
        self.scene = scene
        self.rays = meter_rays_c(cam)
        self._tiles: dict[tuple[int, int], np.ndarray] = {}

    def _green(self, i: int, j: int) -> np.ndarray:
        if (i, j) not in self._tiles:
            sc = self.scene
            spec = sc.spec
            coarse = dataclasses.replace(spec, tile_texels=METER_TEXELS, texel_m=spec.tile_m / METER_TEXELS)
            shading = sc.shading(i, j) if sc.lighting is not None else None
            tex = texture.tile_texture(coarse, i, j, shading=shading)
            self._tiles[(i, j)] = colour.linear_from_srgb(tex[..., 1:2])[..., 0]
        return self._tiles[(i, j)]

    def reflectance(self, C_wc, pos_w) -> float:
        """Mean linear green reflectance of the ground the frame sees (the metered scene)."""
        spec = self.scene.spec
        S = spec.tile_m
        P = ground_hits(spec, C_wc, np.asarray(pos_w, dtype=float), self.rays)
        P = P[np.isfinite(P[:, 0])]
        if not len(P):
            return float("nan")
        i = np.floor(P[:, 0] / S).astype(int)
        j = np.floor(P[:, 1] / S).astype(int)
        vals = np.empty(len(P))
        for key in set(zip(i.tolist(), j.tolist())):
            sel = (i == key[0]) & (j == key[1])
            g = self._green(*key)
            c = np.clip(((P[sel, 0] - key[0] * S) / S * METER_TEXELS).astype(int), 0, METER_TEXELS - 1)
            r = np.clip(((key[1] * S + S - P[sel, 1]) / S * METER_TEXELS).astype(int), 0, METER_TEXELS - 1)
            vals[sel] = g[r, c]
        return float(vals.mean())


def metered_reflectance(scene, cam: Camera, C_wc, pos_w) -> np.ndarray:
    """``(m,)`` metered mean reflectance of every frame (``C_wc (m, 3, 3)``, ``pos_w (m, 3)``)."""
    meter = Meter(scene, cam)
    return np.array([meter.reflectance(C_wc[k], pos_w[k]) for k in range(len(pos_w))])


def schedule(rate_e_per_s, t_s, full_well_e: float, target: float, max_exposure_s: float, tau_s: float,
             min_exposure_s: float = 2e-5) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """Exposure time (s) and gain (dB) of every frame: ``rate_e_per_s (m,)`` the metered mean
    photo-signal per second of exposure at unit gain (e-/s), ``t_s (m,)`` the frame times."""
    rate = np.maximum(np.asarray(rate_e_per_s, dtype=float), 1e-9)
    t = np.asarray(t_s, dtype=float)
    want = np.log(target * full_well_e / rate)  # log of exposure x linear gain wanted (s)
    lo = math.log(min_exposure_s)
    hi = math.log(max_exposure_s) + MAX_GAIN_DB / 20 * math.log(10)
    want = np.clip(want, lo, hi)
    L = np.empty_like(want)
    L[0] = want[0]
    for k in range(1, len(want)):
        a = 1.0 if tau_s <= 0 else 1.0 - math.exp(-max(t[k] - t[k - 1], 0.0) / tau_s)
        L[k] = L[k - 1] + a * (want[k] - L[k - 1])
    total = np.exp(L)
    exposure = np.clip(total, min_exposure_s, max_exposure_s)
    gain_db = np.clip(20 * np.log10(np.maximum(total / exposure, 1.0)), 0.0, MAX_GAIN_DB)
    return exposure, gain_db
