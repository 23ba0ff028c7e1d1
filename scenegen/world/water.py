"""Water: wind-driven waves on the ponds and the sun's glint on them, changing between exposures.

The water parcels of the land cover (``terrain.WATER``) keep their rendered colour (the light
that leaves the water body) and add the sun's light mirrored by the wave facets, the glint:
bright where the facets are tilted to reflect the sun into the camera, moving with the camera
(the mirror angle follows the view) and with the waves (they travel between exposures).

Slope statistics: Cox & Munk (1954, clean sea surface, wind ``U`` in m/s at 12.5 m; we take the
``[wind]`` table's speed, given at crown height, 10-20 m) measured the mean-square slopes
``σ²_up = 3.16e-3 U`` along the wind and ``σ²_cross = 0.003 + 1.92e-3 U`` across it
(``σ² = 0.003 + 5.12e-3 U`` in all), with near-Gaussian slopes. How the slope variance spreads over
wavelengths: Phillips' (1958) saturation range, an elevation spectrum ``∝ k⁻³`` along ``k``, gives
the same slope variance in every octave, from the wind sea's peak wavelength ``λ_p`` down to
``λ_min`` = 4 mm (shorter capillary waves are damped by viscosity within a few wavelengths). The
peak of a pond is fetch-limited (JONSWAP, Hasselmann et al. 1973: ``ω_p = 22 (g² / (U F))^(1/3)``,
``F`` the fetch, at most the fully developed Pierson-Moskowitz peak ``ω_p = 0.877 g / U``): over a
70 m parcel at 3 m/s ``λ_p`` = 0.21 m, at 8 m/s 0.41 m.

Resolvable and statistical: waves longer than ``λ_res`` (4 texels of the terrain texture, the
world's resolution) are drawn as ``N_WAVES`` travelling sinusoids with log-spaced wavenumbers
(seeded jitter within their band), each an equal share of their slope variance, with directions
about down-wind stratified over a wrapped normal whose ``E[cos² φ]`` is Cox and Munk's along-wind
share (isotropic when theirs are equal; at 3 m/s the spread is 73°), moving at the
gravity-capillary phase speed ``ω² = g k + (γ / ρ) k³`` (γ = 0.0728 N/m, ρ = 998 kg/m³), with
seeded phases: the surface is a function of the seed and the time, like the crowns
(:mod:`scenegen.world.wind`). The shorter waves' share of the variance,
``1 − log(λ_p / λ_res) / log(λ_p / λ_min)``, stays statistical: a Gaussian slope distribution
around the resolved slope, along and across the wind so that the totals are Cox and Munk's. A
pixel averages the waves shorter than its ground footprint away (a wave counts fully above two
footprints, not below one, linearly between): their variance joins the statistical part there,
so a coarse camera sees Cox and Munk's smooth glitter and a fine one sees the ripples sparkle
(and no wave aliases into moiré). With paper A's 3 cm texels and 4 cm pixels at 3 m/s over
70 m of water, 7-11 % of the slope variance is in waves a frame resolves.

Glint radiance (Cox & Munk's glitter): ``L = E_sun ρ(θ_i) p(ζ − ∇η) / (4 cos θ_v cos⁴ β)`` with
``ζ`` the slope whose facet mirrors the sun into the camera (its normal the half vector of the sun
and view directions), ``∇η`` the resolved slope at the point, ``p`` the unresolved slope density,
``β`` the facet's tilt, ``θ_v`` the view's zenith angle, ``θ_i`` the incidence on the facet, and
``ρ`` Fresnel's reflectance of water (n = 1.333, unpolarised; 2.0 % at normal incidence), none where a
crown, a building or the relief shades the water (the cast shadows the textures bake, evaluated
at the centres of the texture's 4-texel parcel blocks, once per tile). In the
renderer's linear units (level, sunlit Lambertian ground of albedo ``a`` renders as ``a``,
:mod:`scenegen.world.light`) the glint adds ``π L / E_ref`` with ``E_sun / E_ref = (1 − d) / sin e``
(``d`` the sky's share, ``e`` the sun's elevation); it is spectrally flat (the sun is white here
and water's reflectance varies < 1 % over the visible), zero where the sun is blocked, and can
exceed white: the sensor clips it (full well), the optics and motion blur spread it. At 10:00 in
June (``survey``) the glint is brightest about 35° off nadir: inside the view of a forward look,
at the edge of a nadir frame; a 15° sun (``hard``) mirrors 75° off nadir, outside any nadir view.

What is not modelled: the sky mirrored in the waves (a uniform sky reflects 2-3 % of itself
whatever the slope, well under 1 DN of change), foam and breaking (over 7 m/s of wind on open
water, not on a pond), the waves' height in the depth truth (millimetres to centimetres: depth
is to the mean, level surface of the water parcel as rendered), the waves' shadowing and
hiding of each other (only at grazing angles).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numba
import numpy as np

from ..geometry import camera
from . import parcels, relief

G = 9.81  # m/s^2
SURFACE_TENSION = 0.0728  # N/m, water at 20 C
WATER_DENSITY = 998.0  # kg/m^3
REFRACTIVE_INDEX = 1.333  # water at 550 nm
LAMBDA_MIN_M = 0.004  # the shortest waves that carry slope (viscous cut-off)
N_WAVES = 48  # resolvable sinusoids
RESOLVED_TEXELS = 4.0  # the shortest resolved wavelength, in terrain texels
CALM_MSS = 0.003  # Cox & Munk's mean-square slope of a calm surface (their crosswind intercept)


def cox_munk(wind_mps: float) -> tuple[float, float]:
    """Cox & Munk's mean-square slopes (along the wind, across it) of a clean surface at ``wind_mps``
    (along the wind at least the calm surface's 0.003, their fit's intercept across it)."""
    u = max(float(wind_mps), 0.0)
    return max(3.16e-3 * u, CALM_MSS), CALM_MSS + 1.92e-3 * u


def peak_wavelength_m(wind_mps: float, fetch_m: float) -> float:
    """The wind sea's peak wavelength (m): fetch-limited JONSWAP, at most Pierson-Moskowitz's."""
    u = max(float(wind_mps), 0.1)
    w_fetch = 22.0 * (G * G / (u * fetch_m)) ** (1.0 / 3.0)
    w_pm = 0.877 * G / u
    w = max(w_fetch, w_pm)
    return 2.0 * math.pi * G / (w * w)


def fresnel_reflectance(cos_i, n: float = REFRACTIVE_INDEX) -> np.ndarray:
    """Unpolarised Fresnel reflectance of an air-water surface at incidence ``arccos(cos_i)``."""
    c = np.clip(np.asarray(cos_i, dtype=np.float64), 0.0, 1.0)
    s2 = 1.0 - c * c
    ct = np.sqrt(np.clip(1.0 - s2 / (n * n), 0.0, 1.0))  # cos of the refracted angle
    rs = (c - n * ct) / (c + n * ct)
    rp = (n * c - ct) / (n * c + ct)
    return 0.5 * (rs * rs + rp * rp)


def phase_speed_omega(k) -> np.ndarray:
    """Angular frequency (rad/s) of gravity-capillary waves of wavenumber ``k`` (rad/m), deep water."""
    k = np.asarray(k, dtype=float)
    return np.sqrt(G * k + SURFACE_TENSION / WATER_DENSITY * k**3)


@dataclass(frozen=True)
class Waves:
    """The surface of the ponds: resolvable travelling waves and the slope variance shorter than them."""

    k_w: np.ndarray  # (m, 2) wave vectors (rad/m) in w
    slope_amp: np.ndarray  # (m,) slope amplitude a k of each wave
    omega: np.ndarray  # (m,) angular frequency (rad/s)
    phase: np.ndarray  # (m,) phase at t = 0 (rad)
    down_w: np.ndarray  # (2,) unit vector down-wind in w
    var_up: float  # mean-square slope along the wind of the waves shorter than the resolvable ones
    var_cross: float  # ... across it
    resolved_fraction: float  # share of Cox & Munk's slope variance in the resolvable waves

    @property
    def wavelength_m(self) -> np.ndarray:
        return 2 * math.pi / np.hypot(self.k_w[:, 0], self.k_w[:, 1])

    def shares(self) -> tuple[np.ndarray, np.ndarray]:
        """Each wave's mean-square slope along and across the wind."""
        k = np.hypot(self.k_w[:, 0], self.k_w[:, 1])
        c = (self.k_w @ self.down_w) / np.maximum(k, 1e-12)
        v = self.slope_amp**2 / 2
        return v * c * c, v * (1 - c * c)

    def slopes(self, x, y, t_s: float) -> tuple[np.ndarray, np.ndarray]:
        """The slope ``∇η`` (dη/dx, dη/dy) of the resolvable waves at map points (m) and time ``t_s`` (s)."""
        x = np.asarray(x, dtype=np.float64)
        y = np.asarray(y, dtype=np.float64)
        gx = np.zeros(x.shape)
        gy = np.zeros(x.shape)
        for (kx, ky), a, w, ph in zip(self.k_w, self.slope_amp, self.omega, self.phase, strict=True):
            s = np.sin(kx * x + ky * y - w * t_s + ph)  # η = a cos(.): ∇η = -a k sin(.)
            gx -= (a * kx / math.hypot(kx, ky)) * s
            gy -= (a * ky / math.hypot(kx, ky)) * s
        return gx, gy


