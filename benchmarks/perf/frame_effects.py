"""Where one full-size frame of a look spends its time, effect by effect (issue 44, item 1).

    python -m benchmarks.perf.frame_effects [SCENARIO] [--look survey] [--frames 3] [--downscale 1]

Renders ``--frames`` frames of ``SCENARIO`` in ``--look`` in one process (after one warm-up frame
that makes the tiles' textures) with every step of the camera chain (:mod:`scenegen.frame`) and
the image's encoding wrapped in a timer. Per step, the median over the frames of:

- **wall s** and **CPU s** (the process's CPU time over the step: above the wall time where the
  step runs threads, as OpenGL's llvmpipe and OpenCV do);
- **MB in + out**: the bytes of the arrays the step reads and returns (a lower bound of its memory
  traffic: a step that makes temporaries moves more);
- **alloc MB**: the bytes the step allocates through numpy (peak of :mod:`tracemalloc`, in a
  second pass over the same frames, whose times are not used: tracing slows every allocation;
  OpenCV's and OpenGL's own buffers are not traced);
- **copy share**: the time a plain copy of the step's output bytes takes on this machine (measured
  once, GB/s below), over the step's wall time: the part of the step that allocation and copies
  alone would cost, the rest being arithmetic. An estimate, not a count of instructions.

The table's last rows are the frame's total wall time and the part no step holds (the renderer's
set-up per frame, Python between the steps). Prints the load average before and after: the
machine is shared, so quote the medians with it.
"""

from __future__ import annotations

import argparse
import functools
import os
import statistics
import time
import tracemalloc

import numpy as np

# (module path, attribute, label): the steps of scenegen.frame's chain, in the order the light meets them
STEPS = (
    ("scenegen.render", "Renderer.render", "OpenGL draw (world, light, shadows in the tiles)"),
    ("scenegen.render", "Renderer.labels", "OpenGL cause codes (a flat-colour pass)"),
    ("scenegen.world.canopy", "relief", "crops' canopy (relief mapping)"),
    ("scenegen.world.water", "in_view", "water pixels in view"),
    ("scenegen.world.water", "glint", "glint"),
    ("scenegen.world.moving_shadows", "CarShadows.in_view", "cars' shadows"),
    ("scenegen.colour", "linear_from_srgb", "sRGB to linear"),
    ("scenegen.camera.motion_blur", "smear", "motion blur"),
    ("scenegen.frame", "FrameRenderer._remap", "lens distortion (remap)"),
    ("scenegen.camera.optics", "apply_psf", "PSF"),
    ("scenegen.camera.optics", "apply_psf_field", "PSF, centre to corner"),
    ("scenegen.camera.sensor", "sensor_irradiance_w_m2", "sensor irradiance"),
    ("scenegen.camera.sensor", "photons", "photons"),
    ("scenegen.camera.cfa", "mosaic_rggb", "Bayer mosaic"),
    ("scenegen.camera.sensor", "capture", "EMVA capture (noise, ADC)"),
    ("scenegen.camera.cfa", "demosaic", "demosaicing"),
    ("scenegen.colour", "srgb_from_linear", "linear to sRGB"),
    ("scenegen.io.storage", "encode", "encoding (PNG/JPEG)"),
)


def _nbytes(obj) -> int:
    if isinstance(obj, np.ndarray):
        return obj.nbytes
    if isinstance(obj, (tuple, list)):
        return sum(_nbytes(o) for o in obj)
    return 0


class _Meter:
    """Times (and in the tracing pass, the allocations of) the wrapped steps of one frame."""

    def __init__(self):
        self.rec: dict[str, list] = {}
        self.tracing = False
        self.depth = 0

    def wrap(self, label, fn):
        @functools.wraps(fn)
        def timed(*a, **k):
            if self.depth:  # a step inside another is the outer step's
                return fn(*a, **k)
            self.depth += 1
            try:
                if self.tracing:
                    tracemalloc.reset_peak()
                    base = tracemalloc.get_traced_memory()[0]
                    out = fn(*a, **k)
                    self.rec.setdefault(label, [0, 0, 0, 0])[3] += tracemalloc.get_traced_memory()[1] - base
                    return out
                w0, c0 = time.perf_counter(), time.process_time()
                out = fn(*a, **k)
                r = self.rec.setdefault(label, [0, 0, 0, 0])
                r[0] += time.perf_counter() - w0
                r[1] += time.process_time() - c0
                r[2] += _nbytes(a) + _nbytes(tuple(k.values())) + _nbytes(out)
                return out
            finally:
                self.depth -= 1

        return timed


