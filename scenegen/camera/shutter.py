"""Rolling shutter: the image drawn line by line, each line at its own time and pose.

The renderer draws **bands** of lines, each at the camera's true pose at the band's middle time
(the exact trajectory, not a warp of a global-shutter frame), and keeps of each band the pixels
whose line time falls in it. A pixel then shows the world from a pose at most half a band's
duration ``D`` away from its line's; the pixel of any world point moves at most ``s`` px/s, so
the image is everywhere within ``s D / 2`` of the exact rolling-shutter image. With the camera's
velocity ``v_c`` and angular rate ``omega`` in its own axes, the normalised image radius ``rho``
of the view's corners, the nearest depth ``Z`` and the lens's largest stretch ``J`` (sensor
pixels per pinhole pixel), a point's image moves (``docs/rolling-shutter.md`` derives it)

    s <= J f ( (|v_c,xy| + rho |v_c,z|) / Z  +  sqrt(2) (1 + rho^2) |omega| )   (px/s)

and a band lasts ``D = 2 eps / s``, ``eps`` = :data:`BOUND_PX` (0.02 px). ``Z`` is measured, not
assumed: each band is drawn with a margin of lines on both sides, its nearest depth taken there
(anything nearer that the band's lines show at their own poses is within the margin), and the
band drawn again shorter when that depth breaks the bound; the next band starts from it.

With distortion the pinhole view is remapped into the sensor afterwards; a pinhole pixel's time
is that of the sensor line it lands on, so the bands are curved strips of the pinhole view.

Readout times of real cameras (:data:`READOUT_MS`) are measured ones, each with its source.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..geometry import camera as camera_mod
from ..geometry.camera import Camera
from ..geometry.rolling import timing_of

BOUND_PX = 0.02  # the largest distance (sensor px) of the drawn image from the exact rolling-shutter one
MARGIN_LINES = 3  # lines drawn on both sides of a band, where its nearest depth is measured
Z_HEADROOM = 0.95  # the next band is planned for a depth this much nearer than the last one's (fewer redraws)
WINDOW_LINES = 32  # lines of every band's window (one size: OSMesa makes a new context for a new size)

# Measured readout times (ms, first line to last), by the camera's EXIF Make and Model. Source:
# OpenDroneMap, opendm/rollingshutter.py (RS_DATABASE, measured with the LED method of
# github.com/OpenDroneMap/RSCalibration), as of ODM 3.x.
READOUT_MS = {
    "dji-fc6310": 33.0,  # DJI Phantom 4 Professional (ODM: 'dji fc6310')
    "dji-fc330": 33.0,  # DJI Phantom 4 (ODM: 'dji fc330')
    "dji-fc300x": 33.0,  # DJI Phantom 3 Professional (ODM: 'dji fc300x')
    "dji-fc350": 30.0,  # DJI Inspire 1 (ODM: 'dji fc350')
    "dji-fc3170": 27.0,  # DJI Mavic Air 2 (ODM: 'dji fc3170')
    "dji-fc2103": 32.0,  # DJI Mavic Air 1 (ODM: 'dji fc2103')
    "dji-fc220": 64.0,  # DJI Mavic Pro (ODM: 'dji fc220')
    "dji-phantom-vision-fc200": 74.0,  # DJI Phantom 2 Vision (ODM: 'dji phantom vision fc200')
    "autel-xt701": 25.0,  # Autel EVO II 8K (ODM: 'autel robotics xt701')
    "gopro-hero4-black": 30.0,  # GoPro Hero 4 Black (ODM: 'gopro hero4 black')
}


def readout_ms(readout_ms: float, camera: str) -> float:
    """The readout time (ms): the one given, else the named camera's from :data:`READOUT_MS`."""
    if readout_ms > 0:
        return float(readout_ms)
    if camera not in READOUT_MS:
        raise ValueError(f"camera.readout_camera: expected one of {', '.join(sorted(READOUT_MS))}, got {camera!r}")
    return READOUT_MS[camera]


