"""Tie points by land cover: how many observations each class of the ground holds, and their
true error, in finished runs.

    python -m benchmarks.studies.ties_by_cover RUN_DIR [RUN_DIR ...]

Reads a run's ``scenario.json``, ``matching/tracks_truth.csv`` (the tracks' true points) and
``matching/tiepoints_truth.csv`` (every observation's true error and cause), puts each
track's true point in its land-cover class (``scenegen.world.parcels.landcover_points``; a point on
a road's asphalt is ``road``) and prints per class the observations on the ground (cause
"ground", or every observation in a run without cause masks) and the median and 95th
percentile of their true error (px). Classes with fewer than 50 observations are left out.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from scenegen import scenario
from scenegen.io import dataset as ds
from scenegen.io.records import read_json
from scenegen.plan import make_plan
from scenegen.world import parcels, terrain

GROUND = 1  # matching.causes' code of the static ground


def by_cover(run: Path) -> list[tuple[str, int, float, float]]:
    """``[(class, observations, true error median, p95)]`` of one run folder."""
    spec = make_plan(scenario.from_dict(read_json(run / "scenario.json", dict))).terrain
    T = ds.read_csv(run / "matching" / "tracks_truth.csv", finite=False)
    O = ds.read_csv(run / "matching" / "tiepoints_truth.csv", finite=False)
    if [int(n) for n in T.names] != list(range(len(T.names))):
        raise ValueError(f"{T.path}: tracks not numbered 0, 1, ... in order")
    track = O.col("track").astype(int)
    err = np.hypot(O.col("err_u_px"), O.col("err_v_px"))
    X, Y = T.col("X_m"), T.col("Y_m")
    cls = parcels.landcover_points(spec, X, Y)
    cls = np.where(parcels.on_road(spec, X, Y), len(terrain.CLASS_NAMES), cls)[track]
    ground = O.col("cause").astype(int) <= GROUND  # 0: no masks (the clean look), every observation
    out = []
    for k, name in enumerate((*terrain.CLASS_NAMES, "road")):
        e = err[(cls == k) & ground & np.isfinite(err)]
        if len(e) >= 50:
            out.append((name, len(e), float(np.median(e)), float(np.percentile(e, 95))))
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmarks.studies.ties_by_cover", description=__doc__.split("\n")[0])
    ap.add_argument("runs", nargs="+", help="run folders of uavbench run (or an ablation's rows/NAME)")
    a = ap.parse_args(argv)
    print("| run | class | observations | true error median (px) | p95 (px) |")
    print("| --- | --- | --- | --- | --- |")
    for r in a.runs:
        for name, n, med, p95 in by_cover(Path(r)):
            print(f"| {Path(r).name} | {name} | {n} | {med:.3f} | {p95:.3f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
