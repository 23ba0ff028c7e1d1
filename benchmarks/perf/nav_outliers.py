"""Navigation with wrong landmark detections: corrupt a fraction of a dataset's marker
detections (a wrong id, or one corner moved 5-50 px), run the navigation with the defaults
(shape check of each marker, landmark gate, robust resection, NIS gate), with the shape check
or the robust resection alone, and without any check, and compare the with-DOP position RMSE.

    python -m benchmarks.perf.nav_outliers DIR [--fraction 0.1] [--seeds 10] [--work WORK]

``DIR`` is a rendered dataset with landmark detections (``uavbench match DIR
--landmarks-only``); it is not modified: the runs work on copies under ``WORK``.
"""

from __future__ import annotations

import argparse
import json
import shutil
import tempfile
import time
from pathlib import Path

import numpy as np

from benchmarks.nav import run_nav
from benchmarks.summaries import read_summary
from scenegen.io import dataset as ds


def corrupt(root: Path, fraction: float, rng: np.random.Generator) -> dict:
    """Corrupt ``fraction`` of the detections (marker in an image) of ``root/matching/landmarks.csv``
    in place, half by a wrong id, half by one corner moved 5-50 px; re-record the file's hash."""
    p = root / "matching" / "landmarks.csv"
    t = ds.read_csv(p)
    ids = t.col("marker").astype(int)
    names = np.array(t.names)
    keys = sorted({(n, m) for n, m in zip(names, ids)})
    pick = rng.choice(len(keys), size=int(round(fraction * len(keys))), replace=False)
    survey_ids = np.array(sorted(set(ids.tolist())))
    lines = p.read_text().splitlines()
    head = lines[0].split(",")
    cu, cv, cm = head.index("u_px"), head.index("v_px"), head.index("marker")
    rows = [ln.split(",") for ln in lines[1:]]
    wrong_id = moved = 0
    for n_k, k in enumerate(pick):
        name, mid = keys[k]
        sel = [i for i, r in enumerate(rows) if r[0] == name and int(r[cm]) == mid]
        if n_k % 2 == 0 and len(survey_ids) > 1:
            other = int(rng.choice(survey_ids[survey_ids != mid]))
            for i in sel:
                rows[i][cm] = str(other)
            wrong_id += 1
        else:
            i = sel[int(rng.integers(0, len(sel)))]
            ang, dist = rng.uniform(0, 2 * np.pi), rng.uniform(5.0, 50.0)
            rows[i][cu] = repr(float(rows[i][cu]) + float(dist * np.cos(ang)))
            rows[i][cv] = repr(float(rows[i][cv]) + float(dist * np.sin(ang)))
            moved += 1
    # a marker id that now appears twice in one image: the detector would keep neither
    p.write_text("\n".join([lines[0]] + [",".join(r) for r in rows]) + "\n")
    sp = root / "matching" / "landmarks_summary.json"
    s = read_summary(sp, "matching")
    s["files"]["landmarks.csv"] = ds.sha256_file(p)
    s["corrupted"] = {"fraction": fraction, "wrong_id": wrong_id, "corner_moved": moved, "of": len(keys)}
    ds.atomic_write_text(sp, ds.json_text(s))
    return s["corrupted"]


NO_REJECTION = {"marker_shape_px": 1e9, "outlier_px": 1e9, "nis_gate": 1.0, "landmark_gate": 1.0}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("dir")
    ap.add_argument("--fraction", type=float, default=0.1)
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--work", default=None)
    a = ap.parse_args(argv)
    work = Path(a.work or tempfile.mkdtemp(prefix="nav-outliers-"))
    rows = []
    for label, corrupted, over in (
        ("clean detections, defaults (landmark and NIS gates, robust resection)", False, None),
        (f"{a.fraction:.0%} corrupted, defaults", True, None),
        (f"{a.fraction:.0%} corrupted, no rejection", True, NO_REJECTION),
        (f"{a.fraction:.0%} corrupted, shape check alone", True, {**NO_REJECTION, "marker_shape_px": 1.0}),
        (f"{a.fraction:.0%} corrupted, robust resection alone", True, {**NO_REJECTION, "outlier_px": 3.0}),
        ("clean detections, no rejection", False, NO_REJECTION),
    ):
        root = work / label.split(" (")[0].replace(" ", "_").replace(",", "").replace("%", "pct")
        if not root.exists():
            shutil.copytree(a.dir, root, ignore=shutil.ignore_patterns("nav", "report.*", "plots"))
            info = corrupt(root, a.fraction, np.random.default_rng(2024)) if corrupted else None
        else:
            info = None
        t0 = time.perf_counter()
        s = run_nav(root, a.seeds, over)
        m = s["modes"]["with_dop"]
        rows.append(
            {
                "run": label,
                "corruption": info,
                "with_dop_position_rmse_m_mean": float(np.mean(m["position_rmse_m_over_seeds"])),
                "nees_mean": float(np.mean(m["nees_mean_over_seeds"])),
                "updates_rejected_nis_seed0": m["seed0"]["updates_rejected_nis"],
                "landmarks_misshapen_seed0": m["seed0"]["landmarks_misshapen"],
                "landmarks_gated_seed0": m["seed0"]["landmarks_gated"],
                "landmarks_rejected_seed0": m["seed0"]["landmarks_rejected"],
                "epochs_with_fix": m["seed0"]["epochs_with_fix"],
                "wall_s": time.perf_counter() - t0,
            }
        )
        print(json.dumps(rows[-1]), flush=True)
    base = rows[0]["with_dop_position_rmse_m_mean"]
    print(f"corrupted/clean with-DOP RMSE (defaults): {rows[1]['with_dop_position_rmse_m_mean'] / base:.3f}")
    print(f"corrupted/clean with-DOP RMSE (no rejection): {rows[2]['with_dop_position_rmse_m_mean'] / base:.3f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
