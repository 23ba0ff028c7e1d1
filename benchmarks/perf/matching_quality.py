"""Tie-point quality and matching cost on full-size datasets.

    python -m benchmarks.perf.matching_quality DATASET [DATASET ...]

Runs ``uavbench match`` from scratch on each rendered dataset (features recomputed) and
prints: tie points per image, the track-length distribution, cross-strip tracks, the
median and RMS true image error, the true-outlier fraction after verification, seconds
per image (extraction) and per pair (matching) on one core, and the peak memory.
"""

from __future__ import annotations

import json
import resource
import shutil
import sys
import time
from pathlib import Path


def main(argv=None) -> int:
    from matching.config import MatchConfig
    from matching.pipeline import match_dataset

    args = argv if argv is not None else sys.argv[1:]
    if not args:
        print(__doc__)
        return 2
    rows = []
    for root in map(Path, args):
        shutil.rmtree(root / "matching", ignore_errors=True)
        t0 = time.perf_counter()
        s = match_dataset(root, MatchConfig())
        wall = time.perf_counter() - t0
        w = s["wall_s"]
        row = {
            "dataset": str(root),
            "images": s["images"],
            "pairs": s["pairs"],
            "pairs_verified": s["pairs_verified"],
            "cross_strip_pairs": s["cross_strip_pairs"],
            "tracks": s["tracks"],
            "observations": s["observations"],
            "tiepoints_per_image": s["tiepoints_per_image"],
            "track_length": s["track_length"],
            "cross_strip_tracks": s["cross_strip_tracks"],
            "true_error_px": s["true_error_px"],
            "true_outlier_fraction": s["true_outlier_fraction"],
            "landmark_detections": s["landmark_detections"],
            "landmark_corner_error_px": s["landmark_corner_error_px"],
            "s_per_image_extraction_one_core": w["features_and_landmarks"] * w["workers"] / s["images"],
            "s_per_pair_matching_one_core": w["pairs"] * w["workers"] / s["pairs"],
            "wall_s": wall,
            "stage_wall_s": w,
            "peak_rss_worker_mb": resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024,
            "peak_rss_parent_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
        }
        rows.append(row)
        print(json.dumps(row, indent=1))
    (Path(args[0]).parent / "bench_matching.json").write_text(json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
