"""Texture statistics of the land cover, per class: contrast and power spectrum of what the
renderer paints, to set against those of photographs.

    python -m benchmarks.studies.texture_stats [SCENARIO] [--tiles 6] [--patch 64] [--land-cover]

Reads the clean look's tile textures (``scenegen.world.texture.tile_texture``, no shading: the
albedo pattern alone; ``--land-cover``: the meadow, soil and roads painted to the
photographs' statistics, :mod:`scenegen.world.land_cover`, as survey and hard have them) of a
``tiles x tiles`` block of the scenario's world, cuts ``patch x patch`` texel windows that
lie wholly in one land-cover class and off the roads, and prints per class: the number of
windows, the mean linear luminance (0-1), the RMS contrast (standard deviation over mean of
the linear luminance inside a window, the median over windows), and the slope of the
radially averaged power spectrum ``P(f) ~ f^-a`` of the windows' luminance (Hann-windowed)
over three bands: wavelengths of 4-32, 8-32 and 2-4 texels (the bands
``benchmarks.studies.aerial_stats`` measures on photographs). Roads are a row of their own
(windows wholly on asphalt, whatever the class under them). Photographs of natural scenes
have ``a`` near 2 at every scale (Field 1987; van der Schaaf and van Hateren 1996: 1.88 +-
0.43 over 276 images; Tolhurst et al. 1992: 1.6-3.0 from amplitude slopes of -0.8 to -1.5),
a white-noise speckle 0.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys

import numpy as np

from scenegen import scenario
from scenegen.colour import linear_from_srgb
from scenegen.plan import make_plan
from scenegen.world.parcels import landcover_points, on_road
from scenegen.world.terrain import CLASS_NAMES
from scenegen.world.texture import texel_centres, tile_texture


def linear_luminance(srgb_u8: np.ndarray) -> np.ndarray:
    """Rec. 709 luminance (0-1) of sRGB-coded uint8 colours ``(..., 3)``, the sRGB curve
    decoded by :func:`scenegen.colour.linear_from_srgb`."""
    return linear_from_srgb(srgb_u8).astype(np.float64) @ np.array([0.2126, 0.7152, 0.0722])


def radial_spectrum(patches: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Mean power over ``patches (m, n, n)`` (each mean-removed, Hann-windowed) by radial
    frequency: ``(f (cycles per texel), P)`` for the integer radii 1 .. n/2."""
    m, n, _ = patches.shape
    w = np.outer(np.hanning(n), np.hanning(n))
    P = np.zeros((n, n))
    for p in patches:
        P += np.abs(np.fft.fft2((p - p.mean()) * w)) ** 2
    P = np.fft.fftshift(P / m)
    k = np.arange(n) - n // 2
    r = np.rint(np.hypot(*np.meshgrid(k, k))).astype(int)
    radii = np.arange(1, n // 2 + 1)
    power = np.array([P[r == q].mean() for q in radii])
    return radii / n, power


def slope(f: np.ndarray, P: np.ndarray, lo: float, hi: float) -> float:
    """``a`` of the least-squares line ``log P = c - a log f`` over ``lo <= f <= hi``."""
    sel = (f >= lo) & (f <= hi)
    return float(-np.polyfit(np.log(f[sel]), np.log(P[sel]), 1)[0])


ROAD = -1  # the key of the windows wholly on a road


def class_windows(spec, i: int, j: int, n: int):
    """``{class: (m, n, n) luminance windows}`` of tile (i, j) wholly in one class and off the
    roads, and under :data:`ROAD` those wholly on a road."""
    tex = linear_luminance(tile_texture(spec, i, j))
    N = spec.tile_texels
    X, Y = np.meshgrid(*texel_centres(spec, i, j))
    cls = landcover_points(spec, X.ravel(), Y.ravel()).reshape(N, N)
    road = on_road(spec, X.ravel(), Y.ravel()).reshape(N, N)
    out: dict[int, list] = {}
    for r in range(0, N - n + 1, n):
        for c in range(0, N - n + 1, n):
            k = cls[r : r + n, c : c + n]
            on = road[r : r + n, c : c + n]
            if (k == k[0, 0]).all() and not on.any():
                out.setdefault(int(k[0, 0]), []).append(tex[r : r + n, c : c + n])
            elif on.all():
                out.setdefault(ROAD, []).append(tex[r : r + n, c : c + n])
    return {k: np.array(v) for k, v in out.items()}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmarks.studies.texture_stats", description=__doc__.split("\n")[0])
    ap.add_argument("scenario", nargs="?", default="paper-a-200m-1x800")
    ap.add_argument("--tiles", type=int, default=6, help="tiles along each side of the block read (default 6)")
    ap.add_argument("--patch", type=int, default=64, help="window side in texels (default 64)")
    ap.add_argument(
        "--land-cover", action="store_true", help="the survey look's land cover (scenegen.world.land_cover)"
    )
    a = ap.parse_args(argv)
    plan = make_plan(scenario.load(a.scenario))
    spec = dataclasses.replace(plan.terrain, land_cover=a.land_cover)
    c = plan.pos_w[:, :2].mean(axis=0) / spec.tile_m
    i0, j0 = int(c[0]) - a.tiles // 2, int(c[1]) - a.tiles // 2
    windows: dict[int, list] = {}
    for i in range(i0, i0 + a.tiles):
        for j in range(j0, j0 + a.tiles):
            for k, v in class_windows(spec, i, j, a.patch).items():
                windows.setdefault(k, []).append(v)
    print(f"# {a.scenario}: {a.tiles} x {a.tiles} tiles from ({i0}, {j0}), texel {spec.texel_m * 100:g} cm, "
          f"windows {a.patch} texels, {'photographs' if a.land_cover else 'clean'} land cover, "
          f"load {os.getloadavg()[0]:.1f}")  # fmt: skip
    print("| class | windows | mean luminance | RMS contrast | spectral slope, 4-32 texels | 8-32 | 2-4 |")
    print("| --- | --- | --- | --- | --- | --- | --- |")
    for k in sorted(windows):
        p = np.concatenate(windows[k])
        contrast = np.median(p.std(axis=(1, 2)) / p.mean(axis=(1, 2)))
        f, P = radial_spectrum(p)
        name = "roads" if k == ROAD else CLASS_NAMES[k]
        print(f"| {name} | {len(p)} | {p.mean():.3f} | {contrast:.3f} | {slope(f, P, 1 / 32, 1 / 4):.2f} | "
              f"{slope(f, P, 1 / 32, 1 / 8):.2f} | {slope(f, P, 1 / 4, 1 / 2):.2f} |")  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