def waves(wind_mps: float, wind_to_rad: float, fetch_m: float, texel_m: float, rng: np.random.Generator) -> Waves:
    """The waves of a wind of ``wind_mps`` blowing towards azimuth ``wind_to_rad`` (clockwise from
    north) over ``fetch_m`` of water, resolvable down to ``RESOLVED_TEXELS`` texels (module docstring)."""
    var_up, var_cross = cox_munk(wind_mps)
    total = var_up + var_cross
    lam_p = peak_wavelength_m(wind_mps, fetch_m)
    lam_res = RESOLVED_TEXELS * texel_m
    frac = math.log(lam_p / lam_res) / math.log(lam_p / LAMBDA_MIN_M) if lam_p > lam_res else 0.0
    down = np.array([math.sin(wind_to_rad), math.cos(wind_to_rad)])
    cross = np.array([-down[1], down[0]])
    m = N_WAVES if frac > 0 else 0
    # log-spaced wavenumbers from the peak to the resolution, jittered inside their band
    edges = np.linspace(math.log(2 * math.pi / lam_p), math.log(2 * math.pi / lam_res), m + 1)
    k = np.exp(edges[:-1] + (edges[1:] - edges[:-1]) * rng.random(m))
    # directions about down-wind, stratified over a wrapped normal whose E[cos^2] is Cox and
    # Munk's along-wind share (uniform when they are isotropic), in a seeded order
    r = var_up / total
    if r > 0.5:
        sd = math.sqrt(-0.5 * math.log(2 * r - 1))
        from scipy.special import ndtri

        phi = sd * ndtri((np.arange(m) + 0.5) / m)
    else:
        phi = 2 * math.pi * (np.arange(m) + 0.5) / m
    phi = rng.permutation(phi)
    dirs = np.cos(phi)[:, None] * down[None, :] + np.sin(phi)[:, None] * cross[None, :]
    amp = np.full(m, math.sqrt(2.0 * frac * total / m)) if m else np.zeros(0)
    wv = Waves(k[:, None] * dirs, amp, phase_speed_omega(k), rng.uniform(0.0, 2 * math.pi, m), down, 0.0, 0.0, frac)
    up_i, cross_i = wv.shares()
    # the shorter waves take the rest of each direction's variance (totals are Cox and Munk's)
    return replace(wv, var_up=max(var_up - up_i.sum(), 1e-4), var_cross=max(var_cross - cross_i.sum(), 1e-4))


