"""Is the filter's covariance honest? NEES and RMSE of the with-DOP run under the R models and
landmark sigmas, on one dataset with landmark detections, over seeded IMU draws.

    python -m benchmarks.perf.nav_consistency DIR [--seeds 10] [--work WORK]

``DIR`` is not modified: each setting runs on a copy under ``WORK`` whose files are hard links
(the navigation writes only ``nav/``, by atomic renames). Printed per setting: position RMSE over
the draws, the mean NEES of the 9 navigation states (a consistent filter: 9), the fraction of
epochs whose NEES lies in the two-sided 95 % band of chi-square(9) [2.70, 19.02] (consistent:
0.95), the mean NIS of the accepted fixes (6 states) and the fixes gated and forced, the
landmarks dropped by the shape check and by the landmark gate.
"""

from __future__ import annotations

import argparse
import os
import shutil
import tempfile
from pathlib import Path

import numpy as np

from benchmarks.nav import run_nav
from scenegen.io.records import NUM, read_json

NO_SHAPE = {"marker_shape_px": 1e9}
SETTINGS = (
    ("defaults (covariance R, sigma 0.06 px, shape check 1 px, gates)", {}),
    ("covariance R, no NIS gate", {"nis_gate": 1.0}),
    ("paper B's DOP R", {"r_model": "dop"}),
    ("no shape check, sigma 0.12 px (the former default)", {**NO_SHAPE, "sigma_landmark_px": 0.12}),
    ("sigma 0.05 px", {"sigma_landmark_px": 0.05}),
    ("sigma 0.07 px", {"sigma_landmark_px": 0.07}),
    ("no shape check", NO_SHAPE),
    ("no shape check, gate never forced", {**NO_SHAPE, "nis_max_rejections": 10**9}),
)


def _rng(v) -> str:
    v = np.asarray(v, dtype=float)
    return f"{v.min():.3g}-{v.max():.3g} (mean {v.mean():.3g})"


DRAW = {"run": {"with_dop": {"nees_inside_95pct": NUM, "nis_mean": NUM}}}  # what a kept draw gives this table


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("dir", type=Path)
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--work", type=Path, default=None)
    a = ap.parse_args(argv)
    work = a.work or Path(tempfile.mkdtemp(prefix="nav-consistency-"))
    print(
        "| setting | draws | position RMSE (m) | mean NEES | epochs in 95 % band | mean NIS | fixes gated"
        " | fixes forced | landmarks misshapen | landmarks gated |"
    )
    print("| --- | ---: | --- | --- | --- | --- | --- | --- | --- | --- |")
    for i, (label, over) in enumerate(SETTINGS):
        root = work / f"setting{i}"
        if root.exists():
            shutil.rmtree(root)
        shutil.copytree(a.dir, root, copy_function=os.link, ignore=shutil.ignore_patterns("nav", "report.*", "plots"))
        s = run_nav(root, a.seeds, over or None)
        m = s["modes"]["with_dop"]
        per = [read_json(root / "nav" / "seeds" / f"{k:03d}.json", DRAW)["run"]["with_dop"] for k in range(a.seeds)]
        print(
            f"| {label} | {a.seeds} | {_rng(m['position_rmse_m_over_seeds'])} | {_rng(m['nees_mean_over_seeds'])}"
            f" | {_rng([p['nees_inside_95pct'] for p in per])} | {_rng([p['nis_mean'] for p in per])}"
            f" | {_rng([p['updates_rejected_nis'] + p['fixes_gated_by_landmarks'] for p in per])}"
            f" | {_rng([p['updates_forced_nis'] for p in per])} | {_rng([p['landmarks_misshapen'] for p in per])}"
            f" | {_rng([p['landmarks_gated'] for p in per])} |",
            flush=True,
        )
        shutil.rmtree(root)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