@dataclass(frozen=True)
class PixelTimes:
    """The line time of every pixel of the renderer's pinhole view, and its lines' ranges."""

    dt_s: np.ndarray  # (h, w) float64: time of the sensor line each pinhole pixel lands on (s)
    by_rows: bool  # True: bands are sets of pinhole rows (row readout), else of columns
    line_lo_s: np.ndarray  # per pinhole row (or column): the earliest and latest time in it (s)
    line_hi_s: np.ndarray
    stretch: float  # J: the largest sensor px per pinhole px (1 without distortion)
    rho: float  # the largest normalised radius of the pinhole view's corners


def pixel_times(cam: Camera, pinhole: Camera) -> PixelTimes:
    """:class:`PixelTimes` of the pinhole view ``pinhole`` that is remapped into ``cam``."""
    timing = timing_of(cam)
    h, w = pinhole.height_px, pinhole.width_px
    f = pinhole.f_px
    xn = (np.arange(w) - pinhole.cx_px) / f
    yn = (np.arange(h) - pinhole.cy_px) / f
    by_rows = timing.direction in ("top-down", "bottom-up")
    stretch = 1.0
    if cam.has_distortion:
        X, Y = np.meshgrid(xn, yn)
        d = camera_mod.distort_normalised(cam, np.stack([X, Y], axis=-1))
        uv = np.stack([cam.f_px * d[..., 0] + cam.cx_px, cam.f_px * d[..., 1] + cam.cy_px], axis=-1)
        dt = timing.dt_s(uv.reshape(-1, 2)).reshape(h, w)
        g = np.stack(np.meshgrid(np.linspace(xn[0], xn[-1], 33), np.linspace(yn[0], yn[-1], 33)), -1).reshape(-1, 2)
        e = 1e-6
        jx = (camera_mod.distort_normalised(cam, g + [e, 0]) - camera_mod.distort_normalised(cam, g - [e, 0])) / (2 * e)
        jy = (camera_mod.distort_normalised(cam, g + [0, e]) - camera_mod.distort_normalised(cam, g - [0, e])) / (2 * e)
        stretch = float(np.linalg.norm(np.stack([jx, jy], axis=-1), ord=2, axis=(1, 2)).max() * cam.f_px / f)
    else:
        uv = np.stack(np.meshgrid(np.arange(w, dtype=float), np.arange(h, dtype=float)), -1).reshape(-1, 2)
        dt = timing.dt_s(uv).reshape(h, w)
    rho = float(np.hypot(max(abs(xn[0]), abs(xn[-1])), max(abs(yn[0]), abs(yn[-1]))))
    ax = 1 if by_rows else 0
    return PixelTimes(dt, by_rows, dt.min(axis=ax), dt.max(axis=ax), stretch, rho)


def image_speed_px_s(f_px: float, times: PixelTimes, vel_c, omega_c, depth_m: float) -> float:
    """The bound ``s`` (sensor px/s, module docstring) on how fast any point's image moves, for
    the camera's velocities (the largest over the readout) and the nearest depth ``depth_m``."""
    v = np.asarray(vel_c, dtype=float)
    trans = (np.hypot(v[0], v[1]) + times.rho * abs(v[2])) / depth_m if np.isfinite(depth_m) else 0.0
    rot = np.sqrt(2.0) * (1.0 + times.rho**2) * float(np.linalg.norm(omega_c))
    return times.stretch * f_px * (trans + rot)


@dataclass(frozen=True)
class RollingFrame:
    """A rolling-shutter view: what the renderer drew, and how."""

    rgb: np.ndarray  # (h, w, 3) uint8, the pinhole view
    depth: np.ndarray  # (h, w) float32 z-depth along each pixel's own line's optical axis (m)
    labels: np.ndarray | None  # (h, w) uint8 cause codes, when asked for
    bands: int  # bands kept
    draws: int  # bands drawn (a band drawn again shorter counts twice)
    bound_px: float  # the largest remaining error of any band (sensor px; <= BOUND_PX)