@numba.njit(cache=True, nogil=True)
def _glint_kernel(p, centre, sun, kx, ky, amp, omega, phase, lam, up_i, cross_i, down, var_up0, var_cross0,
                  t_s, sun_over_ref, sunlit, footprint, n_water):  # fmt: skip
    n, m = p.shape[0], len(kx)
    out = np.zeros(n, dtype=np.float32)
    dx = np.empty(m)
    dy = np.empty(m)
    for i in range(m):
        kk = math.sqrt(kx[i] * kx[i] + ky[i] * ky[i])
        dx[i] = kx[i] / kk
        dy[i] = ky[i] / kk
    for j in range(n):
        if sunlit[j] <= 0.0:  # in a cast shadow: no glint
            continue
        c = centre[j % centre.shape[0]]
        vx, vy, vz = c[0] - p[j, 0], c[1] - p[j, 1], c[2] - p[j, 2]
        r = math.sqrt(vx * vx + vy * vy + vz * vz)
        vx, vy, vz = vx / r, vy / r, vz / r
        if vz <= 0.0 or sun[2] <= 0.0:
            continue
        hx, hy, hz = vx + sun[0], vy + sun[1], vz + sun[2]
        r = math.sqrt(hx * hx + hy * hy + hz * hz)
        hx, hy, hz = hx / r, hy / r, max(hz / r, 1e-6)
        zx, zy = -hx / hz, -hy / hz  # the slope that mirrors the sun into the camera
        vu, vc = var_up0, var_cross0
        for i in range(m):
            w = 1.0
            if footprint[0] > 0.0:  # what the pixel averages away is statistical there
                w = min(max(lam[i] / footprint[j] - 1.0, 0.0), 1.0)
                lost = 1.0 - w * w
                vu += lost * up_i[i]
                vc += lost * cross_i[i]
            if w > 0.0:  # η = a cos(k.x - ωt + φ): ∇η = -a k sin(.)
                sn = w * amp[i] * math.sin(kx[i] * p[j, 0] + ky[i] * p[j, 1] - omega[i] * t_s + phase[i])
                zx += sn * dx[i]
                zy += sn * dy[i]
        du = zx * down[0] + zy * down[1]
        dc = -zx * down[1] + zy * down[0]
        pdf = math.exp(-0.5 * (du * du / vu + dc * dc / vc)) / (2.0 * math.pi * math.sqrt(vu * vc))
        # Fresnel's unpolarised reflectance at the facet's incidence
        ci = min(max(hx * sun[0] + hy * sun[1] + hz * sun[2], 0.0), 1.0)
        ct = math.sqrt(max(1.0 - (1.0 - ci * ci) / (n_water * n_water), 0.0))
        rs = (ci - n_water * ct) / (ci + n_water * ct)
        rp = (n_water * ci - ct) / (n_water * ci + ct)
        rho = 0.5 * (rs * rs + rp * rp)
        out[j] = math.pi * sun_over_ref * rho * pdf / (4.0 * vz * hz**4) * sunlit[j]
    return out


