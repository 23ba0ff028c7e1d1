"""A rolling shutter's render cost against a global shutter's, per frame, in one process.

    python -m benchmarks.perf.rolling_shutter [--scenario paper-a-200m-2x500-rs] [--frames 8]

Renders the same frames of a rolling-shutter scenario through :class:`scenegen.frame.FrameRenderer`
twice, once with its shutter and once with a global one (the same world, camera and chain),
alternating frame by frame so that the machine's load falls on both alike, and writes each frame
as the render stage does (image, depth, record; :func:`scenegen.io.frames.write_frame`, into a
temporary folder); prints per frame the view's time (the renderer and the camera chain) and the
whole frame's (with the writing) of each (s), the bands kept and drawn and the largest remaining
error bound (px), then the medians, their ratios and the load average. The first frame of each
(tile textures, context) is left out of the medians.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import statistics
import tempfile
import time
from pathlib import Path


def main(argv=None) -> int:
    from scenegen.frame import FrameRenderer
    from scenegen.io.frames import write_frame
    from scenegen.plan import frame_format, make_plan
    from scenegen.scenario import load

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenario", default="paper-a-200m-2x500-rs")
    ap.add_argument("--frames", type=int, default=8, help="frames timed (after one warm-up each)")
    ap.add_argument("--first", type=int, default=20, help="the first frame's index")
    a = ap.parse_args(argv)
    s = load(a.scenario)
    if s.camera.shutter != "rolling":
        raise SystemExit(f"{a.scenario}: a global shutter; pick a rolling-shutter scenario")
    glob = dataclasses.replace(s.camera, shutter="global", readout_ms=0.0, readout_camera="")
    g = dataclasses.replace(s, camera=glob)
    rs, gs = FrameRenderer(make_plan(s)), FrameRenderer(make_plan(g))
    cam = rs.plan.camera
    print(
        f"{a.scenario}: {cam.width_px} x {cam.height_px}, readout {1e3 * cam.readout_s:g} ms {cam.readout}, "
        f"{s.flight.speed_mps:g} m/s; load average before: {os.getloadavg()}"
    )
    print("frame  global view  whole (s)  rolling view  whole (s)  bands  draws  bound (px)")
    times = {"gv": [], "gw": [], "rv": [], "rw": []}
    tmp = tempfile.TemporaryDirectory()
    root = Path(tmp.name)
    for sub in ("images", "depth", "frames"):
        (root / sub).mkdir()
    try:
        for i, k in enumerate(range(a.first, a.first + a.frames + 1)):
            row = {}
            for tag, fr, sc in (("g", gs, g), ("r", rs, s)):
                t0 = time.perf_counter()
                rgb, depth = fr.render(k)
                t1 = time.perf_counter()
                write_frame(root, frame_format(sc), k, rgb, depth)
                t2 = time.perf_counter()
                row[tag + "v"], row[tag + "w"] = t1 - t0, t2 - t0
            rf = rs.last_rolling
            print(
                f"{k:5d}  {row['gv']:11.3f}  {row['gw']:9.3f}  {row['rv']:12.3f}  {row['rw']:9.3f}  "
                f"{rf.bands:5d}  {rf.draws:5d}  {rf.bound_px:10.4f}"
            )
            if i:
                for key, v in row.items():
                    times[key].append(v)
    finally:
        rs.close()
        gs.close()
        tmp.cleanup()
    med = {key: statistics.median(v) for key, v in times.items()}
    print(
        f"median per frame: view global {med['gv']:.3f} s, rolling {med['rv']:.3f} s "
        f"(ratio {med['rv'] / med['gv']:.2f}); "
        f"whole frame global {med['gw']:.3f} s, rolling {med['rw']:.3f} s (ratio {med['rw'] / med['gw']:.2f})"
    )
    print(f"load average after: {os.getloadavg()}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
