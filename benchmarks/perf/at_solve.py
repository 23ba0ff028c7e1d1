"""AT solve time and memory: a full-size matched block (mode a) and a synthetic 2,000-image block (mode b).

    python -m benchmarks.perf.at_solve DIR [--repeat 3] [--images 2000]

DIR is a matched paper-A dataset (``uavbench render`` + ``uavbench match``). Times are
``estimators.at.bundle.adjust`` only (after the tie points are loaded and thinned),
median of ``--repeat`` runs in this process; peak memory is the process's max RSS
after each part. The synthetic block is paper A's injected-noise simulation on a
flight of 10 parallel strips at 200 m with the GD155000C. Writes ``DIR.bench_at.json``.
"""

from __future__ import annotations

import argparse
import json
import resource
import sys
import time
from pathlib import Path

import numpy as np


def _rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("dir")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--images", type=int, default=2000)
    args = ap.parse_args(argv)

    from benchmarks.at import mode_a_block
    from estimators.at.bundle import adjust
    from estimators.at.problem import ATConfig
    from estimators.at.synthetic import injected_block
    from scenegen.flight.gps_imu import eo_errors
    from scenegen.geometry.axes import opk_from_C_wc
    from scenegen.io.dataset import Dataset
    from scenegen.plan import make_plan
    from scenegen.scenario import with_overrides
    from scenegen.world.relief import height_points

    out = {}
    d = Dataset(args.dir, verify=False)
    cfg = ATConfig()
    t0 = time.perf_counter()
    full, block, _, _, _ = mode_a_block(d, cfg)
    out["mode_a_load_and_thin_s"] = time.perf_counter() - t0
    times, res = [], None
    for _ in range(args.repeat):
        t0 = time.perf_counter()
        res = adjust(block, cfg)
        times.append(time.perf_counter() - t0)
    out["mode_a"] = {
        "dataset": str(d.root),
        "images": block.images,
        "tie_point_observations_matched": int(len(full.image)),
        "observations_adjusted": int(res.used.sum()),
        "points_adjusted": int(res.point_used.sum()),
        "iterations": res.iterations,
        "rounds": res.rounds,
        "solver": res.solver,
        "solve_s_median": float(np.median(times)),
        "solve_s_all": times,
        "timings_s_last": res.timings_s,
        "max_rss_mb": _rss_mb(),
    }
    print(json.dumps(out["mode_a"], indent=1), file=sys.stderr)

    # synthetic block of ~args.images images in 10 strips
    per_strip = args.images / 10
    strip_len = (per_strip - 1) * 5.0 + 99.7
    # the injected-noise block needs no markers (a long flight would exceed the dictionary)
    s = with_overrides(
        "paper-a-200m-2x500",
        {"flight": {"strip_count": 10, "strip_length_m": strip_len}, "markers": {"placement": "none"}},
    )
    t0 = time.perf_counter()
    plan = make_plan(s)
    eo_true = np.column_stack([plan.pos_w, opk_from_C_wc(plan.C_wc)])
    dpos, dang = eo_errors(s.seed, plan.flight.exposure_t, 2.25, np.radians(2.0), 0.0)
    prior = eo_true + np.column_stack([dpos, dang])
    sig = np.tile([2.25, 2.25, 2.25, *np.radians([2.0, 2.0, 2.0])], (len(prior), 1))
    cam = plan.camera
    blk, _ = injected_block(
        [f"{k:06d}" for k in range(len(prior))], plan.flight.strip, eo_true, prior, sig, cam.focal_m,
        cam.pixel_pitch_m, (cam.width_px, cam.height_px), lambda x, y: height_points(plan.terrain, x, y),
        np.random.default_rng(1), 1.0,
    )  # fmt: skip
    out["mode_b_build_s"] = time.perf_counter() - t0
    times = []
    for _ in range(args.repeat):
        t0 = time.perf_counter()
        res = adjust(blk, cfg)
        times.append(time.perf_counter() - t0)
    out["mode_b_large"] = {
        "images": blk.images,
        "strips": 10,
        "observations": int(len(blk.image)),
        "points": blk.n_points,
        "iterations": res.iterations,
        "rounds": res.rounds,
        "solver": res.solver,
        "covariance": res.eo_cov is not None,
        "solve_s_median": float(np.median(times)),
        "solve_s_all": times,
        "timings_s_last": res.timings_s,
        "max_rss_mb": _rss_mb(),
    }
    print(json.dumps(out["mode_b_large"], indent=1), file=sys.stderr)
    Path(str(Path(args.dir)) + ".bench_at.json").write_text(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