def glint(
    wv: Waves, points_w, centre_w, t_s: float, sun_w, sun_over_ref: float, sunlit=None, footprint_m=None,
) -> np.ndarray:  # fmt: skip
    """The glint (linear units, module docstring) at water points ``(n, 3)`` seen from the camera
    centre ``centre_w`` (3,) (or one per point, (n, 3)) at time ``t_s``; ``sun_w`` the unit vector
    to the sun, ``sun_over_ref`` = ``E_sun / E_ref``, ``sunlit`` (n,) in [0, 1] (1: the sun reaches
    the point), ``footprint_m`` (n,) each pixel's ground footprint (None: every wave resolved, as
    the world has them)."""
    p = np.ascontiguousarray(points_w, dtype=np.float64).reshape(-1, 3)
    n = len(p)
    lit = np.ones(n) if sunlit is None else np.ascontiguousarray(sunlit, dtype=np.float64)
    fp = np.zeros(1) if footprint_m is None else np.ascontiguousarray(footprint_m, dtype=np.float64)
    up_i, cross_i = wv.shares()
    return _glint_kernel(
        p, np.ascontiguousarray(centre_w, dtype=np.float64).reshape(-1, 3), np.asarray(sun_w, dtype=np.float64),
        np.ascontiguousarray(wv.k_w[:, 0]), np.ascontiguousarray(wv.k_w[:, 1]), wv.slope_amp, wv.omega, wv.phase,
        wv.wavelength_m, up_i, cross_i, wv.down_w, wv.var_up, wv.var_cross, float(t_s), float(sun_over_ref), lit,
        fp, REFRACTIVE_INDEX,
    )  # fmt: skip


