"""A rolling shutter's render cost against a global shutter's, per frame, in one process.

    python -m benchmarks.perf.rolling_shutter [--scenario paper-a-200m-2x500-rs] [--frames 8]

Renders the same frames of a rolling-shutter scenario through :class:`scenegen.frame.FrameRenderer`
twice, once with its shutter and once with a global one (the same world, camera and chain),
alternating frame by frame so that the machine's load falls on both alike; prints per frame the
two times (s), the bands kept and drawn and the largest remaining error bound (px), then the
medians, their ratio and the load average. The first frame of each (tile textures, context) is
left out of the medians.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import statistics
import time


def main(argv=None) -> int:
    from scenegen.frame import FrameRenderer
    from scenegen.generate import make_plan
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
    print("frame  global (s)  rolling (s)  bands  draws  bound (px)")
    t_g, t_r = [], []
    try:
        for i, k in enumerate(range(a.first, a.first + a.frames + 1)):
            t0 = time.perf_counter()
            gs.render(k)
            t1 = time.perf_counter()
            rs.render(k)
            t2 = time.perf_counter()
            rf = rs.last_rolling
            print(f"{k:5d}  {t1 - t0:10.3f}  {t2 - t1:11.3f}  {rf.bands:5d}  {rf.draws:5d}  {rf.bound_px:10.4f}")
            if i:
                t_g.append(t1 - t0)
                t_r.append(t2 - t1)
    finally:
        rs.close()
        gs.close()
    mg, mr = statistics.median(t_g), statistics.median(t_r)
    print(f"median per frame: global {mg:.3f} s, rolling {mr:.3f} s, ratio {mr / mg:.2f}")
    print(f"load average after: {os.getloadavg()}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