def render_rolling(renderer, pose_at, t_s: float, times: PixelTimes, f_px: float, speeds, labels: bool = False):
    """The rolling-shutter view of the image at time ``t_s`` (s): ``pose_at(t) -> (C_wc, pos_w)``
    is the camera's exact pose, ``speeds = (|v_c|, |omega|)``: the camera's velocity (3,) in its
    axes and angular rate (3,), their largest components over the readout; ``renderer`` a
    :class:`scenegen.render.Renderer` holding the tiles of every band's view. Returns a
    :class:`RollingFrame`."""
    vel_c, omega_c = speeds
    dt = times.dt_s
    h, w = dt.shape
    rgb = np.zeros((h, w, 3), np.uint8)
    depth = np.full((h, w), np.inf, np.float32)
    lab = np.zeros((h, w), np.uint8) if labels else None
    lo, hi = float(dt.min()), float(dt.max())
    n_lines = h if times.by_rows else w
    # a band's lines and margins fit its window: the longest band, from the time per line and
    # the spread of times within a line (the distortion's curvature)
    step = float(np.median(np.abs(np.diff(times.line_lo_s)))) if n_lines > 1 else hi - lo
    spread = float(np.max(times.line_hi_s - times.line_lo_s))
    longest = max((WINDOW_LINES - 2 * MARGIN_LINES - 2) * step - spread, step)
    z_est = renderer.near_m
    a, bands, draws, worst = lo, 0, 0, 0.0
    while a <= hi:
        dur = min(2.0 * BOUND_PX / max(image_speed_px_s(f_px, times, vel_c, omega_c, z_est), 1e-9), longest)
        b = a + dur
        last = b >= hi
        lines = np.nonzero((times.line_hi_s >= a) & (times.line_lo_s <= b))[0]
        l0 = min(max(int(lines[0]) - MARGIN_LINES, 0), max(n_lines - WINDOW_LINES, 0))
        if int(lines[-1]) + MARGIN_LINES >= l0 + WINDOW_LINES and l0 + WINDOW_LINES < n_lines:
            raise RuntimeError(f"rolling shutter: a band of lines {lines[0]}-{lines[-1]} exceeds its window")
        win = (0, l0, w, WINDOW_LINES) if times.by_rows else (l0, 0, WINDOW_LINES, h)
        C_wc, pos_w = pose_at(t_s + 0.5 * (a + min(b, hi)))
        c, d, la = renderer.window(C_wc, pos_w, *win, labels=labels)
        draws += 1
        fin = d[np.isfinite(d)]
        z_min = float(fin.min()) if fin.size else np.inf
        err = 0.5 * (min(b, hi) - a) * image_speed_px_s(f_px, times, vel_c, omega_c, z_min)
        if err > BOUND_PX * (1 + 1e-9) and z_min < z_est:
            z_est = Z_HEADROOM * z_min  # something nearer than assumed: the same band, shorter
            continue
        x0, y0, ww, hh = win
        ww, hh = min(ww, w - x0), min(hh, h - y0)  # the image's own pixels of the window
        # only the band's own lines can keep a pixel (every other line's times are outside it)
        k0, k1 = int(lines[0]) - l0, int(lines[-1]) + 1 - l0
        if times.by_rows:
            c, d, la = c[k0:k1, :ww], d[k0:k1, :ww], (la[k0:k1, :ww] if labels else None)
            y0, hh = y0 + k0, k1 - k0
        else:
            c, d, la = c[:hh, k0:k1], d[:hh, k0:k1], (la[:hh, k0:k1] if labels else None)
            x0, ww = x0 + k0, k1 - k0
        sub = dt[y0 : y0 + hh, x0 : x0 + ww]
        keep = (sub >= a) & ((sub <= b) if last else (sub < b))
        rgb[y0 : y0 + hh, x0 : x0 + ww][keep] = c[keep]
        depth[y0 : y0 + hh, x0 : x0 + ww][keep] = d[keep]
        if labels:
            lab[y0 : y0 + hh, x0 : x0 + ww][keep] = la[keep]
        bands += 1
        worst = max(worst, err)
        z_est = Z_HEADROOM * z_min if np.isfinite(z_min) else z_est
        if last:
            break
        a = b
    return RollingFrame(rgb, depth, lab, bands, draws, worst)