def glint_statistical(wv: Waves, points_w, centre_w, sun_w, sun_over_ref: float) -> np.ndarray:
    """Cox & Munk's mean glint with every slope statistical (the resolvable waves' variance added
    to the shorter ones'): what :func:`glint` averages to over many waves."""
    up_i, cross_i = wv.shares()
    flat = replace(wv, k_w=wv.k_w[:0], slope_amp=wv.slope_amp[:0], omega=wv.omega[:0], phase=wv.phase[:0],
                   var_up=wv.var_up + up_i.sum(), var_cross=wv.var_cross + cross_i.sum())  # fmt: skip
    return glint(flat, points_w, centre_w, 0.0, sun_w, sun_over_ref)


# ----------------------------------------------------------------------------- a frame's ponds


@numba.njit(cache=True, nogil=True)
def _lookup_blocks(x, y, qt, nb, i0, j0, nj, which, tabs, out):
    """``out[p]`` = the value of point p's parcel block in its tile's table (``which``: the table
    of each tile of the window from (i0, j0), -1 for none; blocks as :meth:`PondMap._blocks`)."""
    for p in range(len(x)):
        bx = np.int64(np.floor(x[p] / qt))
        by = np.int64(np.ceil(y[p] / qt))
        ti = bx // nb
        tj = (by - 1) // nb
        w = which[(ti - i0) * nj + (tj - j0)]
        if w >= 0:
            out[p] = tabs[w, by - 1 - tj * nb, bx - ti * nb]


@numba.njit(cache=True, nogil=True)
def _ground_xy(depth, f, cx, cy, R, c):
    """``(x_min, x_max, y_min, y_max)`` (m) of the ground points of a view's finite depths (NaN
    without any), each point as :func:`_water_pixels` computes it."""
    h, w = depth.shape
    x0 = y0 = np.inf
    x1 = y1 = -np.inf
    for v in range(h):
        ry = (v - cy) / f
        for u in range(w):
            d = np.float64(depth[v, u])
            if np.isfinite(d):
                rx = (u - cx) / f
                x = c[0] + d * (R[0, 0] * rx + R[0, 1] * ry + R[0, 2])
                y = c[1] + d * (R[1, 0] * rx + R[1, 1] * ry + R[1, 2])
                x0, x1, y0, y1 = min(x0, x), max(x1, x), min(y0, y), max(y1, y)
    if x0 > x1:
        return np.full(4, np.nan)
    return np.array([x0, x1, y0, y1])


@numba.njit(cache=True, nogil=True)
def _water_pixels(depth, f, cx, cy, R, c, qt, nb, i0, j0, nj, which, tabs):
    """The pixels of finite ``depth`` (h, w) whose ground point's parcel block is water, as flat
    indices, and those points' x and y (m): ``c + d (R[:, 0] rx + R[:, 1] ry + R[:, 2])`` in
    float64 with ``rx = (u - cx) / f``, looked up as :func:`_lookup_blocks` (compiled: the bits
    of the vectorised form, without its temporaries)."""
    h, w = depth.shape
    cap = 1024
    flat = np.empty(cap, dtype=np.int64)
    xs = np.empty(cap)
    ys = np.empty(cap)
    n = 0
    for v in range(h):
        ry = (v - cy) / f
        for u in range(w):
            d = np.float64(depth[v, u])
            if not np.isfinite(d):
                continue
            rx = (u - cx) / f
            x = c[0] + d * (R[0, 0] * rx + R[0, 1] * ry + R[0, 2])
            y = c[1] + d * (R[1, 0] * rx + R[1, 1] * ry + R[1, 2])
            bx = np.int64(np.floor(x / qt))
            by = np.int64(np.ceil(y / qt))
            ti = bx // nb
            tj = (by - 1) // nb
            k = which[(ti - i0) * nj + (tj - j0)]
            if k < 0 or not tabs[k, by - 1 - tj * nb, bx - ti * nb] > 0:
                continue
            if n == cap:
                cap *= 2
                flat2, xs2, ys2 = np.empty(cap, dtype=np.int64), np.empty(cap), np.empty(cap)
                flat2[:n], xs2[:n], ys2[:n] = flat[:n], xs[:n], ys[:n]
                flat, xs, ys = flat2, xs2, ys2
            flat[n], xs[n], ys[n] = v * w + u, x, y
            n += 1
    return flat[:n].copy(), xs[:n].copy(), ys[:n].copy()