def _install(meter: _Meter) -> list:
    import importlib

    undo = []
    for mod_name, attr, label in STEPS:
        mod = importlib.import_module(mod_name)
        owner, name = mod, attr
        if "." in attr:
            owner, name = getattr(mod, attr.split(".")[0]), attr.split(".")[1]
        orig = getattr(owner, name)
        setattr(owner, name, meter.wrap(label, orig))
        undo.append((owner, name, orig))  # the chain calls every step through its module or class
    return undo


def copy_gb_s(mb: int = 256) -> float:
    """This machine's single-thread copy rate into a fresh array (allocation included), GB/s."""
    a = np.ones(mb * 2**20 // 4, np.float32)
    best = np.inf
    for _ in range(5):
        t = time.perf_counter()
        b = a.copy()
        best = min(best, time.perf_counter() - t)
        del b
    return a.nbytes / best / 1e9


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("scenario", nargs="?", default="paper-a-200m-1x800")
    ap.add_argument("--look", default="survey", choices=("clean", "survey", "hard"))
    ap.add_argument("--frames", type=int, default=3)
    ap.add_argument("--first", type=int, default=None, help="the first measured frame (default: the middle)")
    ap.add_argument("--downscale", type=int, default=None, help="override camera.downscale (1: full size)")
    a = ap.parse_args(argv)
    os.environ.setdefault("PYOPENGL_PLATFORM", "osmesa")
    from scenegen import scenario
    from scenegen.frame import FrameRenderer
    from scenegen.io import storage
    from scenegen.plan import make_plan

    print(f"load average before: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    over = {"realism": {"preset": a.look}}
    if a.downscale is not None:
        over["camera"] = {"downscale": a.downscale}
    plan = make_plan(scenario.with_overrides(a.scenario, over))
    cam = plan.camera
    print(f"{a.scenario}, {a.look}: {cam.width_px} x {cam.height_px} px, {plan.frames} frames")
    gbs = copy_gb_s()
    fr = FrameRenderer(plan)
    k0 = plan.frames // 2 if a.first is None else a.first
    real = plan.scenario.realism
    t = time.perf_counter()
    fr.render(k0 - 1)  # warm-up: the tiles of this part of the flight
    print(f"warm-up frame {k0 - 1}: {time.perf_counter() - t:.1f} s (makes the tiles' textures)")
    meter = _Meter()
    undo = _install(meter)
    per_frame, totals = [], []
    try:
        for k in range(k0, k0 + a.frames):
            meter.rec = {}
            w0, c0 = time.perf_counter(), time.process_time()
            rgb, _ = fr.render(k)
            storage.encode(rgb, real.image_format, real.jpeg_quality)
            totals.append((time.perf_counter() - w0, time.process_time() - c0))
            per_frame.append(meter.rec)
        meter.tracing = True
        tracemalloc.start()
        alloc = []
        for k in range(k0, k0 + a.frames):
            meter.rec = {}
            rgb, _ = fr.render(k)
            storage.encode(rgb, real.image_format, real.jpeg_quality)
            alloc.append(meter.rec)
        tracemalloc.stop()
    finally:
        for owner, name, orig in undo:
            setattr(owner, name, orig)
        fr.close()
    med = statistics.median
    labels = [lab for _, _, lab in STEPS if any(lab in r for r in per_frame)]
    print(f"copy rate: {gbs:.2f} GB/s (a fresh float32 array, one thread)")
    print(f"frames {k0}-{k0 + a.frames - 1}, medians per frame\n")
    print("| step | wall s | CPU s | MB in + out | alloc MB | copy share |")
    print("| --- | ---: | ---: | ---: | ---: | ---: |")
    held = 0.0
    for lab in labels:
        w = med(r.get(lab, [0] * 4)[0] for r in per_frame)
        c = med(r.get(lab, [0] * 4)[1] for r in per_frame)
        io_mb = med(r.get(lab, [0] * 4)[2] for r in per_frame) / 2**20
        al = med(r.get(lab, [0] * 4)[3] for r in alloc) / 2**20
        share = (al * 2**20 / (gbs * 1e9)) / w if w > 0 else 0.0
        held += w
        print(f"| {lab} | {w:.3f} | {c:.3f} | {io_mb:.0f} | {al:.0f} | {100 * min(share, 1.0):.0f} % |")
    wall, cpu = med(t for t, _ in totals), med(c for _, c in totals)
    print(f"| **frame** | **{wall:.3f}** | **{cpu:.3f}** | | | |")
    print(f"| not in a step | {wall - held:.3f} | | | | |")
    print(f"\nload average after: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
