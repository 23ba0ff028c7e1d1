"""The AT's posterior cofactors on a matched block: the band's selected inverse against the dense inverse.

    python -m benchmarks.perf.at_cofactor DIR [--repeat 3]

DIR is a matched paper-A dataset (``uavbench run`` or ``render`` + ``match``). Adjusts mode a,
draw 0 (the GPS/IMU EO of the dataset), then takes the final reduced normal matrix and computes
the blocks of ``N_red^-1`` the statistics read both ways (:mod:`estimators.at.cofactor`): the
band's selected inverse (median of ``--repeat``) and the dense inverse (once), and prints their
times, the largest difference relative to each block's own scale, the adjustment's timings and
the machine's load.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time

import numpy as np


def main(argv=None) -> int:
    from benchmarks.at import mode_a_block
    from estimators.at import bundle, cofactor, normal
    from estimators.at.problem import ATConfig
    from scenegen.io.dataset import Dataset

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("dir")
    ap.add_argument("--repeat", type=int, default=3)
    a = ap.parse_args(argv)
    print(f"load average before: {os.getloadavg()}", flush=True)
    d = Dataset(a.dir, verify=False)
    cfg = ATConfig()
    _, block, _, _, _ = mode_a_block(d, cfg)
    t0 = time.perf_counter()
    res = bundle.adjust(block, cfg, progress=lambda m: print(m, file=sys.stderr, flush=True))
    print(json.dumps({"images": block.images, "adjust_s": time.perf_counter() - t0, "solver": res.solver,
                      "timings_s": res.timings_s, "sigma_image_estimated_px": res.sigma_image_estimated_px,
                      "covariance_skipped": res.covariance_skipped}, indent=1), flush=True)  # fmt: skip
    # the final reduced matrix, both ways
    pb = bundle.Problem(block, res.used)
    ne, _ = pb.normal(res.eo, res.X_w[pb.points], res.sigma_image_px * block.pixel_m, cfg)
    red = normal.reduce(ne, pb.pattern)
    solver, order, band, how = normal.choose_solver("auto", red.N_red, pb.m, block.eo_prior[:, :2])
    pat = pb.pattern
    tb = []
    for _ in range(a.repeat):
        t = time.perf_counter()
        Qd, Qp = cofactor.eo_cofactor_blocks(red.N_red, pat.block_row, pat.block_col, "band", order, band)
        tb.append(time.perf_counter() - t)
    t = time.perf_counter()
    Rd, Rp = cofactor.eo_cofactor_blocks(red.N_red, pat.block_row, pat.block_col, "dense")
    td = time.perf_counter() - t
    sd = np.sqrt(np.einsum("mii->mi", Rd))
    rel_d = np.abs(Qd - Rd) / (sd[:, :, None] * sd[:, None, :])
    rel_p = np.abs(Qp - Rp) / (sd[pat.block_row][:, :, None] * sd[pat.block_col][:, None, :])
    print(f"band {band} images ({how}), {len(pat.block_row):,} image-pair blocks: selected inverse median "
          f"{statistics.median(tb):.2f} s over {a.repeat}, dense inverse {td:.2f} s; largest difference "
          f"{max(rel_d.max(), rel_p.max()):.1e} of the blocks' scale")  # fmt: skip
    print(f"load average after: {os.getloadavg()}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
