"""Texture statistics of real UAV photographs, per land cover: the targets of
:mod:`scenegen.world.land_cover`.

    git clone https://github.com/OpenDroneMap-ja/odm_data_snowpeak PHOTOS
    python -m benchmarks.studies.aerial_stats PHOTOS/img [--regions FILE] [--patch 64]

Cuts ``patch x patch`` pixel windows out of the hand-drawn regions of
``benchmarks/studies/aerial_regions.toml`` (each wholly in one land cover) and prints per
cover the statistics :mod:`benchmarks.studies.texture_stats` prints for the rendered textures:
windows, mean linear luminance (the JPEG's sRGB decoded, Rec. 709 weights), the median RMS
contrast (std over mean inside a window) and the slopes ``a`` of the radially averaged power
spectrum ``P(f) ~ f^-a`` over wavelengths of 4-32, 8-32 and 2-4 px.

What a photograph's figures include besides the ground: the camera's tone curve (read here as
sRGB: a compact camera's S-curve steepens the mid-tones, so the linear contrast is if anything
lower than printed), its blur, noise reduction, sharpening and JPEG (they set the 2-4 px band:
4.7-5.9 on these photographs, the camera's and not the ground's). The 8-32 px band is the
ground's with little of the camera in it.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

import numpy as np

from benchmarks.studies.texture_stats import linear_luminance, radial_spectrum, slope
from scenegen.errors import DatasetError
from scenegen.io import storage
from scenegen.io.records import NUM, read_toml

REGIONS = Path(__file__).with_name("aerial_regions.toml")


def region_windows(image_rgb: np.ndarray, box, n: int) -> np.ndarray:
    """``(m, n, n)`` linear-luminance windows tiling ``box = (x0, y0, x1, y1)`` of an sRGB
    uint8 image ``(h, w, 3)``, row by row from its top-left corner."""
    x0, y0, x1, y1 = box
    h, w = image_rgb.shape[:2]
    if not (0 <= x0 < x1 <= w and 0 <= y0 < y1 <= h):
        raise ValueError(f"region {list(box)}: expected inside the image's {w} x {h} px")
    L = linear_luminance(image_rgb[y0:y1, x0:x1])
    out = [L[r : r + n, c : c + n] for r in range(0, L.shape[0] - n + 1, n) for c in range(0, L.shape[1] - n + 1, n)]
    return np.array(out).reshape(-1, n, n)


def statistics(windows: np.ndarray) -> dict:
    """The figures of one cover's ``(m, n, n)`` windows (module docstring)."""
    f, P = radial_spectrum(windows)
    return {
        "windows": len(windows),
        "mean": float(windows.mean()),
        "contrast": float(np.median(windows.std(axis=(1, 2)) / windows.mean(axis=(1, 2)))),
        "slope_4_32": slope(f, P, 1 / 32, 1 / 4),
        "slope_8_32": slope(f, P, 1 / 32, 1 / 8),
        "slope_2_4": slope(f, P, 1 / 4, 1 / 2),
    }


# aerial_regions.toml: the photographs' source, and per land cover [photo name, x0, y0, x1, y1] boxes
REGIONS_SCHEMA = {"source": str, "commit": str, "gsd_m": NUM, "regions": {"*": [[(str, int), 5], None]}}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmarks.studies.aerial_stats", description=__doc__.split("\n")[0])
    ap.add_argument("photos", help="the folder of the photographs (the repository's img/)")
    ap.add_argument("--regions", default=str(REGIONS), help="the regions file (default: the one beside this script)")
    ap.add_argument("--patch", type=int, default=64, help="window side in px (default 64)")
    a = ap.parse_args(argv)
    spec = read_toml(Path(a.regions), REGIONS_SCHEMA)
    cache: dict[str, np.ndarray] = {}
    print(f"# {spec['source']} at {spec['commit'][:7]}, GSD {spec['gsd_m'] * 100:g} cm, windows {a.patch} px, "
          f"load {os.getloadavg()[0]:.1f}")  # fmt: skip
    print("| cover | windows | mean luminance | RMS contrast | spectral slope, 4-32 px | 8-32 | 2-4 |")
    print("| --- | --- | --- | --- | --- | --- | --- |")
    for cover, boxes in spec["regions"].items():
        parts = []
        for name, *box in boxes:
            if name not in cache:
                try:
                    cache[name] = storage.decode((Path(a.photos) / name).read_bytes())  # RGB
                except (OSError, DatasetError):
                    print(f"{Path(a.photos) / name}: not found or not an image", file=sys.stderr)
                    return 1
            parts.append(region_windows(cache[name], box, a.patch))
        s = statistics(np.concatenate(parts))
        print(f"| {cover} | {s['windows']} | {s['mean']:.3f} | {s['contrast']:.3f} | {s['slope_4_32']:.2f} | "
              f"{s['slope_8_32']:.2f} | {s['slope_2_4']:.2f} |")  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
