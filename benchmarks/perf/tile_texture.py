"""Time to make one terrain tile's texture (the render's cost for every new tile in view).

    python -m benchmarks.perf.tile_texture [SCENARIO] [--tiles 6] [--lit | --look PRESET]

Makes the textures of ``--tiles`` tiles of SCENARIO's world (after one warm-up tile: imports
and compilation) in one process and prints the median and all times, with the load average.
``--lit`` shades them under the scenario's sun with cast shadows (the lit world's textures);
``--look PRESET`` (``survey``, ``hard``) times the whole of a new tile in that look instead: its
texture and its objects' meshes, shaded and shadowed (the leaf clumps' vertices included).
"""

from __future__ import annotations

import argparse
import os
import statistics
import time


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("scenario", nargs="?", default="paper-a-200m-1x800")
    ap.add_argument("--tiles", type=int, default=6)
    ap.add_argument("--lit", action="store_true")
    ap.add_argument("--look", default=None, help="a realism preset: time texture and objects in it")
    a = ap.parse_args(argv)
    from scenegen import scenario
    from scenegen.plan import make_plan
    from scenegen.world import texture

    tables = {"light": {"enabled": True}} if a.lit else {}
    if a.look:
        tables = {"realism": {"preset": a.look}}
    plan = make_plan(scenario.with_overrides(a.scenario, tables))
    scene = plan.scene()
    spec = plan.terrain

    def make(i, j):
        if a.look:
            scene.tile_parts(i, j)
        else:
            texture.tile_texture(spec, i, j, shading=scene.shading(i, j) if a.lit else None)

    print(f"load average before: {os.getloadavg()}")
    make(0, 0)
    times = []
    for k in range(a.tiles):
        t = time.perf_counter()
        make(k + 1, k % 3 - 1)
        times.append(time.perf_counter() - t)
    what = " (lit)" if a.lit else f", with objects, {a.look}" if a.look else ""
    print(f"{spec.tile_texels} x {spec.tile_texels} texels of {spec.texel_m} m{what}: "
          f"median {statistics.median(times):.3f} s per tile; {', '.join(f'{t:.3f}' for t in times)}")  # fmt: skip
    print(f"load average after: {os.getloadavg()}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