class PondMap:
    """Which blocks of the texture's parcel grid are water, per tile (the land cover as
    :func:`scenegen.world.parcels.water_parcel_points` evaluates it at the blocks' centres, so exactly
    the texture's), made once per tile and kept: a frame's pixels look theirs up."""

    def __init__(self, spec, scene=None):
        self.spec = spec
        self.scene = scene  # a SceneModel whose sun and cast shadows light the glint (None: unshadowed)
        self.q = parcels.parcel_grid(spec)
        self.nb = spec.tile_texels // self.q  # blocks along a tile side
        self._tiles: dict = {}
        self._sun: dict = {}

    def _blocks(self, x, y):
        """Block column (from the west) and row (1-based from the south, its north edge) of points."""
        qt = self.q * self.spec.texel_m
        return np.floor(x / qt).astype(np.int64), np.ceil(y / qt).astype(np.int64)

    def tile(self, i: int, j: int) -> np.ndarray | None:
        """(nb, nb) water flags of tile (i, j)'s blocks, rows from the south; None: no water."""
        key = (i, j)
        if key not in self._tiles:
            spec, q, nb, t = self.spec, self.q, self.nb, self.spec.texel_m
            S = spec.tile_m
            m = None
            if parcels.water_near(spec, i * S, (i + 1) * S, j * S, (j + 1) * S):
                cols = i * nb + np.arange(nb)
                rows = j * nb + 1 + np.arange(nb)
                X, Y = np.meshgrid((q * cols + q // 2 + 0.5) * t, (q * rows - q // 2 - 0.5) * t)
                m = parcels.water_parcel_points(spec, X, Y)
                if not m.any():
                    m = None
            self._tiles[key] = m
        return self._tiles[key]

    def wet_tiles(self, x, y) -> bool:
        """Whether any tile the points (m) fall in holds water."""
        bx, by = self._blocks(np.asarray(x, dtype=float), np.asarray(y, dtype=float))
        tiles = set(zip((bx // self.nb).tolist(), ((by - 1) // self.nb).tolist(), strict=True))
        return any(self.tile(i, j) is not None for i, j in tiles)

    def _lookup(self, x, y, table) -> np.ndarray | None:
        """``table(i, j)``'s value (an (nb, nb) array, rows from the south, or None) at the block
        of each point (m), float32; None where every tile's table is None."""
        x = np.ascontiguousarray(x, dtype=np.float64).reshape(-1)
        y = np.ascontiguousarray(y, dtype=np.float64).reshape(-1)
        if not x.size:
            return None
        win = self.window(x.min(), x.max(), y.min(), y.max(), table)
        if win is None:
            return None
        out = np.zeros(len(x), dtype=np.float32)
        _lookup_blocks(x, y, self.q * self.spec.texel_m, self.nb, *win, out)
        return out

    def window(self, x_min, x_max, y_min, y_max, table):
        """The tiles points within these bounds (m) fall in, with a margin of one for the blocks
        on their edges, as :func:`_lookup_blocks` takes them: ``(i0, j0, nj, which, tabs)``, the
        tables of ``table(i, j)`` stacked (float32) and ``which`` each tile's (-1: None); None
        when every table is None."""
        S = self.spec.tile_m
        i0, i1 = int(np.floor(x_min / S)) - 1, int(np.floor(x_max / S)) + 1
        j0, j1 = int(np.floor(y_min / S)) - 1, int(np.floor(y_max / S)) + 1
        nj = j1 - j0 + 1
        tabs, which = [], np.full((i1 - i0 + 1) * nj, -1, dtype=np.int64)
        for c in range(len(which)):
            t = table(i0 + c // nj, j0 + c % nj)
            if t is not None:
                which[c] = len(tabs)
                tabs.append(np.asarray(t, dtype=np.float32))
        if not tabs:
            return None
        return i0, j0, nj, which, np.stack(tabs)

    def water_parcel(self, x, y) -> np.ndarray:
        """True where the land cover at points (m) is water (roads not considered)."""
        out = self._lookup(x, y, self.tile)
        return np.zeros(np.shape(x), dtype=bool) if out is None else (out > 0).reshape(np.shape(x))

    def sun_tile(self, i: int, j: int) -> np.ndarray | None:
        """(nb, nb) share of the sun reaching tile (i, j)'s water blocks (at their centres, on the
        terrain surface: the crowns', buildings' and relief's cast shadows, as the textures bake
        them); None where the tile has no water or the scene no cast shadows."""
        key = (i, j)
        if key not in self._sun:
            m, out = self.tile(i, j), None
            lit = None if self.scene is None else self.scene.lighting
            if m is not None and lit is not None and lit.shadows:
                q, nb, t = self.q, self.nb, self.spec.texel_m
                r, c = np.nonzero(m)
                x = (q * (i * nb + c) + q // 2 + 0.5) * t
                y = (q * (j * nb + 1 + r) - q // 2 - 0.5) * t
                pts = np.column_stack([x, y, relief.surface_height(self.spec, x, y)])
                up = np.zeros_like(pts)
                up[:, 2] = 1.0
                ratio = self.scene.shading(i, j)(pts, up)
                d = lit.diffuse_fraction
                out = np.ones((nb, nb), dtype=np.float32)
                out[r, c] = np.clip((ratio - d) / max(1.0 - d, 1e-9), 0.0, 1.0)
            self._sun[key] = out
        return self._sun[key]

    def sunlit(self, x, y) -> np.ndarray:
        """The share of the sun reaching water points (m) (:meth:`sun_tile`; 1 without shadows)."""
        out = self._lookup(x, y, self.sun_tile)
        return np.ones(np.shape(x)) if out is None else out.astype(np.float64).reshape(np.shape(x))


def in_view(ponds: PondMap, cam, C_wc, pos_w, depth, exclusions=()) -> tuple[np.ndarray, np.ndarray] | None:
    """The pixels of a pinhole view that show water, as flat indices into ``depth`` (h, w), and
    their points in w (n, 3); None when no water parcel reaches the view.

    A pixel shows water when its depth puts it on the terrain surface (not on a crown, a roof or
    a car above it; within 0.3 m, the depth buffer's resolution at these ranges), the texture
    there is water (:func:`scenegen.world.parcels.water_points`, through ``ponds``) and no marker lies
    on it."""
    spec = ponds.spec
    w = depth.shape[1]
    f, cx, cy = cam.f_px, cam.cx_px, cam.cy_px
    R = np.asarray(C_wc, dtype=np.float64)
    c = np.asarray(pos_w, dtype=np.float64)

    # the tiles a coarse grid of the view's pixels falls in (with a margin): any water there?
    box = camera.view_box_w(cam, R, c, depth)
    if box is None:
        return None
    S = spec.tile_m
    x0, x1, y0, y1 = box[0] - S, box[1] + S, box[2] - S, box[3] + S
    gx, gy = np.meshgrid(np.arange(x0, x1 + S, S), np.arange(y0, y1 + S, S))
    if not ponds.wet_tiles(gx.ravel(), gy.ravel()):
        return None
    dep = np.ascontiguousarray(depth)
    bounds = _ground_xy(dep, float(f), float(cx), float(cy), R, c)
    if not np.isfinite(bounds).all():
        return None  # no finite depth
    win = ponds.window(*bounds, ponds.tile)
    if win is None:
        return None
    flat, x, y = _water_pixels(dep, float(f), float(cx), float(cy), R, c, ponds.q * spec.texel_m, ponds.nb, *win)
    dry = parcels.on_road(spec, x, y)
    flat = flat[~dry]
    if not len(flat):
        return None
    vv, uu = np.divmod(flat, w)
    p = camera.points_w(cam, R, c, np.column_stack([uu, vv]), depth.ravel()[flat].astype(np.float64))
    keep = np.abs(p[:, 2] - relief.surface_height(spec, p[:, 0], p[:, 1])) < 0.3
    x0, x1, y0, y1 = p[:, 0].min(), p[:, 0].max(), p[:, 1].min(), p[:, 1].max()
    for mx, my, r in exclusions:
        if x0 - r <= mx <= x1 + r and y0 - r <= my <= y1 + r:
            keep &= (p[:, 0] - mx) ** 2 + (p[:, 1] - my) ** 2 > r * r
    if not keep.any():
        return None
    return flat[keep], p[keep]
