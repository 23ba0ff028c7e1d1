"""Is the filter's covariance honest? NEES and RMSE of the with-DOP run under the R models and
landmark sigmas, on one dataset with landmark detections, over seeded IMU draws.

    python -m benchmarks.perf.nav_consistency DIR [--seeds 10] [--work WORK]

``DIR`` is not modified: each setting runs on a copy under ``WORK`` whose files are hard links
(the navigation writes only ``nav/``, by atomic renames). Printed per setting: position RMSE over
the draws, the mean NEES of the 9 navigation states (a consistent filter: 9), the fraction of
epochs whose NEES lies in the two-sided 95 % band of chi-square(9) [2.70, 19.02] (consistent:
0.95), the mean NIS of the accepted fixes (6 states) and the fixes gated and forced.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import tempfile
from pathlib import Path

import numpy as np

from benchmarks.nav import run_nav

SETTINGS = (
    ("defaults (covariance R, sigma 0.12 px, NIS gate)", {}),
    ("covariance R, no NIS gate", {"nis_gate": 1.0}),
    ("covariance R, sigma 0.05 px", {"sigma_landmark_px": 0.05}),
    ("covariance R, sigma 0.05 px, gate never forced", {"sigma_landmark_px": 0.05, "nis_max_rejections": 10**9}),
    ("paper B's DOP R, sigma 0.12 px", {"r_model": "dop"}),
    ("paper B's DOP R, sigma 0.25 px (the former default)", {"r_model": "dop", "sigma_landmark_px": 0.25}),
)


def _rng(v) -> str:
    v = np.asarray(v, dtype=float)
    return f"{v.min():.3g}-{v.max():.3g} (mean {v.mean():.3g})"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("dir", type=Path)
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--work", type=Path, default=None)
    a = ap.parse_args(argv)
    work = a.work or Path(tempfile.mkdtemp(prefix="nav-consistency-"))
    print("| setting | draws | position RMSE (m) | mean NEES | epochs in 95 % band | mean NIS | gated | forced |")
    print("| --- | ---: | --- | --- | --- | --- | --- | --- |")
    for i, (label, over) in enumerate(SETTINGS):
        root = work / f"setting{i}"
        if root.exists():
            shutil.rmtree(root)
        shutil.copytree(a.dir, root, copy_function=os.link, ignore=shutil.ignore_patterns("nav", "report.*", "plots"))
        s = run_nav(root, a.seeds, over or None)
        m = s["modes"]["with_dop"]
        per = [
            json.loads((root / "nav" / "seeds" / f"{k:03d}.json").read_text())["run"]["with_dop"]
            for k in range(a.seeds)
        ]
        print(
            f"| {label} | {a.seeds} | {_rng(m['position_rmse_m_over_seeds'])} | {_rng(m['nees_mean_over_seeds'])}"
            f" | {_rng([p['nees_inside_95pct'] for p in per])} | {_rng([p['nis_mean'] for p in per])}"
            f" | {_rng([p['updates_rejected_nis'] for p in per])} | {_rng([p['updates_forced_nis'] for p in per])} |",
            flush=True,
        )
        shutil.rmtree(root)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
