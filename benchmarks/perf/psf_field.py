"""The PSF's cost on a full-size frame: uniform against centre to corner.

    python -m benchmarks.perf.psf_field [--camera gd155000c-17mm] [--corner 55] [--repeat 3]

Times :func:`scenegen.camera.optics.apply_psf` (one kernel per channel) and
:func:`scenegen.camera.optics.apply_psf_field` (a kernel per field ring and channel, blended per pixel)
on a float32 RGB frame of the camera's full size with the survey preset's lens (f/5.6, MTF50 90
lp/mm on the axis, ``--corner`` lp/mm at the corner); prints the medians, their ratio and the load.
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

import numpy as np


def main(argv=None) -> int:
    from scenegen.camera import optics
    from scenegen.geometry.camera import PRESETS

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--camera", default="gd155000c-17mm", choices=sorted(PRESETS))
    ap.add_argument("--corner", type=float, default=55.0, help="MTF50 at the corner (lp/mm)")
    ap.add_argument("--repeat", type=int, default=3)
    a = ap.parse_args(argv)
    cam = PRESETS[a.camera]
    f_number, centre = 5.6, 90.0
    img = np.random.default_rng(0).random((cam.height_px, cam.width_px, 3), dtype=np.float32)
    uniform = [optics.psf_kernel(cam.pixel_pitch_m, f_number, lam, centre) for lam in optics.WAVELENGTH_M]
    rings = optics.field_kernels(cam.pixel_pitch_m, f_number, centre, a.corner)
    weights = optics.field_weights(optics.field_height(cam))
    print(f"{cam.name} {cam.width_px} x {cam.height_px}, load average before: {os.getloadavg()}")
    med = {}
    for name, f in (("uniform", lambda: optics.apply_psf(img, uniform)),
                    ("centre to corner", lambda: optics.apply_psf_field(img, rings, weights))):  # fmt: skip
        times = []
        for _ in range(a.repeat):
            t = time.perf_counter()
            f()
            times.append(time.perf_counter() - t)
        med[name] = statistics.median(times)
        print(f"{name:18s} median {med[name]:.2f} s over {a.repeat}", flush=True)
    print(f"ratio {med['centre to corner'] / med['uniform']:.1f}x; load average after: {os.getloadavg()}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
