"""``uavbench peer evo DIR``: our scores checked by evo, the trajectory tool the field uses.

evo (Grupp, github.com/MichaelGrupp/evo) reads our estimates and the dataset's truth as TUM
files, associates them by time (nearest stamp within ``MAX_DIFF_S``) and computes the
absolute pose error without any alignment (the estimates are in the map frame ``w``: the
GPS/landmarks fix the datum). Compared, per estimate:

- navigation (``DIR/nav/MODE_tum.txt``, the body at every image epoch, draw 0) against
  ``truth/trajectory_tum.txt`` (the body at the IMU rate): evo's translation APE RMSE
  against our ``position_rmse_m`` (3-D error at the image epochs, from latitude, longitude
  and height on the local radii of curvature), and evo's rotation-angle APE RMSE against
  our per-axis roll/pitch/yaw RMSEs combined, ``sqrt(sum rmse²)`` (the same to first order
  for small errors near level flight; not the same metric, so not asserted equal);
- aerial triangulation (``DIR/at/eo_adjusted.csv``, mode a, draw 0, written here as a TUM
  file of the cameras) against ``truth/cameras_tum.txt``: evo's translation APE RMSE
  against our EO X, Y, Z RMSEs combined (``at/summary.json``), and its rotation angle against
  omega, phi, kappa combined.

Writes ``DIR/peers/evo/summary.json`` and ``report.md``. Our scorer and evo share no code
(evo has its own TUM reader, quaternions, association and statistics); only the TUM writer of
our estimates is ours, which is what the comparison checks too.
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np

from estimators.at.inputs import read_table
from scenegen.errors import DatasetError
from scenegen.geometry.axes import C_wc_from_opk
from scenegen.io import dataset as ds
from scenegen.io.interchange import tum_text

from ..summaries import read_summary

OUT = "peers/evo"
MAX_DIFF_S = 1e-4  # association tolerance: our estimates are stamped at the truth's exposure times


def _evo():
    try:
        from evo.core import metrics, sync
        from evo.tools import file_interface
    except ImportError as e:
        raise DatasetError(
            f"uavbench peer evo: needs evo ({e}); pip install 'uavbench[evo]' or pip install evo"
        ) from None
    return metrics, sync, file_interface


def ape(truth_tum: Path, est_tum: Path) -> dict:
    """evo's APE of ``est_tum`` against ``truth_tum`` (no alignment): translation (m) and
    rotation angle (deg) statistics, and how many poses were associated."""
    metrics, sync, fi = _evo()
    ref, est = fi.read_tum_trajectory_file(str(truth_tum)), fi.read_tum_trajectory_file(str(est_tum))
    n_est = est.num_poses
    ref, est = sync.associate_trajectories(ref, est, max_diff=MAX_DIFF_S)
    out = {"poses": int(est.num_poses), "of": int(n_est)}
    for key, rel in (("translation_m", metrics.PoseRelation.translation_part),
                     ("rotation_deg", metrics.PoseRelation.rotation_angle_deg)):  # fmt: skip
        m = metrics.APE(rel)
        m.process_data((ref, est))
        out[key] = {str(k): float(v) for k, v in m.get_all_statistics().items()}
    return out


def _combined(stats: dict, axes) -> float:
    return math.sqrt(sum(stats[a]["rmse"] ** 2 for a in axes))


def _nav_rows(d: ds.Dataset) -> list[dict]:
    summary = d.root / "nav" / "summary.json"
    s = read_summary(summary, "nav", missing=None)
    if s is None:
        return []
    rows = []
    for mode, m in s["modes"].items():
        tum = d.root / "nav" / f"{mode}_tum.txt"
        if not tum.is_file():
            continue
        e = ape(d.path("truth/trajectory_tum.txt"), tum)
        st = m["seed0"]["stats"]
        rows.append(
            {
                "estimate": f"nav {mode}",
                "file": str(tum.relative_to(d.root)),
                "evo": e,
                "ours": {
                    "translation_rmse_m": m["seed0"]["position_rmse_m"],
                    "rotation_rmse_deg": _combined(st, ("roll", "pitch", "yaw")),
                },
            }
        )
    return rows


def _at_rows(d: ds.Dataset, out: Path) -> list[dict]:
    summary, eo = d.root / "at" / "summary.json", d.root / "at" / "eo_adjusted.csv"
    if not (summary.is_file() and eo.is_file()):
        return []
    s = read_summary(summary, "at")
    tab = read_table(eo)
    names = [str(n) for n in tab.names]
    all_names, t_s, _, _ = d.eo("eo/measured.csv")  # the images' exposure times
    t_of = dict(zip(all_names, t_s))
    missing = [n for n in names if n not in t_of]
    if missing:
        raise DatasetError(f"{eo}: images {missing[:3]} are not in eo/measured.csv")
    opk = np.radians(tab.cols("omega_deg", "phi_deg", "kappa_deg"))
    pos = tab.cols("X_m", "Y_m", "Z_m")
    tum = out / "at_a_cameras_tum.txt"
    ds.atomic_write_text(tum, tum_text(np.array([t_of[n] for n in names]), pos, C_wc_from_opk(opk)))
    e = ape(d.path("truth/cameras_tum.txt"), tum)
    st = s["modes"]["a"]["seed0"]["after"]
    return [
        {
            "estimate": "at mode a",
            "file": str(eo.relative_to(d.root)),
            "evo": e,
            "ours": {
                "translation_rmse_m": _combined(st, ("X", "Y", "Z")),
                "rotation_rmse_deg": _combined(st, ("omega", "phi", "kappa")),
            },
        }
    ]


def run_evo(root) -> dict:
    """Score every estimate in ``root`` with evo beside our figures; writes ``DIR/peers/evo/``."""
    t0 = time.perf_counter()
    _evo()
    d = ds.Dataset(root)
    out = d.root / OUT
    out.mkdir(parents=True, exist_ok=True)
    rows = _at_rows(d, out) + _nav_rows(d)
    if not rows:
        raise DatasetError(f"{d.root}: nothing to score: run 'uavbench at' or 'uavbench nav' first")
    for r in rows:
        ours, ev = r["ours"], r["evo"]
        r["translation_relative_difference"] = ev["translation_m"]["rmse"] / ours["translation_rmse_m"] - 1.0
    import evo

    res = {"format": "uavbench-peer-evo", "evo_version": evo.__version__, "max_diff_s": MAX_DIFF_S, "rows": rows,
           "wall_s": time.perf_counter() - t0}  # fmt: skip
    ds.remove_stale_temporaries(out)  # left by a killed peer run
    ds.atomic_write_text(out / "report.md", report(res))
    ds.atomic_write_text(out / "summary.json", ds.json_text(res))
    return res


def report(res: dict) -> str:
    lines = [
        f"# Our scores checked by evo {res['evo_version']}",
        "",
        "Absolute pose error, no alignment; evo's figures from its own TUM reader, association "
        f"(nearest stamp within {res['max_diff_s']} s) and statistics.",
        "",
        "| estimate | poses | translation RMSE, evo (m) | ours (m) | relative difference | rotation angle RMSE,"
        " evo (deg) | ours: per-axis RMSEs combined (deg) |",
        "| --- | --- | ---: | ---: | ---: | ---: | ---: |",
    ]
    for r in res["rows"]:
        e, o = r["evo"], r["ours"]
        lines.append(
            f"| {r['estimate']} | {e['poses']} of {e['of']} | {e['translation_m']['rmse']:.6f} | "
            f"{o['translation_rmse_m']:.6f} | {r['translation_relative_difference']:+.1e} | "
            f"{e['rotation_deg']['rmse']:.5f} | {o['rotation_rmse_deg']:.5f} |"
        )
    lines += [
        "",
        "The rotation columns are different metrics (the angle of the error rotation against the "
        "root-sum-square of the per-axis Euler or OPK errors): close for small errors, not equal.",
        "",
    ]
    return "\n".join(lines)
