"""The schemas of the stages' and peers' ``summary.json`` files, as their writers make them
(the fields their readers take), and the one function that reads them; a peer's summary is
written sealed by :func:`write_summary` and its seal checked when read.

A summary read by :func:`read_summary` has every field a reader below takes, with its type;
anything else is refused in one line naming the file and the field (:mod:`scenegen.io.records`).
"""

from __future__ import annotations

from pathlib import Path

from scenegen.errors import DatasetError
from scenegen.io import dataset as ds
from scenegen.io.records import NUM, SEAL, read_json, seal_holds, sealed

NUMBER = (NUM, None)  # a statistic of an empty sample is null
STATS = {"rmse": NUMBER, "mean": NUMBER, "std": NUMBER, "min": NUMBER, "max": NUMBER, "n": int, "unit": str}

# matching/summary.json and matching/landmarks_summary.json (matching.pipeline)
MATCH = {
    "files": {"*": str},
    "inputs": {"dataset": str},
    "?config": dict,
    "?wall_s": ({"*": (NUM, str)}, NUM),  # per step (s; "workers": a count or "executor"), or the total (landmarks)
    "?features_per_image": {"median": NUM},
    "?true_outliers_by_cause": {"moving": int, "water": int, "repetitive": int, "other": int},
    "?static": ({"?true_pose_residual_px": ({"median": NUM, "mean_inliers": NUM}, None)}, None),
}

# at/summary.json (benchmarks.at): per mode, draw 0's scores, the Monte-Carlo statistics and every draw
AT_DRAW = {
    "before": {"*": STATS},
    "after": {"*": STATS},
    "posterior_sigma_rms": {"*": NUM},
    "counts": {"images": int, "ground_points": int},
    "?dome_m": {"before": NUMBER, "after": NUMBER},
    "?motion": {"time_offset_s": NUMBER, "time_offset_sigma_s": NUMBER, "rolling_shutter_correction_rms_px": NUMBER},
    "?calibration": {
        "unknowns": {"*": {"estimate": NUM, "sigma": NUM, "unit": str, "truth": NUM, "error": NUM}},
        "warnings": [str, None],
    },
}
AT = {
    "modes": {
        "*": {
            "seed0": AT_DRAW,
            "monte_carlo": {"seeds": int, "empirical_over_posterior_groups": {"*": NUM}},
            "runs": [AT_DRAW, None],
        }
    }
}

# nav/summary.json (benchmarks.nav)
NAV_STATS = {"*": {"mean": NUM, "variance": NUM, "rmse": NUM}}
NAV = {
    "scenario": (str, None),
    "epochs": {"images": int, "with_fix": int},
    "modes": {
        "*": {
            "seed0": {"stats": NAV_STATS, "position_rmse_m": NUM},
            "position_rmse_m_over_seeds": [NUM, None],
            "?time_offset_ms_over_seeds": [NUM, None],
            "?time_offset_sigma_ms_over_seeds": [NUM, None],
        }
    },
    "?time_offset_truth_ms": NUM,
    "with_dop_better_in_position": {"of": int, "mean_rmse_with_m": NUM, "mean_rmse_without_m": NUM},
}

# peers/NAME/summary.json (benchmarks.peers): a row of AT scores, and the kinds of peer summary
PEER_AT_ROW = {"eo": {"*": STATS}, "?gp": {"*": STATS}, "?sigma0": NUMBER, "?solve_s": NUMBER}
PEER_AT = {
    "ours": PEER_AT_ROW,
    "peer": PEER_AT_ROW,
    "?ours_positions_only": dict,  # a row, or {"failed": reason}
    "?same_cost": (PEER_AT_ROW, None),
    "?same_cost_defaults": (PEER_AT_ROW, None),
    "?ours_same_problem": (PEER_AT_ROW, None),
}
PEER_COLMAP = {"scores": {"*": dict}, "wall_s": {"total": NUM}}  # scores by alignment: a row or {"skipped": ...}
PEER_COLMAP_SCORE = {**PEER_AT_ROW, "images_registered": int, "images_total": int}
PEER_NAV = {"rows": {"*": {"stats": NAV_STATS, "position_rmse_m": NUM, "us_per_imu_sample": NUM}}}

# the dense baseline (benchmarks.peers.dense.run): its product scores, as benchmarks.products.report names them
PEER_SGM = {
    "pipeline": str, "config": {"eo": str}, "pairs": int, "cell_m": NUM, "seconds": NUM,
    "metrics": {"*": {"value": NUM, "unit": str}},
}  # fmt: skip
KINDS = {"matching": MATCH, "at": AT, "nav": NAV, "peer-at": PEER_AT, "peer-colmap": PEER_COLMAP, "peer-nav": PEER_NAV,
         "peer-sgm": PEER_SGM}  # fmt: skip


# a peer's summary is read back by the peers' table and the studies, and nothing else checks it
# against its inputs (a stage's summary is hashed into report.json, which gate checks): it is sealed
SEALED = frozenset(k for k in KINDS if k.startswith("peer-"))


def write_summary(path, summary: dict, dataset_key: str) -> None:
    """Write a peer's ``summary.json``: bound to its folder (the peer's name) and to the dataset it
    was computed from (``dataset_key``, :attr:`scenegen.io.dataset.Dataset.content_key`) under
    ``"of"``, and sealed (:func:`scenegen.io.records.sealed`), so that a summary edited, copied over
    another peer's or from another dataset's folder is refused rather than tabled."""
    path = Path(path)
    of = {"peer": path.parent.name, "dataset": dataset_key}
    ds.atomic_write_text(path, ds.json_text(sealed({**summary, "of": of})))


def read_summary(path, kind: str, error=None, missing=..., dataset_key: str | None = None):
    """The summary at ``path`` checked against the schema of ``kind`` (:data:`KINDS`), and for a
    peer's its seal, its folder and (``dataset_key`` given) its dataset; ``missing``: returned when
    there is no such file (else that is refused too)."""
    path = Path(path)
    kw = {"error": error} if error is not None else {}
    if missing is not ...:
        kw["missing"] = missing
    s = read_json(path, KINDS[kind], **kw)
    if kind not in SEALED or s is None:
        return s
    fail = error or DatasetError
    if not seal_holds(s) or not isinstance(s.get("of"), dict):
        raise fail(
            f"{path}: edited after it was written, or written before peers' summaries were sealed "
            f"(its {SEAL} does not match); run the peer again"
        )
    if s["of"].get("peer") != path.parent.name:
        raise fail(
            f"{path}: the summary of peer {s['of'].get('peer')!r}, not of {path.parent.name!r}; run the peer again"
        )
    if dataset_key is not None and s["of"].get("dataset") != dataset_key:
        raise fail(f"{path}: computed from another dataset (or before it changed); run the peer again")
    return s
